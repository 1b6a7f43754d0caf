"""Exact second-best-ratio matching at scale: fitmatch's blocked matrix-product matcher
(``match_ratio(method="exact")``) against OpenCV's BFMatcher (exact) and FlannBasedMatcher
(approximate), all on the same SIFT features of one CMP pair, timed in one run (ratios).

Also the 3-nearest-descriptor search of EFM's ``noinit`` variant
(``random_match_proposals``: ``scipy.spatial.cKDTree`` in 128-D) against
``fitmatch.features.nearest_descriptors``.

    PYTHONPATH=src python benchmarks/sbr_matching.py [--pair Boston --contrast 0.005] [--caps 1000 5000 10000 24000]
                                                     [--kdtree-max 10000] [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def timed(fn, *a, **k):
    t = time.perf_counter()
    out = fn(*a, **k)
    return out, time.perf_counter() - t


def main(argv=None):
    from fitmatch.datasets.image_pairs import cmp_homogr
    from fitmatch.features import Features, detect, match_ratio, nearest_descriptors

    ap = argparse.ArgumentParser()
    ap.add_argument("--pair", default="Boston")
    ap.add_argument("--contrast", type=float, default=0.005)
    ap.add_argument("--caps", type=int, nargs="*", default=[1000, 5000, 10000, 24000])
    ap.add_argument("--ratio", type=float, default=0.8)
    ap.add_argument("--kdtree-max", type=int, default=10000, help="time cKDTree k=3 only up to this many features")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="benchmarks/results/sbr_matching.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.caps, args.kdtree_max = [1000, 3000], 3000
    pair = cmp_homogr(args.pair)
    # the strongest `cap` features are a prefix-free choice of OpenCV; detect once per cap
    nearest_descriptors(np.eye(4, dtype=np.float32), np.eye(4, dtype=np.float32))  # numba compile outside timing
    rows = []
    print(f"{args.pair}, SIFT contrast {args.contrast}, ratio {args.ratio}")
    print(f"{'cap':>6} {'|F_l|':>6} {'|F_r|':>6} {'exact s':>8} {'BF s':>7} {'FLANN s':>8} {'BF/exact':>8} "
          f"{'#exact':>7} {'#BF':>6} {'diff':>5} {'FLANN recall':>12} {'prec':>6} {'kd3 s':>7} {'nd3 s':>6} {'kd=nd':>6}",
          flush=True)
    for cap in args.caps:
        f1 = detect(pair.image_a, cap, contrast_threshold=args.contrast)
        f2 = detect(pair.image_b, cap, contrast_threshold=args.contrast)
        ex, t_ex = timed(match_ratio, f1, f2, args.ratio, method="exact")
        bf, t_bf = timed(match_ratio, f1, f2, args.ratio, method="bf")
        fl, t_fl = timed(match_ratio, f1, f2, args.ratio, method="flann")
        se, sb, sf = set(map(tuple, ex.tolist())), set(map(tuple, bf.tolist())), set(map(tuple, fl.tolist()))
        r = {"cap": cap, "n_features": [len(f1), len(f2)], "seconds_exact": t_ex, "seconds_bf": t_bf,
             "seconds_flann": t_fl, "n_exact": len(se), "n_bf": len(sb), "n_flann": len(sf),
             "exact_vs_bf_symmetric_difference": len(se ^ sb),
             "flann_recall": len(se & sf) / max(len(se), 1), "flann_precision": len(se & sf) / max(len(sf), 1)}
        if cap <= args.kdtree_max:
            from scipy.spatial import cKDTree
            (_, nn_kd), t_kd = timed(lambda: cKDTree(f2.descriptors).query(f1.descriptors, k=3))
            (nn_nd, _), t_nd = timed(nearest_descriptors, f1.descriptors, f2.descriptors, 3)
            r.update(seconds_kdtree_k3=t_kd, seconds_nearest_k3=t_nd,
                     kdtree_equals_nearest_fraction=float(np.mean(np.all(nn_kd == nn_nd, axis=1))))
        else:
            (nn_nd, _), t_nd = timed(nearest_descriptors, f1.descriptors, f2.descriptors, 3)
            r.update(seconds_kdtree_k3=None, seconds_nearest_k3=t_nd, kdtree_equals_nearest_fraction=None)
        rows.append(r)
        kd = f"{r['seconds_kdtree_k3']:7.1f}" if r["seconds_kdtree_k3"] is not None else f"{'-':>7}"
        eq = f"{r['kdtree_equals_nearest_fraction']:6.4f}" if r["kdtree_equals_nearest_fraction"] is not None else f"{'-':>6}"
        print(f"{cap:>6} {len(f1):>6} {len(f2):>6} {t_ex:8.2f} {t_bf:7.2f} {t_fl:8.2f} {t_bf / t_ex:8.1f} "
              f"{len(se):>7} {len(sb):>6} {len(se ^ sb):>5} {r['flann_recall']:12.4f} {r['flann_precision']:6.4f} "
              f"{kd} {r['seconds_nearest_k3']:6.2f} {eq}", flush=True)
        path = Path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"command": " ".join(sys.argv), "pair": args.pair, "contrast": args.contrast,
                                    "ratio": args.ratio, "rows": rows}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
