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

The scenes, their ground truth and the per-plane scores are the library's
(:mod:`fitmatch.evaluation.multi_model`: ``merton_scene``, ``adelaide_scene``, ``match_scores``),
shared with the bench grid ``benchmarks/grids/fm_table2.toml``. Note: before the move the
AdelaideRMF regions were grown with matplotlib's ``contains_points(radius=margin)``, whose
radius is a stroke width: ``--margin 15`` grew the hulls by 7.5 px; the library grows them by
exactly ``--margin`` px (``--margin 7.5`` reproduces the earlier regions, one feature of
oldclassicswing's 1054 in its regions differs). Merton's regions are unchanged.

    PYTHONPATH=src python benchmarks/efm_table2.py [--runs 50] [--scene merton|oldclassicswing] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from fitmatch.algorithms.efm import efm
from fitmatch.evaluation.multi_model import adelaide_scene, match_scores, merton_scene
from fitmatch.evaluation.roc import summarize

PAPER = {  # Merton College I; GQ (median, mean, var) per model, then TP, FP, TPR, FPR
    "T<=1": {"EFM": [(1.0031, 1.0040, 6.3e-6), (1.0225, 1.1251, 0.0207), 529, 34.20, 0.95, 8.5e-6],
             "EF SBR=0.7": [(1.1999, 1.2470, 0.0427), (1.2384, 1.2750, 0.0331), 241, 33.12, 0.43, 8.3e-6]},
    "T<=2": {"EFM": [(1.0102, 1.0102, 1.9e-9), (1.0046, 1.0079, 1.2e-5), 656, 36.489, 0.98, 9.1e-6],
             "EF SBR=0.7": [(1.0383, 1.0427, 0.0002), (1.0427, 1.0630, 0.0022), 344, 63.04, 0.52, 1.6e-5]},
    "T<=3": {"EFM": [(1.0084, 1.0083, 0.4e-9), (1.0046, 1.0079, 1.2e-5), 720, 45, 0.99, 1.1e-5],
             "EF SBR=0.7": [(1.0372, 1.0347, 2.5e-5), (1.0500, 1.0589, 0.0015), 369, 65.34, 0.51, 1.6e-5]},
}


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
    ap.add_argument("--polish-start", type=float, default=None,
                    help="EFM's polish_start (px; default: EFM's default); a search knob")
    ap.add_argument("--polish-continuation", type=int, choices=(0, 1), default=None,
                    help="efm(polish_continuation=bool); default: efm's default")
    ap.add_argument("--polish-exclusive", type=int, choices=(0, 1), default=None,
                    help="EFM's polish_exclusive (default: EFM's default); a search knob")
    ap.add_argument("--only-efm", action="store_true")
    ap.add_argument("--skip-efm", action="store_true", help="run the EF baseline row only")
    ap.add_argument("--views", action="store_true",
                    help="also run 'EFM+views': efm(proposals=fit_view_proposals(...)) from affine view simulation")
    ap.add_argument("--pearl-refit", nargs="*", default=None, choices=["ste", "squared"],
                    help="PEARL's refit (pearl(refit=...)); several values run each method once per value in the "
                         "same session (rows suffixed [refit=...]); default: PEARL's default")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None, help="default benchmarks/results/efm_table2[_merton].json")
    args = ap.parse_args(argv)
    if args.quick:
        args.runs = 2
    if args.out is None:
        args.out = "benchmarks/results/efm_table2_merton.json" if args.scene == "merton" \
            else "benchmarks/results/efm_table2.json"
    if args.scene == "merton":
        scene = merton_scene(tuple(args.pair), n_planes=2, margin=args.margin, max_features=args.max_features)
    else:
        scene = adelaide_scene(args.scene, margin=args.margin, max_features=args.max_features)
    f1, f2, name = scene.f1, scene.f2, scene.name
    planes = list(range(scene.n_models))
    out = {"command": " ".join(sys.argv), "scene": name, "n_features": [len(f1), len(f2)],
           "max_features": args.max_features, "label_cost_per_T": args.label_cost, "label_rule": args.label_rule,
           "polish_proposals": args.polish_proposals, "restarts": args.restarts,
           "polish_radius": args.polish_radius, "polish_start": args.polish_start,
           "polish_exclusive": args.polish_exclusive, "polish_continuation": args.polish_continuation,
           "region_features": [list(c) for c in scene.region_features()],
           "runs": args.runs, "loadavg_start": os.getloadavg(), "thresholds": {}, "paper": PAPER}
    print(f"{name}: |F_l|={len(f1)} |F_r|={len(f2)}, {len(planes)} planes, region features "
          f"{out['region_features']}", flush=True)
    for T in args.thresholds:
        t0 = time.perf_counter()
        gt = scene.ground_truth(threshold=T, n_restarts=args.gt_restarts, seed=0)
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
        if args.polish_start is not None:
            kw["polish_start"] = args.polish_start if args.polish_start > 0 else None
        if args.polish_exclusive is not None:
            kw["polish_exclusive"] = bool(args.polish_exclusive)
        if args.polish_continuation is not None:
            kw["polish_continuation"] = bool(args.polish_continuation)
        methods = {}
        for pr in (args.pearl_refit or [None]):
            sfx = "" if pr is None else f" [refit={pr}]"
            pk = {} if pr is None else {"pearl_kwargs": {"refit": pr}}
            if not args.skip_efm:
                methods[f"EFM (efm2){sfx}"] = (lambda pk: lambda s: efm(f1, f2, threshold=T, seed=s, variant="efm2",
                                                                         label_cost=beta, **kw, **pk))(pk)
            if not args.only_efm:
                methods[f"EF SBR=0.7{sfx}"] = (lambda pk: lambda s: efm(f1, f2, threshold=T, seed=s, variant="ef",
                                                                         sbr=0.7, label_cost=beta, **pk))(pk)
        if args.views:
            from fitmatch.algorithms.view_proposals import detect_affine, fit_view_proposals

            if "view_features" not in out:
                t = time.perf_counter()
                views = detect_affine(scene.images[0]), detect_affine(scene.images[1])
                out["view_features"] = [len(views[0]), len(views[1])]
                out["seconds_view_detect"] = time.perf_counter() - t
            methods["EFM+views (efm2)"] = (lambda T: lambda s: efm(
                f1, f2, threshold=T, seed=s, variant="efm2", label_cost=beta,
                proposals=fit_view_proposals(*views, T, seed=s), **kw))(T)
        for name, fn in methods.items():
            runs = []
            t = time.perf_counter()
            for s in range(args.runs):
                res = fn(s)
                sc = match_scores(res.models, res.matches, gt, f1.xy, f2.xy)
                roc = sc.roc
                runs.append({"GQ": sc.gq.tolist(), "TP": roc.TP, "FP": roc.FP, "TPR": roc.TPR, "FPR": roc.FPR,
                             "n_models": len(res.models), "n_matches": int(len(res.matches)),
                             "TP_per_plane": sc.tp_per_model.tolist(),
                             "energy": float(res.energy_trace[-1]["energy"])})
            row = {"GQ_per_model": [summarize([r["GQ"][k] for r in runs]) for k in range(len(planes))],
                   "TP": float(np.mean([r["TP"] for r in runs])), "FP": float(np.mean([r["FP"] for r in runs])),
                   "TPR": float(np.mean([r["TPR"] for r in runs])), "FPR": float(np.mean([r["FPR"] for r in runs])),
                   "n_models_mean": float(np.mean([r["n_models"] for r in runs])),
                   "plane_found": [int(sum(r["TP_per_plane"][k] >= 0.5 * rec["P_per_model"][k] for r in runs))
                                   for k in range(len(planes))],
                   "runs": runs,
                   "seconds_per_run": (time.perf_counter() - t) / args.runs, "loadavg_end": os.getloadavg()}
            rec["methods"][name] = row
            gqs = " | ".join(f"{g['median']:.4f} {g['mean']:.4f} {g['variance']:.1e}" for g in row["GQ_per_model"])
            print(f"   {name:12s} GQ(med mean var per plane) {gqs}  TP {row['TP']:.1f} FP {row['FP']:.2f} "
                  f"TPR {row['TPR']:.3f} FPR {row['FPR']:.2e} models {row['n_models_mean']:.1f} "
                  f"plane found (>= half its GT matches) {row['plane_found']}/{args.runs} "
                  f"{row['seconds_per_run']:.1f}s/run", flush=True)
        out["thresholds"][f"T<={T:g}"] = rec
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    out["loadavg_end"] = os.getloadavg()
    Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
