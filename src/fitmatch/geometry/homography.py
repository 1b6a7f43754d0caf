"""Homography helpers shared by every homography-shaped problem and algorithm.

Conventions follow OpenCV: ``H`` is 3x3 and maps points of image 1 (``src``) to image 2
(``dst``), in pixels, ``dst ~ H @ [x, y, 1]``.
"""

from __future__ import annotations

import math

import numpy as np

from fitmatch.errors import InputError


def normalizing_transform(points: np.ndarray, exact: bool = False) -> np.ndarray:
    """Hartley's similarity T (3x3): centroid to 0, mean distance to the origin sqrt(2).

    Parameters
    ----------
    points : ndarray, shape (N, 2)
    exact : bool, default False
        Correctly rounded means (``math.fsum``): the same T for the points in any order.

    Returns
    -------
    T : ndarray, shape (3, 3)
        ``T @ [x, y, 1]`` are the normalised points. A set of coincident points gives
        the translation only (scale 1).

    Examples
    --------
    >>> import numpy as np
    >>> T = normalizing_transform(np.array([[0., 0.], [2., 0.], [0., 2.], [2., 2.]]))
    >>> np.allclose(apply_homography(T, np.array([[1., 1.]])), 0)
    True
    """
    if exact:  # correctly rounded sums (math.fsum): the same transform for the points in any order
        n = len(points)
        c = np.array([math.fsum(points[:, 0]) / n, math.fsum(points[:, 1]) / n])
        d = math.fsum(np.sqrt(((points - c) ** 2).sum(axis=1))) / n
    else:
        c = points.mean(axis=0)
        d = np.sqrt(((points - c) ** 2).sum(axis=1)).mean()
    s = np.sqrt(2.0) / d if d > 0 else 1.0
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def hartley_normalize(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points normalised as ``(p - c) * s`` and their transform T (:func:`normalizing_transform`
    with ``exact=True``): centring first, so that a translation of points on a floating-point
    grid gives the same normalised points, bit for bit.

    Examples
    --------
    >>> import numpy as np
    >>> p = np.array([[0., 0.], [2., 0.], [0., 2.], [2., 2.]])
    >>> a, _ = hartley_normalize(p); b, _ = hartley_normalize(p + 1024.0)
    >>> bool(np.array_equal(a, b))
    True
    """
    T = normalizing_transform(points, exact=True)
    n = len(points)
    c = np.array([math.fsum(points[:, 0]) / n, math.fsum(points[:, 1]) / n])
    return (points - c) * T[0, 0], T


def apply_homography(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map (N, 2) points through H; points sent to infinity come back as ``inf``.

    Examples
    --------
    >>> import numpy as np
    >>> apply_homography(np.diag([2., 2., 1.]), np.array([[1., 3.]]))
    array([[2., 6.]])
    """
    ph = points @ H[:, :2].T + H[:, 2]
    w = ph[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = ph[:, :2] / w
    out[~np.isfinite(out).all(axis=1)] = np.inf
    return out


def transfer_error(H: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """One-way transfer error ``||H src - dst||`` in pixels of image 2, shape (N,)."""
    return np.linalg.norm(apply_homography(H, src) - dst, axis=1)


def symmetric_transfer_error(H: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """``||H p - q|| + ||H^-1 q - p||`` (eq. 2 of Isack & Boykov without Q), shape (N,).

    A singular H gives ``inf`` everywhere.
    """
    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return np.full(len(src), np.inf)
    return transfer_error(H, src, dst) + transfer_error(Hinv, dst, src)


def max_abs_transfer_error(H: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The K-slack residual (13): ``max(|x' - x|, |y' - y|)`` of ``H src`` against dst."""
    return np.abs(apply_homography(H, src) - dst).max(axis=1)


def is_degenerate_sample(points: np.ndarray, tol: float = 1e-9) -> bool:
    """True when fewer than 4 points, or no 4 of them are in general position enough for a
    homography: all collinear (rank of the centred coordinates < 2).
    """
    if len(points) < 4:
        return True
    centred = points - points.mean(axis=0)
    scale = np.abs(centred).max()
    if scale == 0:
        return True
    sv = np.linalg.svd(centred / scale, compute_uv=False)
    return sv[-1] < tol * max(1.0, sv[0]) * np.sqrt(len(points))


def dlt_homography(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Normalised DLT homography from >= 4 correspondences (least squares when more).

    Returns H scaled so that ``H[2, 2] == 1`` (or unit Frobenius norm if H[2, 2] is ~0).

    Raises
    ------
    InputError
        Fewer than 4 correspondences, or a degenerate (collinear) configuration.

    Examples
    --------
    >>> import numpy as np
    >>> src = np.array([[0., 0.], [1., 0.], [0., 1.], [1., 1.]])
    >>> H = dlt_homography(src, src * 2 + 1)
    >>> np.allclose(H, [[2, 0, 1], [0, 2, 1], [0, 0, 1]])
    True
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if len(src) < 4 or len(src) != len(dst):
        raise InputError(f"dlt_homography needs >= 4 pairs of equal count, got {len(src)} and {len(dst)}")
    if is_degenerate_sample(src) or is_degenerate_sample(dst):
        raise InputError("dlt_homography: points are degenerate (collinear or coincident)")
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    a = src @ T1[:2, :2].T + T1[:2, 2]
    b = dst @ T2[:2, :2].T + T2[:2, 2]
    n = len(a)
    M = np.zeros((2 * n, 9))
    x, y = a[:, 0], a[:, 1]
    u, v = b[:, 0], b[:, 1]
    M[0::2, 0], M[0::2, 1], M[0::2, 2] = -x, -y, -1
    M[0::2, 6], M[0::2, 7], M[0::2, 8] = u * x, u * y, u
    M[1::2, 3], M[1::2, 4], M[1::2, 5] = -x, -y, -1
    M[1::2, 6], M[1::2, 7], M[1::2, 8] = v * x, v * y, v
    if weights is not None:
        w = np.sqrt(np.repeat(np.asarray(weights, dtype=np.float64), 2))
        M = M * w[:, None]
    _, sv, vt = np.linalg.svd(M)
    Hn = vt[-1].reshape(3, 3)
    H = np.linalg.solve(T2, Hn @ T1)
    return normalize_scale(H)


def normalize_scale(H: np.ndarray) -> np.ndarray:
    """Scale H so that H[2, 2] == 1 (unit Frobenius norm if |H[2, 2]| is tiny)."""
    if abs(H[2, 2]) > 1e-12 * np.abs(H).max():
        return H / H[2, 2]
    return H / np.linalg.norm(H)
