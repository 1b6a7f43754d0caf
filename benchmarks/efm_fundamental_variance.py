"""Where EFM-F's seed-to-seed spread comes from, from the rows of ``benchmarks/efm_fundamental.py``.

Reads a default run and a candidate run (JSON files of ``efm_fundamental.py --methods efm``, same
pairs and seeds) and prints: motions found per seed with the final refit (``res.refined_models``)
and without it (``res.models``); per-seed and per-motion gains and losses of the candidate; the
concordance of a lower final energy with more motions found across the seeds of one pair; the
motions found at only some seeds. With ``--trace SCENE ...`` it also runs the default ``efm`` at
seeds 0-10 on those pairs and prints the correlation of the first PEARL's energy (on the ratio
matches) with the final energy.

    PYTHONPATH=src python benchmarks/efm_fundamental_variance.py DEFAULT.json [DEFAULT2.json ...]
        --candidate CAND.json [CAND2.json ...] [--trace breadcartoychips breadtoycar]
        [--out benchmarks/results/efm_fundamental_variance/summary.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict

import numpy as np


def rows_of(paths):
    out = {}
    for p in paths:
        for r in json.load(open(p))["rows"]:
            if r["method"] == "efm":
                out[(r["scene"], r["seed"])] = r
    return out


def found(r, key="motions"):
    return sum(m["found"] for m in r.get(key, []))


def per_seed(rows, key="motions"):
    seeds = sorted({k[1] for k in rows})
    return {s: sum(found(r, key) for k, r in rows.items() if k[1] == s) for s in seeds}


def energy_concordance(rows):
    """Seed pairs of one scene whose counts differ: (lower energy finds more, lower energy finds fewer)."""
    by = defaultdict(list)
    for (scene, _), r in rows.items():
        if "energy" in r:
            by[scene].append((r["energy"], found(r)))
    more = fewer = 0
    for v in by.values():
        for i in range(len(v)):
            for j in range(len(v)):
                if v[i][0] < v[j][0] and v[i][1] != v[j][1]:
                    more += v[i][1] > v[j][1]
                    fewer += v[i][1] < v[j][1]
    return more, fewer


def trace_correlation(scene, seeds):
    sys.path.insert(0, os.path.dirname(__file__))
    from efm_fundamental import load

    from fitmatch import efm
    from fitmatch.features import detect

    ia, ib, *_ = load(scene)
    f1, f2 = detect(ia), detect(ib)
    first, final, initial = [], [], set()
    for seed in seeds:
        res = efm(f1, f2, model="fundamental", seed=seed)
        initial.add(round(res.energy_trace[0]["energy"], 6))
        first.append(next(t["energy"] for t in res.energy_trace if t["step"] == "pearl"))
        final.append(res.energy)
    return {"scene": scene, "seeds": list(seeds), "first_pearl_energy": first, "final_energy": final,
            "initial_energies_distinct": len(initial), "correlation": float(np.corrcoef(first, final)[0, 1])}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("default", nargs="+")
    ap.add_argument("--candidate", nargs="+", required=True)
    ap.add_argument("--trace", nargs="*", default=[])
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    a, b = rows_of(args.default), rows_of(args.candidate)
    keys = sorted(set(a) & set(b))
    a, b = {k: a[k] for k in keys}, {k: b[k] for k in keys}
    out = {"default": per_seed(a), "default_unrefined": per_seed(a, "motions_unrefined"),
           "candidate": per_seed(b), "candidate_unrefined": per_seed(b, "motions_unrefined")}
    gained = sum(y["found"] and not x["found"] for k in keys for x, y in zip(a[k]["motions"], b[k]["motions"]))
    lost = sum(x["found"] and not y["found"] for k in keys for x, y in zip(a[k]["motions"], b[k]["motions"]))
    diff = [out["candidate"][s] - out["default"][s] for s in out["default"]]
    out.update(motions_gained=int(gained), motions_lost=int(lost), per_seed_difference=diff,
               mean_difference=float(np.mean(diff)),
               se_difference=float(np.std(diff, ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else None,
               energy_concordance_default=energy_concordance(a),
               seconds_mean={"default": float(np.mean([r["seconds"] for r in a.values()])),
                             "candidate": float(np.mean([r["seconds"] for r in b.values()]))},
               seconds_ratio_median=float(np.median([b[k]["seconds"] / a[k]["seconds"] for k in keys])))
    flips = {}
    for (scene, seed), r in a.items():
        for m in r["motions"]:
            flips.setdefault(f"{scene} m{m['motion']}", {})[seed] = (m["found"], round(m["median"], 2))
    out["default_motions_not_always_found"] = {
        k: {"found_at": sum(f for f, _ in v.values()), "of": len(v),
            "miss_medians": [med for f, med in v.values() if not f]}
        for k, v in sorted(flips.items()) if not all(f for f, _ in v.values())}
    out["trace"] = [trace_correlation(s, range(11)) for s in args.trace]
    for k in ("default", "default_unrefined", "candidate", "candidate_unrefined"):
        print(f"{k:20s} per seed {list(out[k].values())} total {sum(out[k].values())}")
    print(f"candidate - default per seed {diff}: mean {out['mean_difference']:+.2f} (se {out['se_difference']})"
          f"; motions gained {gained}, lost {lost}; seconds ratio (median) {out['seconds_ratio_median']:.2f}")
    print("lower final energy finds more / fewer (seed pairs of one pair, default):", out["energy_concordance_default"])
    for k, v in out["default_motions_not_always_found"].items():
        print(f"  {k:22s} found at {v['found_at']}/{v['of']} seeds; missed at medians {v['miss_medians']}")
    for t in out["trace"]:
        print(f"  {t['scene']}: corr(first PEARL energy, final energy) = {t['correlation']:.2f} over seeds 0-10;"
              f" distinct initial-matching energies: {t['initial_energies_distinct']}")
    if args.out:
        json.dump(out, open(args.out, "w"), indent=1)
        print("wrote", args.out)


if __name__ == "__main__":
    main()
