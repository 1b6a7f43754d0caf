"""How well defined is the Graffiti 1->4 ground truth at T = 2, and what TPR can EFM attain?

The section-4 ground truth keeps the lowest objective of several re-matching / STE re-fitting
restarts from H1toNp. At 1->4 the objective is flat: restarts end within 1-2 units of each other
(out of ~7207) with 10-25 % of their matches different. This script measures it:

1. ground-truth restarts from H1toNp only (never from a method's output): ``--gt-seeds`` x 41
   restarts with the corners' images moved by N(0, sigma^2), sigma cycled over 1, 2, 4, 8 px (seed 0
   is the ground truth of Table 1), plus 20 restarts at sigma = 4 px (seed 0);
2. the distinct near-optimal solutions (objective within ``--band`` of the best one found): the
   TPR of the best against the second best, and pairwise;
3. EFM runs (seeds 0..``--seeds``-1, defaults, ``--restarts``): TPR against the Table 1 ground
   truth, against the best solution found, and min / median / max over the near-optimal set;
4. the section-4 alternation started from EFM's model and ``--perturb`` perturbed copies of it
   (the ground-truth procedure applied to EFM's output): the objective it reaches and its TPR.
   (Only for this study: the ground truths above never start from a method's output.)

    PYTHONPATH=src python benchmarks/efm_gt_flatness.py [--seeds 10] [--perturb 12] [--quick]

Writes benchmarks/results/efm_gt_flatness.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from fitmatch.algorithms.efm import efm
from fitmatch.algorithms.efm_candidates import single_model_refine
from fitmatch.datasets.image_pairs import oxford_graf
from fitmatch.evaluation.ground_truth import _perturbed_start
from fitmatch.evaluation.roc import roc_attributes
from fitmatch.features import detect


def _tpr(m, ref, n1, n2):
    return float(roc_attributes(m, ref, n1, n2).TPR)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pair", type=int, default=4)
    ap.add_argument("--threshold", type=float, default=2.0)
    ap.add_argument("--gt-seeds", type=int, default=4)
    ap.add_argument("--band", type=float, default=2.0, help="near-optimal: objective within this of the best")
    ap.add_argument("--seeds", type=int, default=10, help="EFM runs")
    ap.add_argument("--restarts", type=int, default=None, help="efm(restarts=N); default: efm's default")
    ap.add_argument("--perturb", type=int, default=12, help="perturbed section-4 starts from EFM's model")
    ap.add_argument("--quick", action="store_true", help="1 GT seed, 3 EFM runs, 4 perturbations")
    ap.add_argument("--out", default="benchmarks/results/efm_gt_flatness.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.gt_seeds, args.seeds, args.perturb = 1, 3, 4
    T = args.threshold
    pair = oxford_graf(args.pair)
    f1, f2 = detect(pair.image_a), detect(pair.image_b)
    n1, n2 = len(f1), len(f2)
    sig = [1.0, 2.0, 4.0, 8.0]

    def solve(H0):
        obj, H, p, q = single_model_refine(H0, f1.xy, f2.xy, f1.descriptors, f2.descriptors, T, 30)
        return float(obj), H, np.stack([p, q], axis=1).astype(np.int64)

    # 1. ground-truth restarts from H1toNp (the same random streams as ground_truth(seed=s))
    t = time.perf_counter()
    sols = []
    runs = [(s, 41, sig) for s in range(args.gt_seeds)] + [(0, 20, [4.0])]
    for s, n, sigmas in runs:
        rng = np.random.default_rng(s)
        for r in range(n):
            start = pair.H if r == 0 else _perturbed_start(pair.H, f1.xy, sigmas[(r - 1) % len(sigmas)], rng)
            obj, H, m = solve(start)
            sols.append({"gt_seed": s, "sigmas": sigmas, "restart": r, "objective": obj, "matches": m})
    t_gt = time.perf_counter() - t
    table_gt = min((x for x in sols if x["gt_seed"] == 0 and x["sigmas"] == sig), key=lambda x: x["objective"])
    distinct = {}
    for x in sorted(sols, key=lambda x: x["objective"]):
        key = x["matches"].tobytes()
        distinct.setdefault(key, x)
    distinct = sorted(distinct.values(), key=lambda x: x["objective"])
    best = distinct[0]
    near = [x for x in distinct if x["objective"] <= best["objective"] + args.band]
    pw = np.array([[_tpr(a["matches"], b["matches"], n1, n2) for b in near] for a in near])
    off = pw[~np.eye(len(near), dtype=bool)] if len(near) > 1 else np.array([np.nan])
    out = {"command": " ".join(sys.argv), "pair": args.pair, "threshold": T, "n_features": [n1, n2],
           "seconds_gt_restarts": t_gt, "n_gt_restarts": len(sols),
           "table_gt": {"objective": table_gt["objective"], "P": len(table_gt["matches"])},
           "best_gt": {"objective": best["objective"], "P": len(best["matches"]), "gt_seed": best["gt_seed"],
                       "sigmas": best["sigmas"], "restart": best["restart"]},
           "n_distinct": len(distinct), "band": args.band,
           "near_optimal": [{"objective": x["objective"], "P": len(x["matches"]), "gt_seed": x["gt_seed"],
                             "sigmas": x["sigmas"], "restart": x["restart"],
                             "TPR_vs_table_gt": _tpr(x["matches"], table_gt["matches"], n1, n2),
                             "TPR_vs_best": _tpr(x["matches"], best["matches"], n1, n2)} for x in near],
           "pairwise_TPR": {"min": float(np.min(off)), "median": float(np.median(off)), "max": float(np.max(off))}}
    if len(distinct) > 1:
        second = distinct[1]
        out["best_vs_second"] = {"objectives": [best["objective"], second["objective"]],
                                 "TPR_best_against_second": _tpr(best["matches"], second["matches"], n1, n2),
                                 "TPR_second_against_best": _tpr(second["matches"], best["matches"], n1, n2)}
    print(f"graf 1->{args.pair}: {len(sols)} GT restarts from H1toNp in {t_gt:.0f}s, {len(distinct)} distinct; "
          f"table GT {table_gt['objective']:.2f} (P {len(table_gt['matches'])}), best {best['objective']:.2f} "
          f"(P {len(best['matches'])}); {len(near)} within {args.band} of the best, pairwise TPR "
          f"{out['pairwise_TPR']['min']:.3f} / {out['pairwise_TPR']['median']:.3f} / {out['pairwise_TPR']['max']:.3f}",
          flush=True)
    if "best_vs_second" in out:
        b = out["best_vs_second"]
        print(f"  best vs second best ({b['objectives'][0]:.2f} / {b['objectives'][1]:.2f}): TPR "
              f"{b['TPR_best_against_second']:.3f} (best against second), {b['TPR_second_against_best']:.3f}",
              flush=True)
    for x in out["near_optimal"]:
        print(f"  near-optimal {x['objective']:.2f} P {x['P']}: TPR vs table GT {x['TPR_vs_table_gt']:.3f}, "
              f"vs best {x['TPR_vs_best']:.3f}", flush=True)

    # 3-4. EFM runs and the section-4 alternation from EFM's model
    beta = T * min(n1, n2) / 50.0
    rows = []
    for seed in range(args.seeds):
        t = time.perf_counter()
        res = efm(f1, f2, threshold=T, seed=seed, restarts=args.restarts)
        row_restarts = len(res.restart_energies)
        secs = time.perf_counter() - t
        row = {"seed": seed, "restarts": row_restarts, "seconds": secs, "energy": res.energy,
               "n_models": len(res.models),
               "TPR_vs_table_gt": _tpr(res.matches, table_gt["matches"], n1, n2),
               "TPR_vs_best": _tpr(res.matches, best["matches"], n1, n2)}
        tn = [_tpr(res.matches, x["matches"], n1, n2) for x in near]
        row["TPR_vs_near"] = {"min": min(tn), "median": float(np.median(tn)), "max": max(tn)}
        if len(res.models) == 1 and args.perturb:
            rng = np.random.default_rng(seed)
            t = time.perf_counter()
            cand = [solve(res.models[0])]
            H0 = cand[0][1]
            for k in range(args.perturb):
                cand.append(solve(_perturbed_start(H0, f1.xy, sig[k % len(sig)], rng)))
            o, _, m = min(cand, key=lambda c: c[0])
            row["perturbed"] = {"objective": o, "seconds": time.perf_counter() - t,
                                "TPR_vs_table_gt": _tpr(m, table_gt["matches"], n1, n2),
                                "TPR_vs_best": _tpr(m, best["matches"], n1, n2),
                                "objectives": [c[0] for c in cand]}
        rows.append(row)
        msg = (f"  EFM seed {seed}: E - beta {res.energy - beta:.2f} ({len(res.models)} models, {secs:.1f}s) TPR vs "
               f"table GT {row['TPR_vs_table_gt']:.3f}, vs best {row['TPR_vs_best']:.3f}, vs near-optimal "
               f"{row['TPR_vs_near']['min']:.3f}-{row['TPR_vs_near']['max']:.3f}")
        if "perturbed" in row:
            pr = row["perturbed"]
            msg += (f" | section-4 from EFM's model + {args.perturb} perturbed: {pr['objective']:.2f}, TPR vs table GT "
                    f"{pr['TPR_vs_table_gt']:.3f}, vs best {pr['TPR_vs_best']:.3f}")
        print(msg, flush=True)
    out["efm"] = rows
    out["efm_summary"] = {k: float(np.mean([r[k] for r in rows])) for k in ("TPR_vs_table_gt", "TPR_vs_best")}
    out["efm_summary"]["TPR_vs_near_mean_of_max"] = float(np.mean([r["TPR_vs_near"]["max"] for r in rows]))
    out["efm_summary"]["TPR_vs_near_mean_of_median"] = float(np.mean([r["TPR_vs_near"]["median"] for r in rows]))
    pr = [r["perturbed"] for r in rows if "perturbed" in r]
    if pr:
        out["perturbed_summary"] = {"objective_mean": float(np.mean([p["objective"] for p in pr])),
                                    "TPR_vs_table_gt": float(np.mean([p["TPR_vs_table_gt"] for p in pr])),
                                    "TPR_vs_best": float(np.mean([p["TPR_vs_best"] for p in pr]))}
    print("  EFM mean:", {k: round(v, 3) for k, v in out["efm_summary"].items()},
          "| perturbed mean:", {k: round(v, 3) for k, v in out.get("perturbed_summary", {}).items()})
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
