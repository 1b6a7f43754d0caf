"""Scene planes: robust 3-D plane fitting and the homography a plane induces between two cameras.

A plane is a 4-vector ``pi = (n, d)`` with unit normal ``n``: a point ``X`` lies on it when
``n . X + d = 0`` (signed distance ``n . X + d``). Cameras are 3x4 projection matrices
``x ~ P [X; 1]`` in pixels; homographies follow OpenCV (image 1 -> image 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fitmatch.errors import InputError
from fitmatch.validation import as_float_array, positive_float, positive_int


def plane_distance(plane: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Signed distances (N,) of the 3-D points ``X`` (N, 3) to ``plane`` (unit normal first).

    Examples
    --------
    >>> import numpy as np
    >>> plane_distance(np.array([0., 0., 1., -2.]), np.array([[5., 1., 3.], [0., 0., 2.]]))
    array([1., 0.])
    """
    return X @ plane[:3] + plane[3]


def fit_plane_lsq(X: np.ndarray) -> np.ndarray:
    """Least-squares (orthogonal) plane of >= 3 points: through the centroid, normal = the
    right singular vector of the centred points with the smallest singular value.

    Returns the 4-vector ``(n, d)``, ``|n| = 1``, sign chosen so that ``d <= 0``.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.array([[0., 0., 1.], [1., 0., 1.], [0., 1., 1.], [1., 1., 1.]])
    >>> np.round(fit_plane_lsq(X), 12) + 0.0
    array([ 0.,  0.,  1., -1.])
    """
    X = np.asarray(X, np.float64)
    if X.ndim != 2 or X.shape[1] != 3 or len(X) < 3:
        raise InputError(f"X must be (N >= 3, 3) points, got shape {X.shape}")
    c = X.mean(axis=0)
    _, _, vt = np.linalg.svd(X - c, full_matrices=False)
    n = vt[-1]
    d = -float(n @ c)
    if d > 0:
        n, d = -n, -d
    return np.r_[n, d]


@dataclass(frozen=True)
class PlaneFit:
    """One plane of :func:`fit_planes`.

    Attributes
    ----------
    plane : ndarray (4,)
        ``(n, d)`` with unit normal, least-squares fit to ``inliers``.
    inliers : ndarray (k,) int
        Indices into the caller's points (original order), sorted.
    rms : float
        RMS distance of the inliers to the plane.
    """

    plane: np.ndarray
    inliers: np.ndarray
    rms: float


def fit_planes(X, n_planes: int, threshold: float, *, n_samples: int = 3000, min_inliers: int = 10,
               refine_iterations: int = 10, seed: int = 0) -> list[PlaneFit]:
    """Dominant planes of a 3-D point set by sequential RANSAC + least squares.

    Each round draws ``n_samples`` random triples of the remaining points, keeps the plane with
    most points within ``threshold``, then alternates a least-squares refit
    (:func:`fit_plane_lsq`) on the inliers with re-selecting the inliers (all remaining points
    within ``threshold``) until the inlier set stops changing; its inliers are removed and the
    next round starts. Stops early when a plane would have fewer than ``min_inliers`` points.

    Parameters
    ----------
    X : array_like (N, 3)
    n_planes : int
        Largest number of planes returned (in the order found: most support first).
    threshold : float
        Largest |distance| of an inlier, in the units of ``X``.
    n_samples : int, default 3000
    min_inliers : int, default 10
    refine_iterations : int, default 10
    seed : int, default 0

    Returns
    -------
    list of PlaneFit

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> a = np.c_[rng.uniform(0, 10, (80, 2)), rng.normal(0, 0.01, 80)]          # z = 0
    >>> b = np.c_[rng.uniform(0, 10, 50), np.full(50, 4.0), rng.uniform(0, 10, 50)]  # y = 4
    >>> fits = fit_planes(np.r_[a, b], 2, threshold=0.05)
    >>> [len(f.inliers) for f in fits], np.round(np.abs(fits[1].plane[:3]), 3) + 0.0
    ([80, 50], array([0., 1., 0.]))
    """
    X = as_float_array(X, "X", shape=(None, 3))
    n_planes = positive_int(n_planes, "n_planes")
    thr = positive_float(threshold, "threshold")
    n_samples = positive_int(n_samples, "n_samples")
    min_inliers = positive_int(min_inliers, "min_inliers", minimum=3)
    rng = np.random.default_rng(seed)
    remaining = np.arange(len(X))
    out: list[PlaneFit] = []
    for _ in range(n_planes):
        if len(remaining) < max(3, min_inliers):
            break
        Y = X[remaining]
        s = np.stack([rng.choice(len(Y), 3, replace=False) for _ in range(n_samples)])
        nrm = np.cross(Y[s[:, 1]] - Y[s[:, 0]], Y[s[:, 2]] - Y[s[:, 0]])
        ln = np.linalg.norm(nrm, axis=1)
        ok = ln > 1e-12 * max(1.0, float(np.abs(Y).max())) ** 2
        if not np.any(ok):
            break
        nrm = nrm[ok] / ln[ok, None]
        d = -np.einsum("ij,ij->i", nrm, Y[s[ok, 0]])
        counts = np.zeros(len(nrm), np.int64)
        for i0 in range(0, len(nrm), 256):  # bounded memory
            counts[i0:i0 + 256] = (np.abs(Y @ nrm[i0:i0 + 256].T + d[i0:i0 + 256]) <= thr).sum(axis=0)
        best = int(np.argmax(counts))
        inl = np.flatnonzero(np.abs(Y @ nrm[best] + d[best]) <= thr)
        if len(inl) < min_inliers:
            break
        plane = fit_plane_lsq(Y[inl])
        for _ in range(refine_iterations):
            new = np.flatnonzero(np.abs(plane_distance(plane, Y)) <= thr)
            if len(new) < 3 or np.array_equal(new, inl):
                break
            inl = new
            plane = fit_plane_lsq(Y[inl])
        inl = np.flatnonzero(np.abs(plane_distance(plane, Y)) <= thr) if len(inl) >= 3 else inl
        if len(inl) < min_inliers:
            break
        rms = float(np.sqrt(np.mean(plane_distance(plane, Y[inl]) ** 2)))
        out.append(PlaneFit(plane=plane, inliers=np.sort(remaining[inl]), rms=rms))
        remaining = np.delete(remaining, inl)
    return out


def camera_center(P: np.ndarray) -> np.ndarray:
    """Centre (3,) of a finite camera ``P = [M | p]``: ``-M^{-1} p``.

    Examples
    --------
    >>> import numpy as np
    >>> camera_center(np.c_[np.eye(3), [1., 2., 3.]])
    array([-1., -2., -3.])
    """
    P = as_float_array(P, "P", shape=(3, 4))
    return -np.linalg.solve(P[:, :3], P[:, 3])


def plane_homography(P1, P2, plane) -> np.ndarray:
    """Homography induced by a scene plane between two finite cameras (image 1 -> image 2).

    A pixel ``x`` of image 1 back-projects to the ray through the centre ``C`` (homogeneous
    ``C~ = [C; 1]``) and the point at infinity ``D = [M1^{-1} x; 0]``; the ray meets the plane
    ``pi`` at ``X = (pi . C~) D - (pi . D) C~``, which is linear in ``x``, so
    ``H = P2 [(pi . C~) I - C~ pi^T] [M1^{-1}; 0]`` exactly (no fit).

    Sign (cheirality): a homogeneous point ``X = (X, T)`` is in front of a camera ``[M | p]``
    when ``sign(det M) (P X)_3 T > 0`` (Hartley & Zisserman, eq. 6.15). For ``x = (u, v, 1)``,
    ``(P1 X)_3 = pi . C~``, so the plane point seen at ``x`` is in front of camera 1 when
    ``sign(det M1) (pi . C~) T > 0``. H is multiplied by
    ``sign(det M1) sign(det M2) sign(pi . C~)``, which makes ``(H @ [u, v, 1])[2] > 0`` exactly
    when that point is also in front of camera 2. The magnitude is then scaled so that
    ``|H[2, 2]| = 1`` (unit Frobenius norm if ``H[2, 2]`` is tiny), keeping that sign.

    Parameters
    ----------
    P1, P2 : array_like (3, 4)
        Cameras (``x ~ P [X; 1]``), with ``det P[:, :3] != 0``.
    plane : array_like (4,)
        ``(n, d)``: ``n . X + d = 0``.

    Returns
    -------
    H : ndarray (3, 3)

    Examples
    --------
    >>> import numpy as np
    >>> K = np.array([[800., 0, 320], [0, 800, 240], [0, 0, 1]])
    >>> P1 = K @ np.c_[np.eye(3), np.zeros(3)]
    >>> P2 = -K @ np.c_[np.eye(3), [-1., 0, 0]]           # centre at x = 1 (sign of P irrelevant)
    >>> H = plane_homography(P1, P2, [0, 0, 1, -10])        # plane z = 10
    >>> X = np.array([[2., 1., 10., 1.]])
    >>> x1 = X @ P1.T; x2 = X @ P2.T
    >>> y = np.r_[x1[0, :2] / x1[0, 2], 1] @ H.T
    >>> np.allclose(y[:2] / y[2], x2[0, :2] / x2[0, 2]), bool(y[2] > 0), bool(np.linalg.det(H) > 0)
    (True, True, True)
    """
    P1 = as_float_array(P1, "P1", shape=(3, 4))
    P2 = as_float_array(P2, "P2", shape=(3, 4))
    pi = as_float_array(plane, "plane", shape=(4,))
    M1, M2 = P1[:, :3], P2[:, :3]
    for name, M in (("P1", M1), ("P2", M2)):
        if abs(np.linalg.det(M)) <= 1e-12 * np.abs(M).max() ** 3:
            raise InputError(f"{name} must be a finite camera (det {name}[:, :3] != 0)")
    if not np.linalg.norm(pi[:3]) > 0:
        raise InputError(f"plane must have a non-zero normal, got {pi.tolist()}")
    C = np.r_[camera_center(P1), 1.0]
    pc = float(pi @ C)
    if abs(pc) <= 1e-12 * np.linalg.norm(pi) * np.linalg.norm(C):
        raise InputError("plane passes through the centre of camera 1: no homography")
    B = np.r_[np.linalg.inv(M1), np.zeros((1, 3))]
    H = P2 @ (pc * np.eye(4) - np.outer(C, pi)) @ B
    H = H * (np.sign(np.linalg.det(M1)) * np.sign(np.linalg.det(M2)) * np.sign(pc))
    if abs(H[2, 2]) > 1e-12 * np.abs(H).max():
        return H / abs(H[2, 2])
    return H / np.linalg.norm(H)
