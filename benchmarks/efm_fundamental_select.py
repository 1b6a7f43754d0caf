"""Choose EFM-F's settings on AdelaideRMF-F by leave-one-pair-out over one or several seeds, from runs
of benchmarks/efm_fundamental.py (one JSON per setting, e.g. ``--threshold T --label-cost B --seeds 3``).

A setting is one file's ``efm`` rows; each ``efm+refitK`` method in a file is one more setting (EFM's
models re-fitted at K·T in the same run). Only the (pair, seed) runs that every setting has are used.

In-sample: the setting with most motions found over all pairs and seeds (ties: fewer models returned per
pair, then lower β, then less CPU time per pair where recorded; wall seconds are not used, they depend
on the machine's load during each run). Leave-one-pair-out: for each pair, the setting with most motions
found on the *other* pairs (all seeds; same tie rule), scored on the held-out pair at every seed (a
pair's seeds leave together); the sum over pairs is the cross-validated count, reported per seed. MAGSAC
rows found in the same files (``--methods magsac efm``) are reported per seed beside them.

    PYTHONPATH=src python benchmarks/efm_fundamental_select.py benchmarks/results/efm_fundamental_grid4/*.json
        [--out benchmarks/results/efm_fundamental_select.json]

Writes benchmarks/results/efm_fundamental_select.json (or --out).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np

#: command-line options of efm_fundamental.py that name a setting, and their short names
OPTIONS = [("threshold", "T"), ("label-cost", "beta"), ("smoothness", "lambda"), ("residual-proposals", "residual"),
           ("n-proposals", "n_proposals"), ("descriptor-rank", "rank"), ("tol", "tol"), ("restarts", "restarts"),
           ("split-proposals", "split"), ("screen-runs", "screen"), ("variant", "variant"),
           ("final-refit", "final_refit")]


def setting_name(cmd):
    parts = []
    for opt, short in OPTIONS:
        m = re.search(rf"--{opt} (\S+)", cmd)
        if m or short in ("T", "beta"):
            parts.append(f"{short}={m.group(1) if m else 'default'}")
    return " ".join(parts)


def label_cost_value(text, rows):
    """β of a setting for the tie rule: the number given, or for a rule (``n/K``) the mean β its rows used."""
    try:
        return float(text)
    except ValueError:
        betas = [r["label_cost"] for r in rows if "label_cost" in r]
        return float(np.mean(betas)) if betas else float("inf")


def main(argv=None):
    args = sys.argv[1:] if argv is None else list(argv)
    out_path = "benchmarks/results/efm_fundamental_select.json"
    if "--out" in args:
        k = args.index("--out")
        out_path = args[k + 1]
        del args[k:k + 2]
    paths = args
    settings, beta_of, magsac = {}, {}, {}
    for p in paths:
        d = json.loads(Path(p).read_text())
        cmd = d["command"]
        base = setting_name(cmd)
        B = re.search(r"--label-cost (\S+)", cmd)
        for r in d["rows"]:
            if r["method"] == "magsac":
                magsac[(r["scene"], r["seed"])] = (sum(m["found"] for m in r["motions"]), len(r["motions"]))
        for method in sorted({r["method"] for r in d["rows"] if r["method"].startswith("efm")}):
            key = base + ("" if method == "efm" else " " + method[4:])
            rows = [r for r in d["rows"] if r["method"] == method]
            table = {(r["scene"], r["seed"]): (sum(m["found"] for m in r["motions"]), len(r["motions"]),
                                               r["seconds"], r["n_models"], r.get("cpu_seconds", float("inf")))
                     for r in rows}
            if key in settings:  # the same setting run again (e.g. for more refit radii): read once if equal
                if {k: v[:2] + v[3:4] for k, v in settings[key].items()} != {k: v[:2] + v[3:4] for k, v in table.items()}:
                    raise SystemExit(f"{p}: setting {key!r} given twice with different results")
                continue
            settings[key] = table
            beta_of[key] = label_cost_value(B.group(1), rows) if B else float("inf")
    runs = sorted(set.intersection(*(set(v) for v in settings.values())))
    scenes = sorted({s for s, _ in runs})
    seeds = sorted({e for _, e in runs})
    motions_of = {s: next(iter(settings.values()))[(s, seeds[0])][1] for s in scenes}
    total = sum(motions_of.values())

    def found(key, pool, seed=None):
        return sum(settings[key][(s, e)][0] for s, e in runs if s in pool and (seed is None or e == seed))

    def rank(key, pool):
        rs = [(s, e) for s, e in runs if s in pool]
        return (-found(key, pool), np.mean([settings[key][r][3] for r in rs]), beta_of[key],
                np.mean([settings[key][r][4] for r in rs]))

    width = max(22, max(len(k) for k in settings))
    seed_cols = "  ".join(f"s{e:<3d}" for e in seeds)
    print(f"{'setting':{width}s} found / {total * len(seeds)}  {seed_cols}  models/pair  CPU s/pair mean (max)")
    for k in sorted(settings, key=lambda k: rank(k, scenes)):
        cpu = [settings[k][r][4] for r in runs]
        print(f"{k:{width}s} {found(k, scenes):5d}        " + "  ".join(f"{found(k, scenes, e):4d}" for e in seeds)
              + f"  {np.mean([settings[k][r][3] for r in runs]):5.2f}        {np.mean(cpu):.2f} ({np.max(cpu):.2f})")
    best = min(settings, key=lambda k: rank(k, scenes))
    lpo = []
    for s in scenes:
        k = min(settings, key=lambda key: rank(key, [o for o in scenes if o != s]))
        lpo.append({"held_out": s, "setting": k, "motions": motions_of[s],
                    "found_per_seed": {str(e): settings[k][(s, e)][0] for e in seeds}})
    lpo_per_seed = {str(e): sum(x["found_per_seed"][str(e)] for x in lpo) for e in seeds}
    mag = {str(e): sum(magsac[(s, e)][0] for s in scenes) for e in seeds
           if all((s, e) in magsac for s in scenes)}
    print(f"in-sample best: {best}: {found(best, scenes)} / {total * len(seeds)}; per seed "
          + ", ".join(f"s{e} {found(best, scenes, e)}" for e in seeds) + f" (of {total})")
    print(f"leave-one-pair-out: {sum(lpo_per_seed.values())} / {total * len(seeds)}; per seed "
          + ", ".join(f"s{e} {v}" for e, v in lpo_per_seed.items()))
    for x in lpo:
        if x["setting"] != best:
            print(f"  held out {x['held_out']}: chose {x['setting']}")
    if mag:
        print("MAGSAC (same files): " + ", ".join(f"s{e} {v}" for e, v in mag.items()) + f" (of {total})")
    out = {"command": " ".join(["benchmarks/efm_fundamental_select.py"] + [str(p) for p in paths]),
           "seeds": seeds, "scenes": scenes,
           "settings": {k: {f"{s}/{e}": list(v) for (s, e), v in d.items()} for k, d in settings.items()},
           "in_sample_best": best, "in_sample_found": found(best, scenes),
           "in_sample_per_seed": {str(e): found(best, scenes, e) for e in seeds},
           "leave_one_pair_out": lpo, "lpo_found": sum(lpo_per_seed.values()), "lpo_per_seed": lpo_per_seed,
           "magsac_per_seed": mag, "motions": total}
    Path(out_path).write_text(json.dumps(out, indent=1))
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
