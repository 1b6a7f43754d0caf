"""Why find_homography loses to USAC_MAGSAC where it does: inlier set or final fit?

For each pair given (default: those where the benchmark has us behind MAGSAC) print both
errors, how the two inlier sets differ, how many ground-truth inliers (within 2 px of the
reference H) each holds, and least-squares and Gold Standard (Sampson) fits on MAGSAC's own
inlier set and on ours.

    PYTHONPATH=src python benchmarks/robust_homography_diagnose.py
    PYTHONPATH=src python benchmarks/robust_homography_diagnose.py --shipped Boston BostonLib LePoint1
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import robust_homography as B  # noqa: E402  (the benchmark: data, cache, error functions)


def main(argv=None):
    import cv2

    import fitmatch
    from fitmatch.algorithms import robust_homography as R
    from fitmatch.geometry.homography_ml import refine_homography

    ap = argparse.ArgumentParser()
    ap.add_argument("pairs", nargs="*", default=["boat", "graf1-4"])
    ap.add_argument("--shipped", action="store_true", help="CMP's own tentative matches")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    for name, pair, kind in B.pairs():
        if name not in args.pairs:
            continue
        if args.shipped:
            src, dst = pair.matches[:, :2].copy(), pair.matches[:, 2:].copy()
        else:
            src, dst = B.cached_matches(name, pair)
        err = B.make_error_fn(pair, kind)
        Hm, mm = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, 2.0)
        mm = mm.ravel().astype(bool)
        H, m, info = fitmatch.find_homography(src, dst)
        gt = R.homography_residuals(pair.H, src, dst) <= 2.0
        print(f"{name}: ours {err(H):.3f} px ({m.sum()} inliers, path {info.path}) | MAGSAC {err(Hm):.3f} px "
              f"({mm.sum()}) | only ours {int((m & ~mm).sum())}, only MAGSAC {int((mm & ~m).sum())} | "
              f"within 2 px of the reference: {gt.sum()}, of them ours {int((m & gt).sum())}, MAGSAC {int((mm & gt).sum())}")
        for label, sel, loss in (("LS on MAGSAC's inliers", mm, "linear"), ("Cauchy-LS on MAGSAC's inliers", mm, "cauchy"),
                                 ("LS on ours", m, "linear")):
            Hx = R.lsq_homography(src[sel], dst[sel], H, loss=loss, f_scale=R.DEFAULT_CAUCHY_SCALE * 2.0)
            print(f"    {label:32s} {err(Hx):.3f} px")
        for label, sel in (("ML (Sampson) on MAGSAC's inliers", mm), ("ML (Sampson) on ours", m)):
            print(f"    {label:32s} {err(refine_homography(src[sel], dst[sel], H)):.3f} px")


if __name__ == "__main__":
    main()
