"""PEARL's re-estimation step: summed-STE refit (``refit="ste"``) against the squared-error refit
(``refit="squared"``, the former behaviour), same scenes and seeds, interleaved in one process.

On the 11 shipped AdelaideRMF homography scenes with PEARL's defaults (T = 20, beta = 200,
lambda = 1, 500 proposals): misclassification (%), final energy (PEARL's own objective), the number
of runs where each refit reaches the lower energy, and seconds per run (wall and process CPU).

    PYTHONPATH=src python benchmarks/pearl_refit.py [--runs 10] [--quick]

The EFM / EF effect (Graffiti Table 1, Merton Table 2) is measured with ``--pearl-refit squared ste``
of ``benchmarks/efm_table1.py`` / ``benchmarks/efm_table2.py`` (docs/log/efm.md, "PEARL's refit").
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def main(argv=None):
    from fitmatch.algorithms.pearl import pearl
    from fitmatch.datasets.image_pairs import ADELAIDE_SCENES, adelaide
    from fitmatch.evaluation.misclassification import misclassification

    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--scenes", nargs="*", default=list(ADELAIDE_SCENES))
    ap.add_argument("--quick", action="store_true", help="2 runs, 3 scenes")
    ap.add_argument("--out", default="benchmarks/results/pearl_refit.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.runs, args.scenes = 2, list(ADELAIDE_SCENES)[:3]
    refits = ("squared", "ste")
    src0 = np.random.default_rng(0).uniform(0, 100, (30, 2))
    pearl(src0, src0 + 1, threshold=4.0, label_cost=20.0, n_proposals=20)  # numba compilation outside the timings
    out = {"command": " ".join(sys.argv), "runs": args.runs, "scenes": {}}
    print(f"{'scene':16s} {'N':>5s} | " + " | ".join(f"{r:>7s} mis% / E / s / cpu s" for r in refits) +
          " | ste lower / higher E")
    tot = {r: {"mis": [], "sec": [], "cpu": []} for r in refits}
    wins = [0, 0]
    for name in args.scenes:
        pair = adelaide(name)
        src, dst = pair.matches[:, :2], pair.matches[:, 2:]
        rec = {r: {"mis": [], "energy": [], "seconds": [], "cpu": [], "models": []} for r in refits}
        for seed in range(args.runs):
            for r in refits:  # interleaved: the same load for both
                w, c = time.perf_counter(), time.process_time()
                res = pearl(src, dst, seed=seed, refit=r)
                rec[r]["seconds"].append(time.perf_counter() - w)
                rec[r]["cpu"].append(time.process_time() - c)
                rec[r]["mis"].append(100.0 * misclassification(res.labels, pair.labels))
                rec[r]["energy"].append(float(res.energy))
                rec[r]["models"].append(len(res.models))
        e_sq, e_ste = np.array(rec["squared"]["energy"]), np.array(rec["ste"]["energy"])
        lower = int(np.sum(e_ste < e_sq - 1e-6))
        higher = int(np.sum(e_ste > e_sq + 1e-6))
        wins[0] += lower
        wins[1] += higher
        rec["ste_lower_energy_runs"], rec["ste_higher_energy_runs"] = lower, higher
        out["scenes"][name] = rec
        for r in refits:
            tot[r]["mis"].append(np.mean(rec[r]["mis"]))
            tot[r]["sec"].append(np.mean(rec[r]["seconds"]))
            tot[r]["cpu"].append(np.mean(rec[r]["cpu"]))
        print(f"{name:16s} {len(src):5d} | " + " | ".join(
            f"{np.mean(rec[r]['mis']):6.2f} / {np.mean(rec[r]['energy']):8.1f} / {np.mean(rec[r]['seconds']):.2f} / "
            f"{np.mean(rec[r]['cpu']):.2f}" for r in refits) + f" | {lower} / {higher}", flush=True)
    out["summary"] = {r: {"mean_of_means_pct": float(np.mean(tot[r]["mis"])),
                          "median_of_means_pct": float(np.median(tot[r]["mis"])),
                          "seconds_per_run": float(np.mean(tot[r]["sec"])), "cpu_per_run": float(np.mean(tot[r]["cpu"]))}
                      for r in refits}
    out["summary"]["ste_lower_energy_runs"], out["summary"]["ste_higher_energy_runs"] = wins
    for r in refits:
        s = out["summary"][r]
        print(f"{r:8s}: misclassification mean of means {s['mean_of_means_pct']:.2f} %, median {s['median_of_means_pct']:.2f} %, "
              f"{s['seconds_per_run']:.2f} s/run ({s['cpu_per_run']:.2f} CPU s)")
    print(f"ste reaches a lower final energy in {wins[0]} runs, a higher one in {wins[1]} "
          f"(of {args.runs * len(args.scenes)})")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
