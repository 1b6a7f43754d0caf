"""K-slack on real SIFT matches (Fig. 5/6 of Yu et al.): Oxford Graffiti img1 -> img3 and
VGG Keble a -> b, OpenCV SIFT + Lowe ratio test, fed directly to K-slack with eps = 2 px.

Sweeps K from 1 to N: CPU seconds, RMS one-way transfer error on the kept matches, %
removed, number of LPs. On Graffiti also the transfer error of the returned H on the
hand-checked CMP points (graf_pts.txt flag 1) and its deviation from Oxford H1to3p, next to
cv2.findHomography(..., cv2.USAC_MAGSAC, 2.0) on the same matches. Mosaics (Fig. 6) for
K = ceil(15% N) and K = N. Writes benchmarks/results/kslack_real.json and PNGs.

    PYTHONPATH=src python benchmarks/kslack_real.py [--quick] [--ratio 0.7]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import fitmatch
from fitmatch.geometry.homography import apply_homography, transfer_error

from _kslack_common import RESULTS, save, table


def rms(H, src, dst):
    e = transfer_error(H, src, dst)
    return float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan")


def graf_metrics(H, gt_pts, H_gt, shape):
    e_pts = transfer_error(H, gt_pts[:, :2], gt_pts[:, 2:])
    h, w = shape
    grid = np.stack(np.meshgrid(np.linspace(0, w, 17), np.linspace(0, h, 13)), -1).reshape(-1, 2)
    g_ref = apply_homography(H_gt, grid)
    inside = np.all((g_ref >= 0) & (g_ref <= [w, h]), axis=1)
    e_grid = np.linalg.norm(apply_homography(H, grid[inside]) - g_ref[inside], axis=1)
    return dict(gt_pts_mean=float(e_pts.mean()), gt_pts_max=float(e_pts.max()),
                vs_H1to3p_mean=float(e_grid.mean()), vs_H1to3p_max=float(e_grid.max()))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--ratio", type=float, default=0.7)
    ap.add_argument("--eps", type=float, default=2.0)
    a = ap.parse_args()
    import cv2

    from fitmatch.datasets.image_pairs import cmp_homogr, keble, oxford_graf
    from fitmatch.features import sift_matches
    from fitmatch.plotting.kslack import k_sweep, mosaic

    fracs = [0.05, 0.15, 0.5, 1.0] if a.quick else [0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0]
    pairs = [("graf1-3", oxford_graf(3)), ("keble_ab", keble("a", "b"))]
    sweep, summary = [], []
    for name, pair in pairs:
        src, dst = sift_matches(pair.image_a, pair.image_b, ratio=a.ratio)
        n = len(src)
        img_a, img_b = cv2.imread(str(pair.image_a)), cv2.imread(str(pair.image_b))
        extra = {}
        if name.startswith("graf"):
            cmp = cmp_homogr("graf")
            gt_pts, H_gt = cmp.gt_points, pair.H
        prob = fitmatch.Homography(src, dst, a.eps)
        ks = sorted({1} | {math.ceil(f * n) for f in fracs})
        results = {}
        for k in ks:
            c0, t0 = time.process_time(), time.perf_counter()
            res = fitmatch.kslack(prob, k=k)
            cpu, wall = time.process_time() - c0, time.perf_counter() - t0
            H = res.model
            row = dict(name=name, N=n, K=k, k_frac=k / n, seconds=cpu, wall=wall, n_lps=res.n_lps,
                       removed_pct=100.0 * (~res.inliers).sum() / n,
                       rms=rms(H, src[res.inliers], dst[res.inliers]))
            if name.startswith("graf"):
                row.update(graf_metrics(H, gt_pts, H_gt, img_a.shape[:2]))
            sweep.append(row)
            results[k] = res
            print(f"{name} N={n} K={k}: {cpu:.2f} CPU s, {res.n_lps} LPs, removed {row['removed_pct']:.1f}%, "
                  f"RMS {row['rms']:.3f}px" + (f", gt pts {row['gt_pts_mean']:.2f}/{row['gt_pts_max']:.2f}px"
                                               if "gt_pts_mean" in row else ""), flush=True)
        # OpenCV MAGSAC++ on the same matches
        c0, t0 = time.process_time(), time.perf_counter()
        Hm, mask = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, 2.0)
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        inl = mask.ravel().astype(bool)
        mrow = dict(name=name, method="cv2 USAC_MAGSAC 2.0", N=n, seconds=cpu, wall=wall,
                    removed_pct=100.0 * (~inl).sum() / n, rms=rms(Hm, src[inl], dst[inl]))
        if name.startswith("graf"):
            mrow.update(graf_metrics(Hm, gt_pts, H_gt, img_a.shape[:2]))
        summary.append(mrow)
        for k in (math.ceil(0.15 * n), n):
            if k not in results:
                results[k] = fitmatch.kslack(prob, k=k)
            r = next(x for x in sweep if x["name"] == name and x["K"] == k) if any(
                x["name"] == name and x["K"] == k for x in sweep) else None
            tag = "k15" if k != n else "kN"
            mosaic(pair.image_a, pair.image_b, results[k].model, RESULTS / f"kslack_real_mosaic_{name}_{tag}.png",
                   title=f"{name}: K-slack K={k}" + (" (=N, L1)" if k == n else " (15% N)"))
            if r is not None:
                summary.append(dict(name=name, method=f"K-slack K={k}", N=n, seconds=r["seconds"], wall=r["wall"],
                                    removed_pct=r["removed_pct"], rms=r["rms"],
                                    **{kk: r[kk] for kk in ("gt_pts_mean", "gt_pts_max", "vs_H1to3p_mean",
                                                            "vs_H1to3p_max") if kk in r}))
        mosaic(pair.image_a, pair.image_b, Hm, RESULTS / f"kslack_real_mosaic_{name}_magsac.png", title=f"{name}: cv2 MAGSAC++")
    k_sweep(sweep, RESULTS / "kslack_real_sweep.png", title=f"K-slack on SIFT matches (ratio {a.ratio}), eps={a.eps} px")
    cols = ["name", "N", "K", "seconds", "n_lps", "removed_pct", "rms", "gt_pts_mean", "gt_pts_max",
            "vs_H1to3p_mean", "vs_H1to3p_max"]
    fmt = {c: "{:.2f}" for c in ("seconds", "removed_pct", "rms", "gt_pts_mean", "gt_pts_max", "vs_H1to3p_mean",
                                 "vs_H1to3p_max")}
    print()
    table(sweep, cols, fmt)
    print()
    table(summary, ["name", "method", "N", "seconds", "removed_pct", "rms", "gt_pts_mean", "gt_pts_max",
                    "vs_H1to3p_mean", "vs_H1to3p_max"], fmt)
    save("kslack_real", dict(ratio=a.ratio, eps=a.eps, sweep=sweep, comparison=summary))


if __name__ == "__main__":
    main()
