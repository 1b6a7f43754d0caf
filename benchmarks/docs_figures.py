"""The figures of the documentation's tutorials, on generated data (no FITMATCH_DATA needed).

    PYTHONPATH=src python benchmarks/docs_figures.py            # -> docs/img/*.png

Each figure is what the tutorial's code draws; the printed lines are the numbers quoted there.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import fitmatch
from fitmatch.algorithms.robust_homography import synthetic_pair
from fitmatch.algorithms.sfm import kslack_sfm
from fitmatch.datasets.sfm import perturb, synthetic_scene
from fitmatch.datasets.synthetic import planted_planes, textured_plane_pair
from fitmatch.features import match_ratio
from fitmatch.geometry.homography import apply_homography
from fitmatch.plotting.homography import plot_homography
from fitmatch.plotting.kslack import match_plot
from fitmatch.plotting.matches import plot_matches
from fitmatch.plotting.multimodel import plot_labels
from fitmatch.plotting.sfm import camera_centres, scatter3d


def grid_error(H, H_true, w=480, h=360):
    g = np.stack(np.meshgrid(np.linspace(0, w, 9), np.linspace(0, h, 7)), -1).reshape(-1, 2)
    return float(np.linalg.norm(apply_homography(H, g) - apply_homography(H_true, g), axis=1).max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "img")
    args = ap.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)

    # robust homography on a generated textured pair
    img1, img2, H_true = textured_plane_pair(seed=0, tilt_deg=30)
    f1, f2 = fitmatch.detect(img1), fitmatch.detect(img2)
    m = match_ratio(f1, f2, ratio=0.8)
    src, dst = f1.xy[m[:, 0]], f2.xy[m[:, 1]]
    H, mask, info = fitmatch.find_homography(src, dst, eps=2.0)
    print(f"robust homography: {len(src)} matches, {int(mask.sum())} inliers, "
          f"max grid error {grid_error(H, H_true):.2f} px")
    plot_homography(out / "robust_homography.png", src, dst, mask, H, img1, img2,
                    title="find_homography on a generated textured plane (tilt 30°)")

    # K-slack on planted matches, no images: the displacement view
    s, d, Hs, is_in = synthetic_pair(300, 0.3, seed=0)
    res = fitmatch.kslack(fitmatch.Homography(s, d, eps=2.0), k=0.1)
    print(f"kslack: kept {int(res.inliers.sum())} of {len(s)}, planted inliers {int(is_in.sum())}, "
          f"{res.n_lps} LPs")
    match_plot(s, d, res.inliers, out / "kslack_matches.png", title=f"K-slack, K = 10%: {res.n_lps} LPs",
               truth=~is_in)

    # PEARL on planted planes
    src3, dst3, labels, _ = planted_planes(seed=0)
    pr = fitmatch.pearl(src3, dst3, seed=0)
    print(f"pearl: {len(pr.models)} models, outliers {int((pr.labels < 0).sum())} (planted {int((labels == 0).sum())})")
    plot_labels(src3, dst3, pr.labels, out / "pearl_labels.png", title=f"PEARL: {len(pr.models)} homographies")

    # EFM on the textured pair
    t = time.perf_counter()
    er = fitmatch.efm(f1, f2, threshold=2.0, seed=0)
    print(f"efm: {len(er.matches)} matches, {len(er.models)} models, {time.perf_counter() - t:.1f} s")
    plot_matches(img1, img2, f1.xy, f2.xy, er.matches, er.labels, max_lines=300,
                 title=f"EFM: {len(er.matches)} matches, {len(er.models)} model(s)", out=out / "efm_matches.png")

    # known-rotation SfM on a generated scene
    scene, _ = synthetic_scene(8, 300, seed=0)
    noisy, planted = perturb(scene, 0.15, 20.0, seed=0)
    prob = fitmatch.KnownRotationSfM(noisy.obs, noisy.K, noisy.R, eps=2.0, depth=(0.1, 100))
    run = kslack_sfm(prob, k=0.1, refine=True)
    print(f"sfm: {run.summary()['lps']} LPs, removed {run.removed_obs} observations, "
          f"RMS {run.rms_lp:.3f} px, refined {run.rms_refined:.3f} px")
    keep = np.bincount(prob.point[run.inliers], minlength=prob.n_points) >= 2
    scatter3d(run.model.points[keep], out / "sfm_scene.png", title="K-slack SfM, generated scene",
              cameras=camera_centres(noisy.R, run.model.translations), rotations=noisy.R)


if __name__ == "__main__":
    main()
