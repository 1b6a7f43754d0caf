"""Data that fitmatch generates itself (demo, examples): nothing is downloaded."""

from __future__ import annotations

import numpy as np

from fitmatch.geometry.homography import apply_homography


def planted_planes(seed: int = 0, n_planes: int = 3, per_plane: int = 80, n_outliers: int = 80,
                   noise: float = 0.5, size: tuple[float, float] = (900.0, 600.0)):
    """Matches of a scene of ``n_planes`` planes, each in its own vertical strip of the image,
    mapped by its own homography (plus Gaussian noise ``noise`` px), and gross outliers.

    Returns
    -------
    src, dst : ndarray (N, 2)
    labels : ndarray (N,) int
        0 for the outliers, k >= 1 for plane k (AdelaideRMF's convention).
    homographies : list of ndarray (3, 3)

    Examples
    --------
    >>> src, dst, labels, Hs = planted_planes(n_planes=2, per_plane=10, n_outliers=5)
    >>> src.shape, np.bincount(labels).tolist(), len(Hs)
    ((25, 2), [5, 10, 10], 2)
    """
    rng = np.random.default_rng(seed)
    w, h = size
    src, dst, lab, Hs = [], [], [], []
    for k in range(n_planes):
        x0 = w * k / n_planes
        pts = np.c_[rng.uniform(x0 + 20, x0 + w / n_planes - 20, per_plane), rng.uniform(20, h - 20, per_plane)]
        H = np.array([[1.0 + 0.1 * rng.standard_normal(), 0.1 * rng.standard_normal(), rng.uniform(-60, 60)],
                      [0.1 * rng.standard_normal(), 1.0 + 0.1 * rng.standard_normal(), rng.uniform(-60, 60)],
                      [2e-4 * rng.standard_normal(), 2e-4 * rng.standard_normal(), 1.0]])
        Hs.append(H)
        src.append(pts)
        dst.append(apply_homography(H, pts) + rng.normal(0, noise, pts.shape))
        lab.append(np.full(per_plane, k + 1))
    src.append(np.c_[rng.uniform(0, w, n_outliers), rng.uniform(0, h, n_outliers)])
    dst.append(np.c_[rng.uniform(0, w, n_outliers), rng.uniform(0, h, n_outliers)])
    lab.append(np.zeros(n_outliers, dtype=np.int64))
    perm = rng.permutation(n_planes * per_plane + n_outliers)
    return np.vstack(src)[perm], np.vstack(dst)[perm], np.concatenate(lab).astype(np.int64)[perm], Hs
