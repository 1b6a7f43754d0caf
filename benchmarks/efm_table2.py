"""Table 2 of Isack & Boykov: effect of the threshold T (<= 1, 2, 3) on a multi-plane scene,
EFM (efm2) against EF with SBR 0.7, against the section-4 ground truth.

Scenes (``--scene``):

* ``merton`` (the paper's scene, Merton College I, views ``--pair`` 1 2): the two facades from
  VGG's cameras and 3-D points (:func:`fitmatch.datasets.merton.merton_planes`): each plane's
  region in each image is the convex hull of its 3-D points' projections (grown by ``--margin``
  px), its starting homography the exact plane-induced one (the paper: manual regions, RANSAC).
* an AdelaideRMF scene (e.g. ``oldclassicswing``, two planes): its labelled matches stand in for
  the manually segmented regions: each plane's region is the convex hull of that plane's
  labelled points (grown by ``--margin`` px), its starting homography the DLT fit of them.

    PYTHONPATH=src python benchmarks/efm_table2.py [--runs 50] [--scene merton|oldclassicswing] [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from matplotlib.path import Path as MplPath
from scipy.spatial import ConvexHull

from fitmatch.algorithms.efm import efm
from fitmatch.datasets.image_pairs import adelaide
from fitmatch.datasets.merton import merton_planes
from fitmatch.evaluation.ground_truth import ground_truth
from fitmatch.evaluation.roc import gq_per_model, roc_attributes, summarize
from fitmatch.features import detect
from fitmatch.geometry.homography import dlt_homography

PAPER = {  # Merton College I; GQ (median, mean, var) per model, then TP, FP, TPR, FPR
    "T<=1": {"EFM": [(1.0031, 1.0040, 6.3e-6), (1.0225, 1.1251, 0.0207), 529, 34.20, 0.95, 8.5e-6],
             "EF SBR=0.7": [(1.1999, 1.2470, 0.0427), (1.2384, 1.2750, 0.0331), 241, 33.12, 0.43, 8.3e-6]},
    "T<=2": {"EFM": [(1.0102, 1.0102, 1.9e-9), (1.0046, 1.0079, 1.2e-5), 656, 36.489, 0.98, 9.1e-6],
             "EF SBR=0.7": [(1.0383, 1.0427, 0.0002), (1.0427, 1.0630, 0.0022), 344, 63.04, 0.52, 1.6e-5]},
    "T<=3": {"EFM": [(1.0084, 1.0083, 0.4e-9), (1.0046, 1.0079, 1.2e-5), 720, 45, 0.99, 1.1e-5],
             "EF SBR=0.7": [(1.0372, 1.0347, 2.5e-5), (1.0500, 1.0589, 0.0015), 369, 65.34, 0.51, 1.6e-5]},
}


def hull_mask(points, query, margin):
    hull = ConvexHull(points)
    path = MplPath(points[hull.vertices])
    return path.contains_points(query, radius=margin) | path.contains_points(query, radius=-margin)


def _keys(m):
    m = np.asarray(m, np.int64).reshape(-1, 2)
    return m[:, 0] * (1 << 32) + m[:, 1]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--scene", default="merton", help="merton, or an AdelaideRMF scene (oldclassicswing)")
    ap.add_argument("--pair", type=int, nargs=2, default=[1, 2], help="Merton views (image A, image B)")
    ap.add_argument("--thresholds", type=float, nargs="*", default=[1.0, 2.0, 3.0])
    ap.add_argument("--margin", type=float, default=15.0)
    ap.add_argument("--gt-restarts", type=int, default=5)
    ap.add_argument("--max-features", type=int, default=0, help="SIFT feature cap per image (0: all)")
    ap.add_argument("--label-cost", type=float, default=None,
                    help="EFM's beta as a multiple of T (beta = value * T); default: EFM's default rule")
    ap.add_argument("--label-rule", default=None,
                    help="EFM's label_cost as a named rule (fitmatch.algorithms.label_cost, e.g. support)")
    ap.add_argument("--polish-proposals", type=int, default=None,
                    help="EFM's polish_proposals (default: EFM's default); a search knob, not an energy term")
    ap.add_argument("--restarts", type=int, default=None, help="EFM's restarts (default: EFM's default)")
    ap.add_argument("--polish-radius", type=float, default=None,
                    help="EFM's polish_radius, a multiple of T (default: EFM's default); a search knob")
    ap.add_argument("--only-efm", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None, help="default benchmarks/results/efm_table2[_merton].json")
    args = ap.parse_args(argv)
    if args.quick:
        args.runs = 2
    if args.out is None:
        args.out = "benchmarks/results/efm_table2_merton.json" if args.scene == "merton" \
            else "benchmarks/results/efm_table2.json"
    if args.scene == "merton":
        scene = merton_planes(tuple(args.pair), n_planes=2, margin=args.margin)
        f1 = detect(scene.image_a, args.max_features)
        f2 = detect(scene.image_b, args.max_features)
        regions, H0 = scene.region_masks(f1.xy, f2.xy), list(scene.homographies)
        planes = list(range(len(H0)))
        name = scene.name
    else:
        pair = adelaide(args.scene)
        f1, f2 = detect(pair.image_a, args.max_features), detect(pair.image_b, args.max_features)
        planes = [k for k in np.unique(pair.labels) if k > 0]
        regions, H0 = [], []
        for k in planes:
            m = pair.matches[pair.labels == k]
            regions.append((hull_mask(m[:, :2], f1.xy, args.margin), hull_mask(m[:, 2:], f2.xy, args.margin)))
            H0.append(dlt_homography(m[:, :2], m[:, 2:]))
        name = args.scene
    out = {"command": " ".join(sys.argv), "scene": name, "n_features": [len(f1), len(f2)],
           "max_features": args.max_features, "label_cost_per_T": args.label_cost, "label_rule": args.label_rule,
           "polish_proposals": args.polish_proposals, "restarts": args.restarts,
           "polish_radius": args.polish_radius,
           "region_features": [[int(a.sum()), int(b.sum())] for a, b in regions],
           "runs": args.runs, "thresholds": {}, "paper": PAPER}
    print(f"{name}: |F_l|={len(f1)} |F_r|={len(f2)}, {len(planes)} planes, region features "
          f"{out['region_features']}", flush=True)
    for T in args.thresholds:
        t0 = time.perf_counter()
        gt = ground_truth(f1, f2, H0, threshold=T, regions=regions, n_restarts=args.gt_restarts, seed=0)
        rec = {"P": len(gt.matches), "P_per_model": np.bincount(gt.labels, minlength=len(planes)).tolist(),
               "gt_objective": gt.objective, "gt_restart_objectives": gt.restart_objectives,
               "gt_seconds": time.perf_counter() - t0, "methods": {}}
        print(f" T<={T:g}: P={len(gt.matches)} per plane {rec['P_per_model']} "
              f"(GT {rec['gt_seconds']:.1f}s)", flush=True)
        beta = None if args.label_cost is None else args.label_cost * T
        if args.label_rule is not None:
            beta = args.label_rule
        kw = {} if args.polish_proposals is None else {"polish_proposals": args.polish_proposals}
        if args.restarts is not None:
            kw["restarts"] = args.restarts
        if args.polish_radius is not None:
            kw["polish_radius"] = args.polish_radius
        methods = {"EFM (efm2)": lambda s: efm(f1, f2, threshold=T, seed=s, variant="efm2", label_cost=beta, **kw)}
        if not args.only_efm:
            methods["EF SBR=0.7"] = lambda s: efm(f1, f2, threshold=T, seed=s, variant="ef", sbr=0.7,
                                                  label_cost=beta)
        for name, fn in methods.items():
            runs = []
            t = time.perf_counter()
            for s in range(args.runs):
                res = fn(s)
                roc = roc_attributes(res.matches, gt.matches, len(f1), len(f2))
                g = gq_per_model(res.models, gt.models, f1.xy, f2.xy, gt.matches, gt.labels)
                tp_plane = [int(np.sum(np.isin(_keys(gt.matches[gt.labels == k]), _keys(res.matches))))
                            for k in range(len(planes))]
                runs.append({"GQ": g.tolist(), "TP": roc.TP, "FP": roc.FP, "TPR": roc.TPR, "FPR": roc.FPR,
                             "n_models": len(res.models), "n_matches": int(len(res.matches)),
                             "TP_per_plane": tp_plane, "energy": float(res.energy_trace[-1]["energy"])})
            row = {"GQ_per_model": [summarize([r["GQ"][k] for r in runs]) for k in range(len(planes))],
                   "TP": float(np.mean([r["TP"] for r in runs])), "FP": float(np.mean([r["FP"] for r in runs])),
                   "TPR": float(np.mean([r["TPR"] for r in runs])), "FPR": float(np.mean([r["FPR"] for r in runs])),
                   "n_models_mean": float(np.mean([r["n_models"] for r in runs])),
                   "plane_found": [int(sum(r["TP_per_plane"][k] >= 0.5 * rec["P_per_model"][k] for r in runs))
                                   for k in range(len(planes))],
                   "runs": runs,
                   "seconds_per_run": (time.perf_counter() - t) / args.runs}
            rec["methods"][name] = row
            gqs = " | ".join(f"{g['median']:.4f} {g['mean']:.4f} {g['variance']:.1e}" for g in row["GQ_per_model"])
            print(f"   {name:12s} GQ(med mean var per plane) {gqs}  TP {row['TP']:.1f} FP {row['FP']:.2f} "
                  f"TPR {row['TPR']:.3f} FPR {row['FPR']:.2e} models {row['n_models_mean']:.1f} "
                  f"plane found (>= half its GT matches) {row['plane_found']}/{args.runs} "
                  f"{row['seconds_per_run']:.1f}s/run", flush=True)
        out["thresholds"][f"T<={T:g}"] = rec
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
