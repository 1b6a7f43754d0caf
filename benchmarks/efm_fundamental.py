"""EFM with fundamental matrices on the 11 AdelaideRMF-F pairs: motions found, against sequential
USAC_MAGSAC on SIFT ratio matches and PEARL-F on the labelled matches.

Per pair (images + hand-labelled matches; each label k >= 1 is one rigid motion) and method, every
returned fundamental matrix is scored on each motion's labelled matches by the Sampson distance
(px); a motion's best model is the one with the lowest median. A motion is *found* when that median
is <= 1 px and at least 60 % of the motion's labelled matches are within 2 px. Also: the matches
the method assigns to that model ("matches"), and seconds per pair.

Seconds are wall time per pair; ``cpu_seconds`` the process's CPU time (all its threads) over the
same call, which depends less on the machine's load.

Methods:

* ``magsac``: OpenCV SIFT (all features), ratio 0.8, then sequential ``cv2.findFundamentalMat``
  (USAC_MAGSAC, 1 px, confidence 0.999, 10 000 iterations): after each model its inliers are
  removed; up to 6 models, stopping at a model with fewer than 15 inliers;
* ``pearl``: ``fitmatch.pearl(src, dst, model="fundamental")`` on the labelled matches (given the
  matches, as in the multi-model benchmarks);
* ``efm``: ``fitmatch.efm(f1, f2, model="fundamental")`` on the same SIFT features (no labelled
  matches used); scored are ``res.refined_models``, the models after efm's own final refit.

    PYTHONPATH=src python benchmarks/efm_fundamental.py [--methods magsac pearl efm] [--seeds 1]
        [--scenes ...] [--quick]

Writes benchmarks/results/efm_fundamental.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

SCENES = ["biscuit", "biscuitbook", "boardgame", "book", "breadcartoychips", "breadcube", "breadcubechips",
          "breadtoycar", "carchipscube", "cubechips", "toycubecar"]


def label_cost_arg(text):
    """--label-cost: a number (β) or a rule name such as ``n/25`` (passed to efm as given)."""
    try:
        return float(text)
    except ValueError:
        return text


def load(scene):
    from fitmatch.datasets import require

    d = require("adelaidermf_fundamental")
    pts = np.loadtxt(d / f"{scene}_pts.txt")
    return d / f"{scene}A.png", d / f"{scene}B.png", pts[:, [0, 1]], pts[:, [3, 4]], pts[:, 6].astype(int)


def sequential_magsac(f1, f2, seed, threshold=1.0, max_models=6, min_inliers=15):
    import cv2

    from fitmatch.features import match_ratio

    m = match_ratio(f1, f2, 0.8)
    src, dst = f1.xy[m[:, 0]], f2.xy[m[:, 1]]
    idx = np.arange(len(m))
    models, labels = [], np.full(len(m), -1)
    cv2.setRNGSeed(int(seed))
    while len(models) < max_models and len(idx) >= max(min_inliers, 8):
        F, mask = cv2.findFundamentalMat(src[idx], dst[idx], cv2.USAC_MAGSAC, threshold, 0.999, 10000)
        if F is None or mask is None or F.shape != (3, 3):
            break
        inl = mask.ravel().astype(bool)
        if inl.sum() < min_inliers:
            break
        labels[idx[inl]] = len(models)
        models.append(F)
        idx = idx[~inl]
    keep = labels >= 0
    return models, m[keep], labels[keep]


def score(models, labels_of_matches, src, dst, gt):
    """Per motion: best model's median Sampson error, fraction within 2 px, and its match count."""
    from fitmatch.models.fundamental import sampson_distance

    out = []
    for k in sorted(set(gt[gt > 0].tolist())):
        sel = gt == k
        best = None
        for h, F in enumerate(models):
            e = sampson_distance([np.asarray(F, float)], src[sel], dst[sel])[:, 0]
            med = float(np.median(e))
            if best is None or med < best[0]:
                best = (med, float(np.mean(e <= 2.0)), h)
        if best is None:
            out.append({"motion": k, "n": int(sel.sum()), "median": float("inf"), "within2": 0.0, "found": False,
                        "matches": 0})
            continue
        med, w2, h = best
        out.append({"motion": k, "n": int(sel.sum()), "median": med, "within2": w2, "model": h,
                    "found": bool(med <= 1.0 and w2 >= 0.6), "matches": int(np.sum(labels_of_matches == h))})
    return out


def off_motion_fraction(matches, f1, f2, src, dst, gt, radius=2.0):
    """Share of a method's matches within ``radius`` px (Sampson) of no labelled motion's F (each
    motion's F fitted by 8-point + LM on its labelled matches): pairs that no labelled motion explains."""
    from fitmatch.models.fundamental import eight_point, refine_fundamental, sampson_distance

    if matches is None or len(matches) == 0:
        return None
    Fs = [refine_fundamental(eight_point(src[gt == k], dst[gt == k]), src[gt == k], dst[gt == k])
          for k in sorted(set(gt[gt > 0].tolist()))]
    e = sampson_distance(Fs, f1.xy[matches[:, 0]], f2.xy[matches[:, 1]])
    return float(np.mean(e.min(axis=1) > radius))


def refit_rows(row, res, f1, f2, src, dst, gt, radii):
    """One row per radius k: ``row`` with EFM's models re-fitted by ``final_fundamental`` at k·T (the
    matches and labels are EFM's; seconds add the refit's)."""
    from fitmatch.algorithms.efm.final_refit import final_fundamental
    from fitmatch.algorithms.efm.problem import Problem

    out = []
    p = res.parameters
    for k in radii:
        t, cpu = time.perf_counter(), time.process_time()
        P = Problem(f1, f2, p["threshold"], p["label_cost"], 0.0, 0, model="fundamental",
                    descriptor_rank=p.get("descriptor_rank", 0))
        models = [final_fundamental(P, F, k * p["threshold"]) for F in res.models]
        sec, cpu = time.perf_counter() - t, time.process_time() - cpu
        per = score(models, res.labels, src, dst, gt)
        out.append({**row, "method": f"efm+refit{k:g}", "seconds": row["seconds"] + sec, "refit_seconds": sec,
                    "cpu_seconds": row["cpu_seconds"] + cpu, "motions": per})
        print(f"    refit {k:g}·T ({sec:.2f}s) found {sum(m['found'] for m in per)}/{len(per)} | " +
              " ".join(f"m{m['motion']}: {m['median']:.2f}px {m['within2']:.2f}" for m in per), flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", nargs="*", default=SCENES)
    ap.add_argument("--methods", nargs="*", default=["magsac", "pearl", "efm"])
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + seeds - 1")
    ap.add_argument("--threshold", type=float, default=None, help="efm's T (px); default: efm's default for F")
    ap.add_argument("--label-cost", type=label_cost_arg, default=None,
                    help="efm's β (a number, or a feature-count rule 'n/K'); default: efm's default for F")
    ap.add_argument("--restarts", type=int, default=None, help="efm's restarts; default: efm's default")
    ap.add_argument("--smoothness", type=float, default=None, help="efm's λ; default: efm's default")
    ap.add_argument("--residual-proposals", type=int, default=None,
                    help="efm's residual_proposals; default: efm's default")
    ap.add_argument("--n-proposals", type=int, default=None, help="efm's n_proposals; default: efm's default")
    ap.add_argument("--descriptor-rank", type=int, default=None,
                    help="efm's descriptor_rank; default: efm's default for F")
    ap.add_argument("--final-refit", type=float, default=None,
                    help="efm's final_refit (scored: res.refined_models); default: efm's default for F")
    ap.add_argument("--split-proposals", type=int, default=None,
                    help="efm's split_proposals; default: efm's default for F")
    ap.add_argument("--screen-runs", type=int, default=None,
                    help="efm's screen_runs (first PEARL steps screened; the restarts of lowest E1 continue); "
                         "default: efm's default")
    ap.add_argument("--tol", type=float, default=None, help="efm's tol; default: efm's default for F")
    ap.add_argument("--final-radii", type=float, nargs="*", default=[],
                    help="also score each returned model re-fitted on its one-model matching at these multiples "
                         "of T (final_fundamental), as extra rows of the same run (method efm+refitK)")
    ap.add_argument("--variant", default=None, help="efm's variant; default: efm's default")
    ap.add_argument("--quick", action="store_true", help="3 scenes")
    ap.add_argument("--out", default="benchmarks/results/efm_fundamental.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.scenes = ["biscuitbook", "breadcube", "cubechips"]
    import os

    from fitmatch.features import detect

    rows = []
    load_start = os.getloadavg()
    for scene in args.scenes:
        ia, ib, src, dst, gt = load(scene)
        f1, f2 = detect(ia), detect(ib)
        for method in args.methods:
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                t, cpu = time.perf_counter(), time.process_time()
                extra = {}
                if method == "magsac":
                    models, matches, labels = sequential_magsac(f1, f2, seed)
                elif method == "pearl":
                    from fitmatch import pearl

                    res = pearl(src, dst, model="fundamental", seed=seed)
                    models, labels = list(res.models), np.asarray(res.labels)
                    matches = None
                elif method == "efm":
                    from fitmatch import efm

                    kw = {} if args.threshold is None else {"threshold": args.threshold}
                    if args.label_cost is not None:
                        kw["label_cost"] = args.label_cost
                    if args.smoothness is not None:
                        kw["smoothness"] = args.smoothness
                    if args.restarts is not None:
                        kw["restarts"] = args.restarts
                    if args.variant is not None:
                        kw["variant"] = args.variant
                    if args.n_proposals is not None:
                        kw["n_proposals"] = args.n_proposals
                    if args.residual_proposals is not None:
                        kw["residual_proposals"] = args.residual_proposals
                    if args.tol is not None:
                        kw["tol"] = args.tol
                    if args.descriptor_rank is not None:
                        kw["descriptor_rank"] = args.descriptor_rank
                    if args.split_proposals is not None:
                        kw["split_proposals"] = args.split_proposals
                    if args.final_refit is not None:
                        kw["final_refit"] = args.final_refit
                    if args.screen_runs is not None:
                        kw["screen_runs"] = args.screen_runs
                    res = efm(f1, f2, model="fundamental", seed=seed, **kw)
                    # the returned models after efm's own final refit (copies of res.models when it is off)
                    models, matches, labels = res.refined_models, res.matches, res.labels
                    extra = {"timings": res.timings, "candidate_stats": res.candidate_stats,
                             "label_cost": res.parameters["label_cost"], "energy": res.energy,
                             "restart_energies": res.restart_energies,
                             # the energy's own models (before the final refit), scored the same way
                             "motions_unrefined": score(res.models, res.labels, src, dst, gt)}
                else:
                    raise SystemExit(f"unknown method {method}")
                sec, cpu = time.perf_counter() - t, time.process_time() - cpu
                per = score(models, labels, src, dst, gt)
                row = {"scene": scene, "method": method, "seed": seed, "seconds": sec, "cpu_seconds": cpu,
                       "n_models": len(models),
                       "n_features": [len(f1), len(f2)], "motions": per,
                       "n_matches": int(len(labels)), "loadavg": os.getloadavg(),
                       "off_motion_fraction": off_motion_fraction(matches, f1, f2, src, dst, gt), **extra}
                rows.append(row)
                if method == "efm":
                    rows += refit_rows(row, res, f1, f2, src, dst, gt, args.final_radii)
                print(f"{scene:17s} {method:7s} s{seed} {sec:6.2f}s models {len(models)} found "
                      f"{sum(m['found'] for m in per)}/{len(per)} | " +
                      " ".join(f"m{m['motion']}: {m['median']:.2f}px {m['within2']:.2f} ({m['matches']})" for m in per)
                      + ("" if row["off_motion_fraction"] is None else f" | off-motion {row['off_motion_fraction']:.2f}"),
                      flush=True)
    summary = {}
    for method in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == method]
        mot = [m for r in rs for m in r["motions"]]
        if not mot:
            continue
        summary[method] = {"motions_found": int(sum(m["found"] for m in mot)), "motions": len(mot),
                           "fraction_found": float(np.mean([m["found"] for m in mot])),
                           "seconds_mean": float(np.mean([r["seconds"] for r in rs])),
                           "seconds_max": float(np.max([r["seconds"] for r in rs])),
                           "cpu_seconds_mean": float(np.mean([r.get("cpu_seconds", np.nan) for r in rs])),
                           "cpu_seconds_max": float(np.max([r.get("cpu_seconds", np.nan) for r in rs])),
                           "median_of_medians": float(np.median([m["median"] for m in mot]))}
        base = {(r["scene"], r["seed"]): r["seconds"] for r in rows if r["method"] == "magsac"}
        ratios = [r["seconds"] / base[(r["scene"], r["seed"])] for r in rs if (r["scene"], r["seed"]) in base]
        if ratios and method != "magsac":  # time per pair over the MAGSAC baseline's on the same pair, same run
            summary[method]["seconds_over_magsac_median"] = float(np.median(ratios))
            summary[method]["seconds_over_magsac_total"] = float(
                sum(r["seconds"] for r in rs) / sum(base[(r["scene"], r["seed"])] for r in rs))
    print("method       found / motions   fraction   s/pair mean (max)   CPU s/pair mean (max)")
    for k, s in summary.items():
        print(f"{k:12s} {s['motions_found']:5d} / {s['motions']:<5d}     {s['fraction_found']:.3f}      "
              f"{s['seconds_mean']:.2f} ({s['seconds_max']:.2f})      {s['cpu_seconds_mean']:.2f} ({s['cpu_seconds_max']:.2f})"
              + (f"   time / MAGSAC per pair: median {s['seconds_over_magsac_median']:.1f}x"
                 if "seconds_over_magsac_median" in s else ""))
    out = {"command": " ".join(sys.argv), "loadavg_start": load_start, "loadavg_end": os.getloadavg(),
           "rows": rows, "summary": summary}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
