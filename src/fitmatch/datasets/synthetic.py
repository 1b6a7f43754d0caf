"""Data that fitmatch generates itself (demo, examples): nothing is downloaded."""

from __future__ import annotations

import numpy as np

from fitmatch.errors import InputError
from fitmatch.features import Features
from fitmatch.geometry.homography import apply_homography
from fitmatch.validation import positive_int



def _add_outliers_and_shuffle(rng, src, dst, lab, n_outliers, w, h):
    """Append ``n_outliers`` uniform matches (label 0) to the per-structure lists, then shuffle."""
    src.append(np.c_[rng.uniform(0, w, n_outliers), rng.uniform(0, h, n_outliers)])
    dst.append(np.c_[rng.uniform(0, w, n_outliers), rng.uniform(0, h, n_outliers)])
    lab.append(np.zeros(n_outliers, dtype=np.int64))
    src, dst, lab = np.vstack(src), np.vstack(dst), np.concatenate(lab).astype(np.int64)
    perm = rng.permutation(len(lab))
    return src[perm], dst[perm], lab[perm]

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
    return _add_outliers_and_shuffle(rng, src, dst, lab, n_outliers, w, h) + (Hs,)


def planted_plane_features(seed: int = 0, n_planes: int = 2, per_plane: int = 60, n_outliers: int = 30,
                           noise: float = 0.3, size: tuple[float, float] = (900.0, 600.0), dim: int = 32,
                           descriptor_noise: float = 0.25):
    """Two feature sets of a planted multi-plane scene (:func:`planted_planes`), with descriptors.

    Each plane's ``per_plane`` points are features of both images (right position = the plane's
    homography plus Gaussian ``noise`` px); the ``n_outliers`` gross-outlier pairs of
    :func:`planted_planes` become unmatched features of each image. Descriptors of a true pair
    are one random unit vector, each copy perturbed by ``descriptor_noise``; the outliers have
    their own random descriptors. The right features are shuffled.

    Returns
    -------
    f1, f2 : Features
    matches : ndarray (k, 2) int64
        The true pairs (indices into f1, f2), sorted by the left index.
    labels : ndarray (k,) int64
        Plane of each true pair, 0-based (the row order of ``homographies``).
    homographies : list of ndarray (3, 3)
        The planted homographies, image 1 -> image 2.

    Examples
    --------
    >>> f1, f2, m, lab, Hs = planted_plane_features(per_plane=10, n_outliers=4)
    >>> len(f1), len(f2), len(m), np.bincount(lab).tolist(), len(Hs)
    (24, 24, 20, [10, 10], 2)
    >>> k = m[lab == 1]                                   # the pairs of the second plane
    >>> err = apply_homography(Hs[1], f1.xy[k[:, 0]]) - f2.xy[k[:, 1]]
    >>> bool(np.abs(err).max() < 5 * 0.3)                 # noise 0.3 px
    True
    """

    src, dst, lab, Hs = planted_planes(seed=seed, n_planes=n_planes, per_plane=per_plane, n_outliers=n_outliers,
                                       noise=noise, size=size)
    rng = np.random.default_rng([seed, 1])
    n = len(src)

    def unit(x):
        return x / np.linalg.norm(x, axis=1, keepdims=True)

    base = unit(rng.normal(size=(n, dim)))
    d1 = unit(base + rng.normal(0, descriptor_noise / np.sqrt(dim), base.shape))
    d2 = unit(base + rng.normal(0, descriptor_noise / np.sqrt(dim), base.shape))
    out = lab == 0
    d2[out] = unit(rng.normal(size=(int(out.sum()), dim)))   # an outlier pair shares nothing
    perm = rng.permutation(n)                                 # right feature j = dst[perm[j]]
    inv = np.argsort(perm)
    left = np.flatnonzero(~out)
    matches = np.c_[left, inv[left]].astype(np.int64)
    shape = (int(size[1]), int(size[0]))
    f1 = Features(src.copy(), d1.astype(np.float32), shape)
    f2 = Features(dst[perm], d2[perm].astype(np.float32), shape)
    return f1, f2, matches, (lab[left] - 1).astype(np.int64), Hs


def textured_plane_pair(seed: int = 0, shape: tuple[int, int] = (360, 480), tilt_deg: float = 0.0,
                        rotation_deg: float = 15.0, scale: float = 0.9):
    """Two grey images of one textured plane, the second a perspective view of the first.

    The texture is random blobs and rectangles on smoothed noise (SIFT finds many keypoints on
    it). Image 2 is image 1 warped by a homography: a rotation by ``rotation_deg`` and a scale,
    then a foreshortening that compresses the x axis by ``cos(tilt_deg)`` (a camera turned by
    ``tilt_deg`` about the vertical axis, as Oxford Graffiti's viewpoint series), centred in
    the image.

    Returns
    -------
    img1, img2 : ndarray (h, w) uint8
    H : ndarray (3, 3)
        Maps pixels of image 1 to image 2 (OpenCV's convention).

    Examples
    --------
    >>> img1, img2, H = textured_plane_pair(seed=0)
    >>> img1.shape, img2.dtype.name, round(float(H[2, 2]), 6)
    ((360, 480), 'uint8', 1.0)
    """
    import cv2

    rng = np.random.default_rng(seed)
    h, w = shape
    img = cv2.GaussianBlur((rng.random((h, w)) * 255).astype(np.float32), (0, 0), 3.0)
    img = (img - img.min()) / max(float(np.ptp(img)), 1e-9) * 120 + 60
    for _ in range(int(h * w / 900)):
        c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        col = float(rng.integers(0, 256))
        if rng.random() < 0.6:
            cv2.circle(img, c, int(rng.integers(3, 18)), col, -1)
        else:
            d = rng.integers(4, 24, 2)
            cv2.rectangle(img, c, (c[0] + int(d[0]), c[1] + int(d[1])), col, -1)
    img1 = np.clip(cv2.GaussianBlur(img, (0, 0), 1.0), 0, 255).astype(np.uint8)
    cx, cy = w / 2.0, h / 2.0
    C = np.array([[1, 0, -cx], [0, 1, -cy], [0, 0, 1.0]])
    a = np.deg2rad(rotation_deg)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    t = np.deg2rad(tilt_deg)
    # a camera turned about the vertical axis: x foreshortened by cos t, a perspective term
    # along x (depth grows across the plane)
    P = np.array([[np.cos(t), 0, 0], [0, 1, 0], [np.sin(t) / (2.5 * w), 0, 1.0]])
    H = np.linalg.inv(C) @ P @ np.diag([scale, scale, 1.0]) @ R @ C
    H = H / H[2, 2]
    img2 = cv2.warpPerspective(img1, H, (w, h), flags=cv2.INTER_LINEAR, borderValue=128)
    return img1, img2, H


def synthetic_pair(n: int = 200, seed: int = 0, n_outliers_left: int = 20, n_outliers_right: int = 30,
                   noise: float = 0.3, occluded: int = 10, H: np.ndarray | None = None, size: float = 600.0,
                   dim: int = 32, descriptor_noise: float = 0.25, repeated: int = 0):
    """Two feature sets related by a known homography, with planted outliers and occlusions.

    ``n`` left inliers are mapped by ``H`` (plus Gaussian noise ``noise`` px per coordinate);
    ``occluded`` of them lose their right partner; ``n_outliers_left/right`` random extra
    features have random descriptors. Descriptors of true pairs are a shared random unit vector
    perturbed by ``descriptor_noise``; ``repeated`` inliers share one descriptor (repetitive
    texture, defeating the ratio test).

    Returns
    -------
    f1, f2 : Features
    H : ndarray (3, 3)
    gt : ndarray (k, 2) int64
        The true matches (indices into f1, f2).

    Examples
    --------
    >>> f1, f2, H, gt = synthetic_pair(n=50, seed=0)
    >>> len(f1), len(f2), len(gt)
    (70, 70, 40)
    """
    rng = np.random.default_rng(seed)
    if H is None:
        H = np.array([[0.9, 0.08, 30.0], [-0.05, 1.05, 10.0], [1e-4, -5e-5, 1.0]])
    p = rng.uniform(0, size, (n, 2))
    q = apply_homography(H, p) + rng.normal(0, noise, (n, 2))
    base = rng.normal(size=(n, dim))
    if repeated:
        base[:repeated] = base[0]
    base /= np.linalg.norm(base, axis=1, keepdims=True)

    def jitter(b):
        x = b + rng.normal(0, descriptor_noise / np.sqrt(dim), b.shape)
        return x / np.linalg.norm(x, axis=1, keepdims=True)

    d1, d2 = jitter(base), jitter(base)
    keep = np.ones(n, bool)
    keep[rng.choice(n, occluded, replace=False)] = False
    o1 = rng.uniform(0, size, (n_outliers_left, 2))
    o2 = rng.uniform(0, size, (n_outliers_right, 2))
    od1 = rng.normal(size=(n_outliers_left, dim))
    od2 = rng.normal(size=(n_outliers_right, dim))
    od1 /= np.linalg.norm(od1, axis=1, keepdims=True)
    od2 /= np.linalg.norm(od2, axis=1, keepdims=True)
    xy1 = np.vstack([p, o1])
    de1 = np.vstack([d1, od1])
    xy2 = np.vstack([q[keep], o2])
    de2 = np.vstack([d2[keep], od2])
    perm1, perm2 = rng.permutation(len(xy1)), rng.permutation(len(xy2))
    inv1, inv2 = np.argsort(perm1), np.argsort(perm2)
    right_of = np.full(n, -1)
    right_of[np.flatnonzero(keep)] = np.arange(keep.sum())
    gt = np.array([[inv1[i], inv2[right_of[i]]] for i in range(n) if keep[i]], np.int64)
    gt = gt[np.argsort(gt[:, 0])]
    f1 = Features(xy1[perm1], de1[perm1].astype(np.float32), (int(size), int(size)))
    f2 = Features(xy2[perm2], de2[perm2].astype(np.float32), (int(size), int(size)))
    return f1, f2, H, gt


def planted_motions(seed: int = 0, n_motions: int = 3, per_motion: int = 60, n_outliers: int = 60,
                    noise: float = 0.5, size: tuple[float, float] = (640.0, 480.0), focal: float = 600.0):
    """Matches of a two-view scene with ``n_motions`` rigid objects, each moved by its own rotation and
    translation between the views (one fundamental matrix each), plus gross outliers.

    Camera 1 is ``K [I | 0]``; object k's 3-D points (a box 4-8 units in front of the camera, in its
    own part of the image) are seen in view 2 by ``K [R_k | t_k]``, so that ``F_k = K^-T [t_k]_x R_k K^-1``.
    Gaussian noise ``noise`` px is added to both images.

    Returns
    -------
    src, dst : ndarray (N, 2)
    labels : ndarray (N,) int
        0 for the outliers, k >= 1 for motion k (AdelaideRMF's convention).
    fundamentals : list of ndarray (3, 3)
        ``dst^T F src = 0`` for the noise-free matches, unit Frobenius norm.

    Examples
    --------
    >>> src, dst, labels, Fs = planted_motions(n_motions=2, per_motion=10, n_outliers=5, noise=0.0)
    >>> p, q = np.c_[src, np.ones(len(src))], np.c_[dst, np.ones(len(dst))]
    >>> r = np.einsum("ni,ij,nj->n", q[labels == 1], Fs[0], p[labels == 1])
    >>> src.shape, bool(np.abs(r).max() < 1e-9)
    ((25, 2), True)
    """
    rng = np.random.default_rng(seed)
    w, h = size
    K = np.array([[focal, 0.0, w / 2], [0.0, focal, h / 2], [0.0, 0.0, 1.0]])
    Ki = np.linalg.inv(K)
    src, dst, lab, Fs = [], [], [], []
    for k in range(n_motions):
        x0 = w * k / n_motions
        uv = np.c_[rng.uniform(x0 + 20, x0 + w / n_motions - 20, per_motion), rng.uniform(20, h - 20, per_motion)]
        depth = rng.uniform(4.0, 8.0, per_motion)
        X = (np.c_[uv, np.ones(per_motion)] @ Ki.T) * depth[:, None]
        ang = rng.normal(0, 0.08, 3)
        th = np.linalg.norm(ang)
        ax = ang / th
        Ax = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
        R = np.eye(3) + np.sin(th) * Ax + (1 - np.cos(th)) * Ax @ Ax
        t = rng.normal(0, 1.0, 3) * np.array([1.0, 1.0, 0.3])
        t = 0.6 * t / np.linalg.norm(t)
        Y = X @ R.T + t
        q = Y[:, :2] / Y[:, 2:] * focal + [w / 2, h / 2]
        tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
        F = Ki.T @ tx @ R @ Ki
        Fs.append(F / np.linalg.norm(F))
        src.append(uv + rng.normal(0, noise, uv.shape))
        dst.append(q + rng.normal(0, noise, q.shape))
        lab.append(np.full(per_motion, k + 1))
    return _add_outliers_and_shuffle(rng, src, dst, lab, n_outliers, w, h) + (Fs,)


def planted_homography(n: int = 200, outlier_fraction: float = 0.3, noise: float = 0.5, seed: int = 0,
                   size: float = 640.0):
    """A planted two-view homography problem (for tests, examples and benchmarks).

    Inliers: ``dst = H src + N(0, noise^2)`` clipped to ``+-3 noise`` per coordinate (so
    every inlier is within 1.5 px of H for the default noise); outliers: uniform in the
    image and at least 20 px from where H sends their src.

    Returns
    -------
    src, dst : ndarray (n, 2)
    H : ndarray (3, 3)
    is_inlier : ndarray of bool (n,)

    Examples
    --------
    >>> src, dst, H, is_in = planted_homography(50, 0.2, seed=0)
    >>> src.shape, int((~is_in).sum())
    ((50, 2), 10)
    """
    rng = np.random.default_rng(seed)
    n = positive_int(n, "n", minimum=4)
    if not 0 <= outlier_fraction < 1:
        raise InputError(f"outlier_fraction must be in [0, 1), got {outlier_fraction!r}")
    a = rng.uniform(-0.25, 0.25)
    c, s = np.cos(a), np.sin(a)
    sc = rng.uniform(0.8, 1.2)
    H = np.array([[sc * c, -sc * s, rng.uniform(-40, 40)], [sc * s, sc * c, rng.uniform(-40, 40)],
                  [rng.uniform(-3e-4, 3e-4), rng.uniform(-3e-4, 3e-4), 1.0]])
    src = rng.uniform(0, size, (n, 2))
    dst = apply_homography(H, src) + np.clip(rng.normal(0, noise, (n, 2)), -3 * noise, 3 * noise)
    n_out = int(round(outlier_fraction * n))
    out = rng.choice(n, n_out, replace=False)
    is_in = np.ones(n, bool)
    is_in[out] = False
    Hs = apply_homography(H, src[out])
    cand = rng.uniform(0, size, (n_out, 2))
    bad = np.linalg.norm(cand - Hs, axis=1) < 20
    while bad.any():
        cand[bad] = rng.uniform(0, size, (int(bad.sum()), 2))
        bad = np.linalg.norm(cand - Hs, axis=1) < 20
    dst[out] = cand
    return src, dst, H, is_in
