"""Table 1 of Isack & Boykov: Oxford Graffiti img1 -> img2..img6, EFM vs EF (SBR 0.6/0.7/0.8) vs
OpenCV USAC_MAGSAC on the SBR matches, against the section-4 ground truth started from H1toNp.

    PYTHONPATH=src python benchmarks/efm_table1.py [--runs 50] [--pairs 2 3 4 5 6] [--quick]
        [--only-efm | --skip-efm] [--restarts N] [--polish N] [--final-refit K] [--final-fit FIT]

GQ and TP/FP are those of ``res.models`` (the energy's models and matches, as in the paper); every
EFM/EF row also scores the same runs' ``res.refined_models`` (GQ and the grid error to H1toNp). Per
pair, the dataset's H1toNp and the Gold Standard fit of the ground-truth matching are scored by GQ
as well (GQ = 1 is the summed-STE fit of the ground-truth matching, not the true homography).

Prints the table and writes benchmarks/results/efm_table1.json.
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
from fitmatch.datasets.image_pairs import oxford_graf
from fitmatch.evaluation.ground_truth import ground_truth
from fitmatch.evaluation.roc import gq_per_model, roc_attributes, summarize
from fitmatch.features import detect, match_ratio
from fitmatch.geometry.homography import apply_homography
from fitmatch.geometry.homography_ml import refine_homography

PAPER = {  # Table 1, single-model blocks: (GQ median, mean, var, TP, FP, TPR, FPR)
    "small": {"EFM": (1.0048, 1.0074, 4.0e-6, 824, 18.08, 0.98, 2.3e-6),
              "EF SBR=0.6": (1.0386, 1.0475, 1.0e-3, 602, 31.66, 0.72, 4.1e-6),
              "EF SBR=0.7": (1.0415, 1.0519, 1.3e-3, 652, 41.14, 0.78, 5.2e-6),
              "EF SBR=0.8": (1.0460, 1.0521, 8.0e-4, 691, 51.60, 0.82, 6.6e-6)},
    "medium": {"EFM": (1.0183, 1.0194, 1.0e-6, 501, 26.96, 0.97, 3.1e-6),
               "EF SBR=0.6": (1.1742, 1.3031, 1.71e-1, 94, 19.18, 0.18, 2.2e-6),
               "EF SBR=0.7": (1.1989, 1.3012, 8.64e-2, 171, 33.22, 0.33, 3.8e-6),
               "EF SBR=0.8": (1.0806, 1.2594, 1.09, 256, 49.20, 0.49, 5.6e-6)},
    "large": {"EFM": (1.0523, 1.0698, 2.0e-3, 300, 15.72, 0.96, 1.7e-6),
              "EF SBR=0.6": (2.6412, 2.6413, 1.3e-6, 9, 2, 0.03, 2.2e-7),
              "EF SBR=0.7": (1.8993, 2.2440, 1.22, 19, 5.48, 0.06, 5.9e-7),
              "EF SBR=0.8": (2.4915, 3.8799, 9.31, 36, 13.04, 0.12, 1.4e-6)},
}


def magsac(f1, f2, sbr, T, seed):
    import cv2

    m = match_ratio(f1, f2, sbr)
    if len(m) < 4:
        return [], np.zeros((0, 2), np.int64)
    cv2.setRNGSeed(int(seed))
    H, mask = cv2.findHomography(f1.xy[m[:, 0]], f2.xy[m[:, 1]], cv2.USAC_MAGSAC, T)
    if H is None:
        return [], np.zeros((0, 2), np.int64)
    return [H], m[mask.ravel().astype(bool)]


def grid_error(models, H, shape1, shape2, step=20.0):
    """Median distance (px, image 2) between the map of H (the data's H1toNp) and the closest of
    ``models`` over a grid of image-1 points that H maps inside image 2; inf without a model."""
    if not len(models):
        return float("inf")
    h1, w1 = shape1
    h2, w2 = shape2
    g = np.mgrid[step / 2:w1:step, step / 2:h1:step].reshape(2, -1).T
    q = apply_homography(H, g)
    inside = (q[:, 0] >= 0) & (q[:, 0] < w2) & (q[:, 1] >= 0) & (q[:, 1] < h2)
    g, q = g[inside], q[inside]
    with np.errstate(all="ignore"):
        return float(min(np.median(np.linalg.norm(apply_homography(G, g) - q, axis=1)) for G in models))


def evaluate(models, matches, gt, f1, f2, H=None):
    roc = roc_attributes(matches, gt.matches, len(f1), len(f2))
    g = gq_per_model(models, gt.models, f1.xy, f2.xy, gt.matches, gt.labels)
    out = {"GQ": float(g[0]), "TP": roc.TP, "FP": roc.FP, "TPR": roc.TPR, "FPR": roc.FPR, "P": roc.P, "N": roc.N}
    if H is not None:
        out["grid_err"] = grid_error(models, H, f1.image_shape, f2.image_shape)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--pairs", type=int, nargs="*", default=[2, 3, 4, 5, 6])
    ap.add_argument("--threshold", type=float, default=2.0)
    ap.add_argument("--gt-restarts", type=int, default=41,
                    help="section-4 restarts: the first from H1toNp, the others from H1toNp perturbed")
    ap.add_argument("--gt-sigmas", type=float, nargs="*", default=[1.0, 2.0, 4.0, 8.0],
                    help="perturbations (px) cycled over the restarts (never started from any method's output)")
    ap.add_argument("--variant", default="efm2")
    ap.add_argument("--max-features", type=int, default=0)
    ap.add_argument("--polish", type=int, default=None, help="efm(polish_proposals=N); default: efm's default")
    ap.add_argument("--only-efm", action="store_true", help="run the EFM row only (baselines skipped)")
    ap.add_argument("--skip-efm", action="store_true", help="run the baseline rows only (EF, MAGSAC)")
    ap.add_argument("--restarts", type=int, default=None, help="efm(restarts=N); default: efm's default")
    ap.add_argument("--pearl-refit", nargs="*", default=None, choices=["ste", "squared"],
                    help="PEARL's refit (pearl(refit=...)) for EF and EFM; several values run each method once per "
                         "value in the same session (rows suffixed [refit=...]); default: PEARL's default")
    ap.add_argument("--polish-start", type=float, default=None,
                    help="efm(polish_start=PX); 0 = None (one loose stage); default: efm's default")
    ap.add_argument("--polish-continuation", type=int, choices=(0, 1), default=None,
                    help="efm(polish_continuation=bool); default: efm's default")
    ap.add_argument("--polish-exclusive", type=int, choices=(0, 1), default=None,
                    help="efm(polish_exclusive=bool); default: efm's default")
    ap.add_argument("--views", action="store_true",
                    help="also run 'EFM+views': efm(proposals=...) from affine view simulation "
                         "(fitmatch.view_proposals; detection once per pair, the fit per run)")
    ap.add_argument("--max-tilt", type=float, default=2.0, help="view simulation's largest tilt (--views)")
    ap.add_argument("--final-refit", type=float, default=None,
                    help="efm(final_refit=K) (0: no refit); default: efm's default")
    ap.add_argument("--final-fit", default=None, help="efm(final_fit=...); default: efm's default")
    ap.add_argument("--quick", action="store_true", help="3 runs, pairs 2 and 4")
    ap.add_argument("--out", default="benchmarks/results/efm_table1.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.runs, args.pairs = 3, [2, 4]
    T = args.threshold
    out = {"command": " ".join(sys.argv), "threshold": T, "runs": args.runs, "variant": args.variant,
           "restarts": args.restarts, "polish_start": args.polish_start,
           "polish_exclusive": args.polish_exclusive, "polish_continuation": args.polish_continuation,
           "loadavg_start": os.getloadavg(), "pairs": {}}
    for n in args.pairs:
        pair = oxford_graf(n)
        t = time.perf_counter()
        f1, f2 = detect(pair.image_a, args.max_features), detect(pair.image_b, args.max_features)
        t_feat = time.perf_counter() - t
        t = time.perf_counter()
        gt = ground_truth(f1, f2, [pair.H], threshold=T, n_restarts=args.gt_restarts, seed=0,
                          start_sigma=args.gt_sigmas)
        t_gt = time.perf_counter() - t
        # the earlier, narrower ground truth (5 restarts, sigma T/2), kept for comparison
        gt5 = ground_truth(f1, f2, [pair.H], threshold=T, n_restarts=5, seed=0)
        rec = {"n_features": [len(f1), len(f2)], "P": len(gt.matches), "gt_objective": gt.objective,
               "gt_restart_objectives": gt.restart_objectives, "seconds_features": t_feat, "seconds_gt": t_gt,
               "gt_sigmas": args.gt_sigmas, "P_gt5": len(gt5.matches), "gt5_objective": gt5.objective,
               "gt5_vs_gt_TP": roc_attributes(gt5.matches, gt.matches, len(f1), len(f2)).TP,
               "methods": {}}
        print(f"graf 1->{n}: |F_l|={len(f1)} |F_r|={len(f2)} P={len(gt.matches)} GT objective {gt.objective[0]:.2f} "
              f"(GT {t_gt:.1f}s; 5-restart sigma-T/2 GT: P={len(gt5.matches)}, objective {gt5.objective[0]:.2f}, "
              f"{rec['gt5_vs_gt_TP']} matches in common)", flush=True)
        if len(gt.matches) < 4:
            print("  ground truth has fewer than 4 matches; skipped", flush=True)
            out["pairs"][str(n)] = rec
            continue
        GQ_gt_self = gq_per_model(gt.models, gt.models, f1.xy, f2.xy, gt.matches, gt.labels)
        rec["GQ_of_gt_model"] = float(GQ_gt_self[0])
        # the 5-restart ground truth scored as if it were a method: how well-defined the ground truth is
        rec["gt5_as_method"] = evaluate(gt5.models, gt5.matches, gt, f1, f2, pair.H)
        print(f"  5-restart GT scored against the GT: GQ {rec['gt5_as_method']['GQ']:.4f} TPR "
              f"{rec['gt5_as_method']['TPR']:.3f}", flush=True)
        rec["grid_err_of_gt_model"] = grid_error(gt.models, pair.H, f1.image_shape, f2.image_shape)
        # what GQ rewards: GQ = 1 is the summed-STE fit of the GT matching (the GT model). Scored the
        # same way: the dataset's own homography, and the Gold Standard (Sampson) fit of the GT matching
        src, dst = f1.xy[gt.matches[:, 0]], f2.xy[gt.matches[:, 1]]
        gs = refine_homography(src, dst, gt.models[0], cost="sampson")
        rec["GQ_of_H1toNp"] = float(gq_per_model([pair.H], gt.models, f1.xy, f2.xy, gt.matches, gt.labels)[0])
        rec["GQ_of_gt_gold_standard"] = float(gq_per_model([gs], gt.models, f1.xy, f2.xy, gt.matches, gt.labels)[0])
        rec["grid_err_of_gt_gold_standard"] = grid_error([gs], pair.H, f1.image_shape, f2.image_shape)
        print(f"  GQ of H1to{n}p itself {rec['GQ_of_H1toNp']:.4f}; Gold Standard fit of the GT matching: GQ "
              f"{rec['GQ_of_gt_gold_standard']:.4f}, vs H1to{n}p {rec['grid_err_of_gt_gold_standard']:.2f} px",
              flush=True)
        rec["grid_err_of_gt5_model"] = grid_error(gt5.models, pair.H, f1.image_shape, f2.image_shape)
        print(f"  GT model vs H1to{n}p: {rec['grid_err_of_gt_model']:.2f} px (5-restart GT model "
              f"{rec['grid_err_of_gt5_model']:.2f} px)", flush=True)
        efm_kw = {**({} if args.polish is None else {"polish_proposals": args.polish}),
                  **({} if args.restarts is None else {"restarts": args.restarts}),
                  **({} if args.polish_start is None else
                     {"polish_start": args.polish_start if args.polish_start > 0 else None}),
                  **({} if args.polish_exclusive is None else {"polish_exclusive": bool(args.polish_exclusive)}),
                  **({} if args.polish_continuation is None else
                     {"polish_continuation": bool(args.polish_continuation)}),
                  **({} if args.final_refit is None else {"final_refit": args.final_refit}),
                  **({} if args.final_fit is None else {"final_fit": args.final_fit})}
        methods = {}
        for pr in (args.pearl_refit or [None]):
            sfx = "" if pr is None else f" [refit={pr}]"
            pk = {} if pr is None else {"pearl_kwargs": {"refit": pr}}
            if not args.skip_efm:
                methods[f"EFM ({args.variant}){sfx}"] = (lambda pk: lambda s: efm(
                    f1, f2, threshold=T, seed=s, variant=args.variant, **efm_kw, **pk))(pk)
            for r in (() if args.only_efm else (0.6, 0.7, 0.8)):
                methods[f"EF SBR={r}{sfx}"] = (lambda r, pk: lambda s: efm(f1, f2, threshold=T, seed=s, variant="ef",
                                                                           sbr=r, **pk))(r, pk)
        if args.views and not args.skip_efm:
            from fitmatch.algorithms.view_proposals import detect_affine, fit_view_proposals

            t = time.perf_counter()
            a1, a2 = detect_affine(pair.image_a, args.max_tilt), detect_affine(pair.image_b, args.max_tilt)
            rec["seconds_view_detect"] = time.perf_counter() - t
            rec["n_view_features"] = [len(a1), len(a2)]
            print(f"  view features {len(a1)} / {len(a2)} ({rec['seconds_view_detect']:.1f}s, once per pair; "
                  "not in s/run)", flush=True)
            methods[f"EFM+views ({args.variant})"] = lambda s: efm(
                f1, f2, threshold=T, seed=s, variant=args.variant,
                proposals=fit_view_proposals(a1, a2, T, seed=s), **efm_kw)
        for r in (() if args.only_efm else (0.6, 0.7, 0.8)):
            methods[f"MAGSAC SBR={r}"] = (lambda r: lambda s: magsac(f1, f2, r, T, s))(r)
        for name, fn in methods.items():
            runs, secs, timings, runs5, energies, refined = [], [], [], [], [], []
            for s in range(args.runs):
                t = time.perf_counter()
                try:
                    res = fn(s)
                except Exception as exc:  # recorded, not hidden: a failed run counts as GQ = inf, no matches
                    runs.append({"GQ": float("inf"), "TP": 0, "FP": 0, "TPR": 0.0, "FPR": 0.0, "error": str(exc)})
                    secs.append(time.perf_counter() - t)
                    continue
                secs.append(time.perf_counter() - t)
                if isinstance(res, tuple):
                    models, matches = res
                else:
                    models, matches = res.models, res.matches
                    timings.append(res.timings)
                    energies.append(res.energy)
                runs.append(evaluate(models, matches, gt, f1, f2, pair.H))
                runs5.append(evaluate(models, matches, gt5, f1, f2))
                if not isinstance(res, tuple) and res.models:  # the same run's final refits (identical matches)
                    refined.append(evaluate(res.refined_models, matches, gt, f1, f2, pair.H))
            gqs = [r["GQ"] for r in runs]
            row = {**{f"GQ_{k}": v for k, v in summarize(gqs).items()},
                   "TP": float(np.mean([r["TP"] for r in runs])), "FP": float(np.mean([r["FP"] for r in runs])),
                   "TPR": float(np.mean([r["TPR"] for r in runs])), "FPR": float(np.mean([r["FPR"] for r in runs])),
                   "seconds_mean": float(np.mean(secs)), "n_runs": len(runs), "loadavg_end": os.getloadavg(),
                   "n_errors": sum("error" in r for r in runs)}
            row["vs_gt5"] = {"GQ_median": float(np.median([r["GQ"] for r in runs5])),
                             "TP": float(np.mean([r["TP"] for r in runs5])), "FP": float(np.mean([r["FP"] for r in runs5])),
                             "TPR": float(np.mean([r["TPR"] for r in runs5]))}
            row["per_run"] = [{k: r[k] for k in ("GQ", "TP", "FP", "grid_err") if k in r} for r in runs]
            row["grid_err_median"] = float(np.median([r.get("grid_err", np.inf) for r in runs]))
            if energies:
                row["energies"] = energies
            if timings:
                row["timings_mean"] = {k: float(np.mean([t[k] for t in timings])) for k in timings[0]}
            if refined and any(t.get("final_refit", 0) > 0 for t in timings):
                row["refined_models"] = {"GQ_median": float(np.median([r["GQ"] for r in refined])),
                                         "grid_err_median": float(np.median([r["grid_err"] for r in refined])),
                                         "per_run": [{k: r[k] for k in ("GQ", "grid_err")} for r in refined]}
            rec["methods"][name] = row
            print(f"  {name:16s} GQ med {row['GQ_median']:.4f} mean {row['GQ_mean']:.4f} var {row['GQ_variance']:.2e} "
                  f"TP {row['TP']:.1f} FP {row['FP']:.2f} TPR {row['TPR']:.3f} FPR {row['FPR']:.2e} "
                  f"{row['seconds_mean']:.2f}s/run | H1toNp grid err med {row['grid_err_median']:.2f}px | vs 5-restart GT: GQ med {row['vs_gt5']['GQ_median']:.4f} "
                  f"TPR {row['vs_gt5']['TPR']:.3f}", flush=True)
            if "refined_models" in row:
                print(f"  {name:16s} refined_models: GQ med {row['refined_models']['GQ_median']:.4f} | H1toNp grid err "
                      f"med {row['refined_models']['grid_err_median']:.2f}px", flush=True)
        out["pairs"][str(n)] = rec
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    out["paper"] = PAPER
    out["loadavg_end"] = os.getloadavg()
    Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
