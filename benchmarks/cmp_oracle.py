"""How close can any homography come to a CMP pair's hand-checked points, and how close do the methods come?

The hard-pairs and accuracy benchmarks score a homography ``H`` on a CMP pair by the mean transfer
error ``mean_i ||H a_i - b_i||`` (px) over the pair's hand-checked points (``_pts.txt`` rows with
flag 1, loaded as ``cmp_homogr(name).gt_points``; ``a_i`` in image A, ``b_i`` in image B); the goal
is 3 px. This script puts that score beside three references:

1. **Oracles on the hand-checked points themselves**: the dataset's reference homography
   (``<name>_model.txt``, inverted to map A -> B), the normalised DLT of the 8 correspondences, their
   least-squares fit (:func:`~fitmatch.algorithms.robust_homography.lsq_homography`) and their
   minimax fit (:func:`~fitmatch.algorithms.robust_homography.linf_homography`, on
   ``max(|dx|, |dy|)``). These bound what any homography can score.
2. **The image content at the same points**: image A is warped into image B by a homography and a
   61 px patch around ``H a_i`` is aligned with image B by normalised cross-correlation
   (``ncc_shift`` of benchmarks/cmp_point_check.py, integer shifts up to 20 px), for the reference
   and for every model EFM returns; per point the warp with the highest peak gives ``c_i``, where
   image B shows what image A shows at ``a_i`` (the spread over the warps with peak >= 0.8 is
   printed). The least-squares and minimax homographies of ``a_i -> c_i`` are what a method that
   fitted the scene exactly at these 8 points would return. The minimax optimum is a bound: no
   homography is closer to the content at all 8 points (in ``max(|dx|, |dy|)``, so neither in
   distance). The fits of ``a_i -> b_i + w (c_i - b_i)`` for w between 0 and 1 trace the trade-off
   between the two targets.
3. **The methods**: every model of :func:`~fitmatch.algorithms.efm.images.efm_images` (``models`` and
   ``refined_models``), the Gold Standard fit of all of EFM's matches together (and its one-model
re-matching and refit of all features at 2T and 4T), and the single-model
   peers of benchmarks/efm_accuracy.py (USAC_MAGSAC, PoseLib, pycolmap at 1 / 2 / 3 px,
   ``find_homography`` at 2 px) on the SBR 0.8 matches of the same features.

    PYTHONPATH=src python benchmarks/cmp_oracle.py [--pair BruggeSquare] [--seed 0] [--views always]

Writes benchmarks/results/cmp_oracle_<pair>.json (``_views_always`` appended with ``--views always``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cmp_point_check import ncc_shift  # noqa: E402
from efm_accuracy import peers  # noqa: E402

from fitmatch.algorithms.efm.final_refit import final_homography  # noqa: E402
from fitmatch.algorithms.efm.images import efm_images  # noqa: E402
from fitmatch.algorithms.efm.problem import Problem  # noqa: E402
from fitmatch.algorithms.robust_homography import linf_homography, lsq_homography  # noqa: E402
from fitmatch.datasets.image_pairs import cmp_homogr  # noqa: E402
from fitmatch.features import match_ratio  # noqa: E402
from fitmatch.geometry.homography import apply_homography, dlt_homography  # noqa: E402
from fitmatch.geometry.homography_ml import refine_homography  # noqa: E402


def point_errors(H, a, b):
    """Per-point transfer error ``||H a_i - b_i||`` (px; inf for a missing model)."""
    if H is None or not np.all(np.isfinite(H)):
        return np.full(len(a), np.inf)
    with np.errstate(all="ignore"):
        e = np.linalg.norm(apply_homography(np.asarray(H, float), a) - b, axis=1)
    return np.where(np.isfinite(e), e, 1e6)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pair", default="BruggeSquare")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--views", default="auto", choices=("auto", "never", "always"),
                    help="efm_images(views=): 'always' runs the view stage without the plain run")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    load = [os.getloadavg()]
    pair = cmp_homogr(args.pair)
    a, b = pair.gt_points[:, :2], pair.gt_points[:, 2:]
    A, B = cv2.imread(str(pair.image_a), 0), cv2.imread(str(pair.image_b), 0)
    r = efm_images(pair.image_a, pair.image_b, seed=args.seed, views=args.views)
    res = r.result
    rows = {}

    def add(group, name, H, c=None):
        e = point_errors(H, a, b)
        row = {"group": group, "mean": float(np.mean(e)), "max": float(np.max(e)), "per_point": e.tolist()}
        if c is not None:
            ec = point_errors(H, a, c)
            row.update(content_mean=float(np.mean(ec)), content_max=float(np.max(ec)), content_per_point=ec.tolist())
        rows[name] = row

    # 1. oracles on the hand-checked correspondences
    H_dlt = dlt_homography(a, b)
    H_lsq = lsq_homography(a, b, H_dlt)
    H_inf, _, _ = linf_homography(a, b, H_dlt)
    # 2. the image content at the hand-checked points, from every warp
    warps = [("reference", pair.H)] + [(f"efm refined {k}", np.asarray(H, float)) for k, H in enumerate(res.refined_models)]
    cands = []
    for i in range(len(a)):
        per = []
        for nm, H in warps:
            q = apply_homography(H, a[i:i + 1])[0]
            sh = ncc_shift(A, B, H, q)
            if sh is not None:
                per.append((sh[2], nm, q + np.array(sh[:2])))
        cands.append(per)
    c = np.array([max(p, key=lambda t: t[0])[2] if p else b[i] for i, p in enumerate(cands)])
    spread = [float(max((np.linalg.norm(x[2] - y[2]) for x in p if x[0] >= 0.8 for y in p if y[0] >= 0.8), default=0.0))
              for p in cands]
    add("oracle on the hand-checked points", "reference (_model.txt)", pair.H, c)
    add("oracle on the hand-checked points", "DLT of the hand-checked points", H_dlt, c)
    add("oracle on the hand-checked points", "least squares of the hand-checked points", H_lsq, c)
    add("oracle on the hand-checked points", "minimax of the hand-checked points", H_inf, c)
    C_dlt = dlt_homography(a, c)
    add("fit to the image content", "least squares of the image content", lsq_homography(a, c, C_dlt), c)
    H_cinf, t_cinf, _ = linf_homography(a, c, C_dlt)
    add("fit to the image content", "minimax of the image content", H_cinf, c)
    for w in (0.25, 0.5, 0.75):
        t = b + w * (c - b)
        add("fit to the image content", f"least squares of b + {w:g} (c - b)", lsq_homography(a, t, dlt_homography(a, t)), c)
    # 3. the methods
    counts = np.bincount(res.labels, minlength=len(res.models)) if res.models else []
    for k, (H, G) in enumerate(zip(res.models, res.refined_models)):
        add("EFM (efm_images)", f"EFM model {k} ({counts[k]} matches)", H, c)
        add("EFM (efm_images)", f"EFM refined model {k} ({counts[k]} matches)", G, c)
    if res.models:
        add("EFM (efm_images)", "EFM res.main_model", res.main_model, c)
        m = res.matches
        G = refine_homography(r.f1.xy[m[:, 0]], r.f2.xy[m[:, 1]], res.main_model, cost="sampson")
        add("EFM (efm_images)", f"Gold Standard fit of all {len(m)} EFM matches", G, c)
        T = res.parameters["threshold"]
        P = Problem(r.f1, r.f2, T, 0.0, 0.0, 0)
        for k in (2.0, 4.0):
            add("EFM (efm_images)", f"  the same, re-matched and refitted at {k:g}T (final_homography 'ml')",
                final_homography(P, G, k * T, "ml"), c)
    sbr = match_ratio(r.f1, r.f2, 0.8)
    for nm, (H, n, _) in peers(r.f1.xy[sbr[:, 0]].astype(np.float64), r.f2.xy[sbr[:, 1]].astype(np.float64)).items():
        add(f"peers on {len(sbr)} SBR 0.8 matches", f"{nm} ({n} inliers)", H, c)
    load.append(os.getloadavg())

    print(f"{pair.name}: {len(a)} hand-checked points; efm_images policy {r.policy}, {len(res.models)} models, "
          f"{len(r.f1)} / {len(r.f2)} features (load {load[0][0]:.1f})")
    print("image content c_i - b_i (px): " + ", ".join(f"{d:.1f}" for d in np.linalg.norm(c - b, axis=1))
          + f"; mean {np.mean(np.linalg.norm(c - b, axis=1)):.2f}")
    print("warp with the highest NCC peak per point: " + ", ".join(max(p, key=lambda t: t[0])[1] if p else "-" for p in cands))
    print("spread of c_i over the warps with peak >= 0.8 (px): " + ", ".join(f"{s:.1f}" for s in spread))
    print(f"minimax bound: every homography is at least {t_cinf:.2f} px (max(|dx|, |dy|), so also the distance) "
          "from the image content at some hand-checked point")
    print(f"{'homography':52s} {'mean':>6} {'max':>6} | {'content':>7} {'c.max':>6} | per point to the hand-checked points")
    group = None
    for nm, x in rows.items():
        if x["group"] != group:
            group = x["group"]
            print(f"-- {group}")
        print(f"  {nm:50s} {x['mean']:6.2f} {x['max']:6.2f} | {x.get('content_mean', np.nan):7.2f} "
              f"{x.get('content_max', np.nan):6.2f} | " + " ".join(f"{e:.1f}" for e in x["per_point"]))
    suffix = "" if args.views == "auto" else f"_views_{args.views}"
    out = Path(args.out or f"benchmarks/results/cmp_oracle_{args.pair}{suffix}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"command": " ".join(sys.argv), "loadavg": load, "pair": pair.name, "policy": r.policy,
                               "seconds": r.timings, "hand_checked": pair.gt_points.tolist(),
                               "image_content": c.tolist(), "content_spread": spread,
                               "content_minimax_bound": t_cinf, "rows": rows},
                              indent=1, default=float))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
