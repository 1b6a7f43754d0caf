"""Choose EFM-F's (T, β) on AdelaideRMF-F by leave-one-pair-out, from runs of
benchmarks/efm_fundamental.py (one JSON per setting, ``--threshold T --label-cost B``).

In-sample: the setting with most motions found over all pairs (ties: fewer models returned per pair,
then lower β, then less CPU time per pair where recorded; wall seconds are not used, they depend on
the machine's load during each run). Each ``efm+refitK`` method in a file is one more setting. Leave-one-
pair-out: for each pair, the setting with most motions found on the *other* pairs (same tie rule),
scored on the held-out pair; the sum over pairs is the cross-validated count.

    PYTHONPATH=src python benchmarks/efm_fundamental_select.py benchmarks/results/efm_fundamental_grid2/*.json
        [--out benchmarks/results/efm_fundamental_select.json]

Writes benchmarks/results/efm_fundamental_select.json (or --out).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np


def main(argv=None):
    args = sys.argv[1:] if argv is None else list(argv)
    out_path = "benchmarks/results/efm_fundamental_select.json"
    if "--out" in args:
        k = args.index("--out")
        out_path = args[k + 1]
        del args[k:k + 2]
    paths = args
    settings, beta_of = {}, {}
    for p in paths:
        d = json.loads(Path(p).read_text())
        cmd = d["command"]
        T = re.search(r"--threshold (\S+)", cmd)
        B = re.search(r"--label-cost (\S+)", cmd)
        L = re.search(r"--smoothness (\S+)", cmd)
        R = re.search(r"--residual-proposals (\S+)", cmd)
        N = re.search(r"--n-proposals (\S+)", cmd)
        K = re.search(r"--descriptor-rank (\S+)", cmd)
        TOL = re.search(r"--tol (\S+)", cmd)
        base = f"T={T.group(1) if T else 'default'} beta={B.group(1) if B else 'default'}" + (f" lambda={L.group(1)}" if L else "") \
            + (f" residual={R.group(1)}" if R else "") + (f" n_proposals={N.group(1)}" if N else "") \
            + (f" rank={K.group(1)}" if K else "") + (f" tol={TOL.group(1)}" if TOL else "")
        # efm, and efm+refitK rows (EFM's models re-fitted at K·T in the same run): one setting each
        for method in sorted({r["method"] for r in d["rows"] if r["method"].startswith("efm")}):
            key = base + ("" if method == "efm" else " " + method[4:])
            rows = [r for r in d["rows"] if r["method"] == method]
            settings[key] = {r["scene"]: (sum(m["found"] for m in r["motions"]), len(r["motions"]), r["seconds"],
                                          r["n_models"], r.get("cpu_seconds", float("inf"))) for r in rows}
            beta_of[key] = float(B.group(1)) if B else float("inf")
    scenes = sorted(set.intersection(*(set(v) for v in settings.values())))
    total_motions = sum(next(iter(settings.values()))[s][1] for s in scenes)

    def rank(key, pool):
        found = sum(settings[key][s][0] for s in pool)
        models = np.mean([settings[key][s][3] for s in pool])
        cpu = np.mean([settings[key][s][4] for s in pool])
        return (-found, models, beta_of[key], cpu)

    width = max(22, max(len(k) for k in settings))
    print(f"{'setting':{width}s} found / {total_motions}   models/pair   s/pair mean (load-dependent)   CPU s/pair")
    for k in settings:
        print(f"{k:{width}s} {sum(settings[k][s][0] for s in scenes):5d}        {np.mean([settings[k][s][3] for s in scenes]):5.2f}"
              f"         {np.mean([settings[k][s][2] for s in scenes]):.2f}"
              f"                          {np.mean([settings[k][s][4] for s in scenes]):.2f}")
    best = min(settings, key=lambda k: rank(k, scenes))
    lpo, lpo_found = [], 0
    for s in scenes:
        others = [o for o in scenes if o != s]
        k = min(settings, key=lambda key: rank(key, others))
        lpo.append({"held_out": s, "setting": k, "found": settings[k][s][0], "motions": settings[k][s][1]})
        lpo_found += settings[k][s][0]
    print(f"in-sample best: {best}: {sum(settings[best][s][0] for s in scenes)} / {total_motions}")
    print(f"leave-one-pair-out: {lpo_found} / {total_motions} (settings chosen: "
          f"{sorted(set(x['setting'] for x in lpo))})")
    out = {"command": " ".join(["benchmarks/efm_fundamental_select.py"] + [str(p) for p in paths]),
           "settings": {k: {s: list(v) for s, v in d.items()} for k, d in settings.items()},
           "in_sample_best": best, "in_sample_found": sum(settings[best][s][0] for s in scenes),
           "leave_one_pair_out": lpo, "lpo_found": lpo_found, "motions": total_motions}
    Path(out_path).write_text(json.dumps(out, indent=1))
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
