"""The homography model class: ``H`` (3x3) maps points of image 1 (``src``) to image 2 (``dst``).

* cost: the symmetric transfer error ``||H p - q|| + ||H^-1 q - p||`` in pixels
  (:func:`transfer_cost_matrix`; the data term of energies (6)/(9) of Isack & Boykov, eq. (2)
  without Q);
* minimal solver: 4 matches, normalised DLT, degenerate samples rejected
  (:func:`batched_minimal_dlt`);
* polish: inlier DLT (:func:`inlier_dlt_refine`); refinement: Levenberg–Marquardt on the summed
  symmetric transfer error (:func:`fitmatch.geometry.ste_refine.refine_homography_ste`, default)
  or on its squares (:func:`refit_homography`).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.optimize import least_squares

from fitmatch.errors import InputError
from fitmatch.geometry.homography import (apply_homography, dlt_homography, is_degenerate_sample,
                                          normalize_scale, normalizing_transform,
                                          symmetric_transfer_error)
from fitmatch.geometry.small_linalg import inv3, smallest_eigvec
from fitmatch.geometry.ste_refine import refine_homography_ste
from fitmatch.models.base import Model, sample_models

REFITS = ("ste", "squared")


def transfer_cost_matrix(models, src: np.ndarray, dst: np.ndarray, cap: float = np.inf) -> np.ndarray:
    """Symmetric transfer errors ``min(STE, cap)`` of every match under every model.

    Parameters
    ----------
    models : sequence of (3, 3) arrays, length K
    src, dst : ndarray, shape (N, 2)
    cap : float
        Values above ``cap`` (and non-finite ones, e.g. a singular model) become ``cap``.

    Returns
    -------
    ndarray, shape (N, K)

    Examples
    --------
    >>> import numpy as np
    >>> src = np.array([[0., 0.], [10., 0.]])
    >>> transfer_cost_matrix([np.eye(3)], src, src + [3., 4.], cap=100.).ravel().tolist()
    [10.0, 10.0]
    """
    N = len(src)
    K = len(models)
    if K == 0:
        return np.empty((N, 0))
    Hs = np.ascontiguousarray(np.asarray(models, dtype=np.float64).reshape(K, 3, 3))
    Hinv = np.zeros_like(Hs)
    with np.errstate(all="ignore"):
        det = np.linalg.det(Hs)
        ok = np.isfinite(det) & (np.abs(det) > 1e-300)
        if ok.any():
            Hinv[ok] = np.linalg.inv(Hs[ok])
    return _ste_kernel(Hs, Hinv, ok, np.ascontiguousarray(src, dtype=np.float64),
                       np.ascontiguousarray(dst, dtype=np.float64), float(cap))


@njit(cache=True)
def _ste_kernel(Hs, Hinv, ok, src, dst, cap):
    N, K = src.shape[0], Hs.shape[0]
    out = np.empty((N, K))
    for k in range(K):
        if not ok[k]:
            for n in range(N):
                out[n, k] = cap
            continue
        H = Hs[k]
        G = Hinv[k]
        for n in range(N):
            x, y = src[n, 0], src[n, 1]
            u, v = dst[n, 0], dst[n, 1]
            w1 = H[2, 0] * x + H[2, 1] * y + H[2, 2]
            w2 = G[2, 0] * u + G[2, 1] * v + G[2, 2]
            if w1 == 0.0 or w2 == 0.0:
                out[n, k] = cap
                continue
            ex = (H[0, 0] * x + H[0, 1] * y + H[0, 2]) / w1 - u
            ey = (H[1, 0] * x + H[1, 1] * y + H[1, 2]) / w1 - v
            fx = (G[0, 0] * u + G[0, 1] * v + G[0, 2]) / w2 - x
            fy = (G[1, 0] * u + G[1, 1] * v + G[1, 2]) / w2 - y
            e = np.sqrt(ex * ex + ey * ey) + np.sqrt(fx * fx + fy * fy)
            if not (e < cap):  # also catches NaN / inf
                e = cap
            out[n, k] = e
    return out


def _well_conditioned(pts: np.ndarray, rel: float) -> bool:
    """No 3 of the 4 points (nearly) collinear: every triangle area >= rel * spread^2."""
    spread = np.ptp(pts, axis=0).max()
    if spread <= 0:
        return False
    for i, j, k in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        a, b, c = pts[i], pts[j], pts[k]
        area = 0.5 * abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
        if area < rel * spread * spread:
            return False
    return True


def minimal_sample_homography(src4: np.ndarray, dst4: np.ndarray, min_area: float = 1e-3):
    """DLT homography from 4 matches, or None for a degenerate sample.

    Rejected: 3 collinear points in either image (triangle area below ``min_area`` times
    the squared extent), an orientation-flipping sample (the homogeneous scale of
    ``H p`` changes sign across the 4 points, i.e. the plane would pass behind a camera),
    or a numerically singular result.

    Examples
    --------
    >>> import numpy as np
    >>> sq = np.array([[0., 0.], [1., 0.], [0., 1.], [1., 1.]])
    >>> (minimal_sample_homography(sq, sq + 2).round(6) + 0.0).tolist()
    [[1.0, 0.0, 2.0], [0.0, 1.0, 2.0], [0.0, 0.0, 1.0]]
    >>> minimal_sample_homography(sq * [1, 0], sq) is None
    True
    """
    if not (_well_conditioned(src4, min_area) and _well_conditioned(dst4, min_area)):
        return None
    if is_degenerate_sample(src4) or is_degenerate_sample(dst4):
        return None
    try:
        H = dlt_homography(src4, dst4)
    except (InputError, np.linalg.LinAlgError):
        return None
    if not np.all(np.isfinite(H)):
        return None
    w = np.c_[src4, np.ones(4)] @ H[2]
    if not (np.all(w > 0) or np.all(w < 0)):
        return None
    sv = np.linalg.svd(H, compute_uv=False)
    if sv[-1] <= 1e-8 * sv[0]:
        return None
    return H


def batched_minimal_dlt(a: np.ndarray, b: np.ndarray, min_area: float = 1e-3):
    """Homographies of K 4-point samples at once, shape (K, 4, 2) each.

    Returns (H (K, 3, 3) scaled so H[2, 2] = 1 where possible, ok (K,) bool) with the rejection
    rules of :func:`minimal_sample_homography` (a numerically singular result: ``|det H|`` below
    ``1e-8 ‖adj H‖_F ‖H‖_F``, the ratio of the smallest to the largest singular value within a
    factor 3). Each H is the exact 4-point solution in Hartley-normalised coordinates, computed
    as ``B A⁻¹`` with A, B the projective bases of the two point quadruples (compiled; the same
    homography as the DLT null vector of the 8x9 system, which is unique once no 3 points are
    collinear).

    Examples
    --------
    >>> import numpy as np
    >>> sq = np.array([[[0., 0.], [1., 0.], [0., 1.], [1., 1.]]])
    >>> H, ok = batched_minimal_dlt(sq, 2 * sq + 1)
    >>> (H[0].round(6) + 0.0).tolist(), ok.tolist()
    ([[2.0, 0.0, 1.0], [0.0, 2.0, 1.0], [0.0, 0.0, 1.0]], [True])
    """
    a = np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 4, 2)
    b = np.ascontiguousarray(b, dtype=np.float64).reshape(-1, 4, 2)
    K = len(a)
    H = np.zeros((K, 3, 3))
    ok = np.zeros(K, dtype=bool)
    _dlt4_batch(a, b, float(min_area), H, ok)
    return H, ok


@njit(cache=True)
def _tri_ok(p, min_area):  # pragma: no cover - compiled
    """No 3 of the 4 points (K-th sample ``p`` (4, 2)) nearly collinear (see _well_conditioned)."""
    sx = max(max(p[0, 0], p[1, 0]), max(p[2, 0], p[3, 0])) - min(min(p[0, 0], p[1, 0]), min(p[2, 0], p[3, 0]))
    sy = max(max(p[0, 1], p[1, 1]), max(p[2, 1], p[3, 1])) - min(min(p[0, 1], p[1, 1]), min(p[2, 1], p[3, 1]))
    spread = max(sx, sy)
    if not spread > 0:
        return False
    lim = min_area * spread * spread
    for t in range(4):
        i, j, k = (0, 1, 2) if t == 0 else ((0, 1, 3) if t == 1 else ((0, 2, 3) if t == 2 else (1, 2, 3)))
        ux, uy = p[j, 0] - p[i, 0], p[j, 1] - p[i, 1]
        vx, vy = p[k, 0] - p[i, 0], p[k, 1] - p[i, 1]
        if not 0.5 * abs(ux * vy - uy * vx) >= lim:
            return False
    return True


@njit(cache=True)
def _basis(p, c, s, out):  # pragma: no cover - compiled
    """The projective basis of 4 normalised points ``(p - c) s``: columns λ_k [p_k, 1] (k < 3) with
    Σ_k λ_k [p_k, 1] = [p_3, 1] (Cramer's rule). False if the first three are collinear."""
    x0, y0 = (p[0, 0] - c[0]) * s, (p[0, 1] - c[1]) * s
    x1, y1 = (p[1, 0] - c[0]) * s, (p[1, 1] - c[1]) * s
    x2, y2 = (p[2, 0] - c[0]) * s, (p[2, 1] - c[1]) * s
    x3, y3 = (p[3, 0] - c[0]) * s, (p[3, 1] - c[1]) * s
    det = x0 * (y1 - y2) - x1 * (y0 - y2) + x2 * (y0 - y1)
    if det == 0.0:
        return False
    l0 = (x3 * (y1 - y2) - x1 * (y3 - y2) + x2 * (y3 - y1)) / det
    l1 = (x0 * (y3 - y2) - x3 * (y0 - y2) + x2 * (y0 - y3)) / det
    l2 = (x0 * (y1 - y3) - x1 * (y0 - y3) + x3 * (y0 - y1)) / det
    out[0, 0], out[1, 0], out[2, 0] = l0 * x0, l0 * y0, l0
    out[0, 1], out[1, 1], out[2, 1] = l1 * x1, l1 * y1, l1
    out[0, 2], out[1, 2], out[2, 2] = l2 * x2, l2 * y2, l2
    return True


@njit(cache=True)
def _hartley(p, c):  # pragma: no cover - compiled
    """Centroid into ``c`` and the scale sqrt(2) / mean distance of 4 points (1 if coincident)."""
    c[0] = 0.25 * (p[0, 0] + p[1, 0] + p[2, 0] + p[3, 0])
    c[1] = 0.25 * (p[0, 1] + p[1, 1] + p[2, 1] + p[3, 1])
    d = 0.0
    for i in range(4):
        d += np.sqrt((p[i, 0] - c[0]) ** 2 + (p[i, 1] - c[1]) ** 2)
    d *= 0.25
    return np.sqrt(2.0) / d if d > 0 else 1.0


@njit(cache=True)
def _dlt4(a, b, min_area, H):  # pragma: no cover - compiled
    """The homography of one 4-point sample into H (3, 3); False for a rejected sample."""
    if not (_tri_ok(a, min_area) and _tri_ok(b, min_area)):
        return False
    c1 = np.empty(2)
    c2 = np.empty(2)
    s1 = _hartley(a, c1)
    s2 = _hartley(b, c2)
    A = np.empty((3, 3))
    B = np.empty((3, 3))
    if not (_basis(a, c1, s1, A) and _basis(b, c2, s2, B)):
        return False
    # adj(A) (A^-1 up to scale), then Hn = B adj(A)
    G = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            i1, i2 = (j + 1) % 3, (j + 2) % 3
            j1, j2 = (i + 1) % 3, (i + 2) % 3
            G[i, j] = A[i1, j1] * A[i2, j2] - A[i1, j2] * A[i2, j1]
    Hn = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            Hn[i, j] = B[i, 0] * G[0, j] + B[i, 1] * G[1, j] + B[i, 2] * G[2, j]
    # H = T2^-1 Hn T1, T = [[s, 0, -s c], [0, s, -s c], [0, 0, 1]]
    for i in range(3):
        r0 = Hn[i, 0] * s1
        r1 = Hn[i, 1] * s1
        r2 = Hn[i, 2] - s1 * (Hn[i, 0] * c1[0] + Hn[i, 1] * c1[1])
        H[i, 0], H[i, 1], H[i, 2] = r0, r1, r2
    for j in range(3):
        H[0, j] = H[0, j] / s2 + c2[0] * H[2, j]
        H[1, j] = H[1, j] / s2 + c2[1] * H[2, j]
    big = 0.0
    fro = 0.0
    for i in range(3):
        for j in range(3):
            if not np.isfinite(H[i, j]):
                return False
            big = max(big, abs(H[i, j]))
            fro += H[i, j] * H[i, j]
    if not big > 0:
        return False
    scale = H[2, 2] if abs(H[2, 2]) > 1e-12 * big else np.sqrt(fro)
    for i in range(3):
        for j in range(3):
            H[i, j] /= scale
    pos = 0
    for k in range(4):
        w = a[k, 0] * H[2, 0] + a[k, 1] * H[2, 1] + H[2, 2]
        if w > 0:
            pos += 1
        elif not w < 0:
            return False
    if pos != 0 and pos != 4:  # the plane would pass behind a camera
        return False
    # singular values s1 >= s2 >= s3: |det| = s1 s2 s3, ‖H‖_F ∈ [s1, √3 s1],
    # ‖adj H‖_F ∈ [s1 s2, √3 s1 s2],
    # so |det| / (‖adj H‖_F ‖H‖_F) is s3 / s1 within a factor 3
    fro = 0.0
    adj = 0.0
    for i in range(3):
        for j in range(3):
            fro += H[i, j] * H[i, j]
            i1, i2 = (j + 1) % 3, (j + 2) % 3
            j1, j2 = (i + 1) % 3, (i + 2) % 3
            c = H[i1, j1] * H[i2, j2] - H[i1, j2] * H[i2, j1]
            adj += c * c
    det = (H[0, 0] * (H[1, 1] * H[2, 2] - H[1, 2] * H[2, 1]) - H[0, 1] * (H[1, 0] * H[2, 2] - H[1, 2] * H[2, 0])
           + H[0, 2] * (H[1, 0] * H[2, 1] - H[1, 1] * H[2, 0]))
    return abs(det) > 1e-8 * np.sqrt(fro * adj)


@njit(cache=True)
def _dlt4_batch(a, b, min_area, H, ok):  # pragma: no cover - compiled
    for k in range(a.shape[0]):
        ok[k] = _dlt4(a[k], b[k], min_area, H[k])


@njit(cache=True)
def _dlt4_samples(src, dst, idx, min_area, n_max):  # pragma: no cover - compiled
    """Models of the samples ``idx`` (K, 4) in order, the first ``n_max`` valid ones."""
    K = idx.shape[0]
    out = np.empty((min(K, n_max), 3, 3))
    a = np.empty((4, 2))
    b = np.empty((4, 2))
    m = 0
    for k in range(K):
        if m >= n_max:
            break
        for i in range(4):
            a[i, 0], a[i, 1] = src[idx[k, i], 0], src[idx[k, i], 1]
            b[i, 0], b[i, 1] = dst[idx[k, i], 0], dst[idx[k, i], 1]
        if _dlt4(a, b, min_area, out[m]):
            m += 1
    return out[:m]


def sample_homographies(src: np.ndarray, dst: np.ndarray, n: int, rng: np.random.Generator,
                        edges: np.ndarray | None = None, local: bool = True, hops: int = 3,
                        max_tries_factor: int = 20) -> list[np.ndarray]:
    """Up to ``n`` homography proposals from random minimal samples (4 matches -> DLT, degenerate
    samples rejected): :func:`fitmatch.models.base.sample_models` with the default
    :class:`HomographyModel` (same arguments).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> src = rng.uniform(0, 100, (20, 2))
    >>> Hs = sample_homographies(src, src + 5, 3, rng, local=False)
    >>> len(Hs), bool(np.allclose(Hs[0], [[1, 0, 5], [0, 1, 5], [0, 0, 1]]))
    (3, True)
    """
    return sample_models(HOMOGRAPHY, src, dst, n, rng, edges=edges, local=local, hops=hops,
                         max_tries_factor=max_tries_factor)


def inlier_dlt_refine(models, src: np.ndarray, dst: np.ndarray, threshold: float,
                      iterations: int = 2, min_inliers: int = 5) -> list[np.ndarray]:
    """Re-fit every model by (normalised, algebraic) DLT on the matches whose symmetric
    transfer error is below ``threshold``, ``iterations`` times (LO-RANSAC-like polishing of
    minimal-sample proposals). A model with fewer than ``min_inliers`` inliers, or whose
    refit has fewer inliers than before, is kept unchanged.

    Compiled: per model, the DLT normal matrix is the sum of the fixed 9x9 blocks ``a_p^T a_p``
    of its inliers (Hartley-normalised over all matches), and the refit its eigenvector of the
    smallest eigenvalue (inverse iteration started at the model being polished). A rejected refit
    ends that model's rounds (the next round would repeat it).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> src = rng.uniform(0, 100, (50, 2))
    >>> dst = src + [5.0, -3.0] + rng.normal(0, 0.3, (50, 2))
    >>> rough = np.array([[1.0, 0.0, 5.5], [0.0, 1.0, -2.5], [0.0, 0.0, 1.0]])
    >>> H = inlier_dlt_refine([rough], src, dst, threshold=4.0)[0]
    >>> bool(abs(H[0, 2] - 5.0) < 0.3 and abs(H[1, 2] + 3.0) < 0.3)
    True
    """
    K = len(models)
    if K == 0:
        return []
    src = np.ascontiguousarray(src, dtype=np.float64)
    dst = np.ascontiguousarray(dst, dtype=np.float64)
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    cur = np.ascontiguousarray(np.asarray(models, dtype=np.float64).reshape(K, 3, 3)).copy()
    _polish_kernel(cur, src, dst, T1, np.linalg.inv(T2), T2, float(threshold), int(iterations), int(min_inliers))
    return [cur[k] for k in range(K)]


@njit(cache=True)
def _inliers(H, src, dst, threshold, mask):  # pragma: no cover - compiled
    """mask = STE < threshold under H (none for a singular H); their number."""
    N = src.shape[0]
    x = H.ravel()
    G = np.empty((3, 3))
    det = inv3(x, G)
    if not (np.isfinite(det) and abs(det) > 1e-300):
        mask[:] = False
        return 0
    cnt = 0
    for n in range(N):
        px, py = src[n, 0], src[n, 1]
        u, v = dst[n, 0], dst[n, 1]
        w1 = H[2, 0] * px + H[2, 1] * py + H[2, 2]
        w2 = G[2, 0] * u + G[2, 1] * v + G[2, 2]
        ok = False
        if w1 != 0.0 and w2 != 0.0:
            ex = (H[0, 0] * px + H[0, 1] * py + H[0, 2]) / w1 - u
            ey = (H[1, 0] * px + H[1, 1] * py + H[1, 2]) / w1 - v
            fx = (G[0, 0] * u + G[0, 1] * v + G[0, 2]) / w2 - px
            fy = (G[1, 0] * u + G[1, 1] * v + G[1, 2]) / w2 - py
            ok = np.sqrt(ex * ex + ey * ey) + np.sqrt(fx * fx + fy * fy) < threshold
        mask[n] = ok
        if ok:
            cnt += 1
    return cnt


@njit(cache=True)
def _polish_kernel(cur, src, dst, T1, T2inv, T2, threshold, iterations, min_inliers):  # pragma: no cover
    """:func:`inlier_dlt_refine` in place on ``cur`` (K, 3, 3)."""
    K = cur.shape[0]
    N = src.shape[0]
    s1, s2 = T1[0, 0], T2[0, 0]
    # DLT rows of a match (p = (x, y, 1) normalised): r1 = (-p, 0, u p), r2 = (0, -p, v p), so the
    # normal matrix Σ r1 r1ᵀ + r2 r2ᵀ has the blocks Σ ppᵀ (twice on the diagonal), −Σ u ppᵀ,
    # −Σ v ppᵀ and Σ (u² + v²) ppᵀ: 4 weights times the 6 distinct entries of ppᵀ per match
    mono = np.empty((N, 6))
    wts = np.empty((N, 4))
    for n in range(N):
        x, y = src[n, 0] * s1 + T1[0, 2], src[n, 1] * s1 + T1[1, 2]
        u, v = dst[n, 0] * s2 + T2[0, 2], dst[n, 1] * s2 + T2[1, 2]
        mono[n, 0], mono[n, 1], mono[n, 2], mono[n, 3], mono[n, 4], mono[n, 5] = x * x, x * y, x, y * y, y, 1.0
        wts[n, 0], wts[n, 1], wts[n, 2], wts[n, 3] = 1.0, u, v, u * u + v * v
    S = np.empty((4, 6))
    P = np.empty((4, 3, 3))
    mask = np.empty(N, np.bool_)
    new_mask = np.empty(N, np.bool_)
    M = np.empty((9, 9))
    L = np.empty((9, 9))
    vec = np.empty(9)
    T1inv = np.linalg.inv(T1)
    Hn = np.empty((3, 3))
    Hc = np.empty((3, 3))
    tmp = np.empty((3, 3))
    for k in range(K):
        n_in = _inliers(cur[k], src, dst, threshold, mask)
        for _ in range(iterations):
            if n_in < min_inliers:
                break
            S[:, :] = 0.0
            for n in range(N):
                if mask[n]:
                    for i in range(4):
                        wi = wts[n, i]
                        for j in range(6):
                            S[i, j] += wi * mono[n, j]
            for i in range(4):
                P[i, 0, 0], P[i, 0, 1], P[i, 0, 2] = S[i, 0], S[i, 1], S[i, 2]
                P[i, 1, 0], P[i, 1, 1], P[i, 1, 2] = S[i, 1], S[i, 3], S[i, 4]
                P[i, 2, 0], P[i, 2, 1], P[i, 2, 2] = S[i, 2], S[i, 4], S[i, 5]
            M[:, :] = 0.0
            for i in range(3):
                for j in range(3):
                    M[i, j] = P[0, i, j]
                    M[3 + i, 3 + j] = P[0, i, j]
                    M[i, 6 + j] = M[6 + j, i] = -P[1, i, j]
                    M[3 + i, 6 + j] = M[6 + j, 3 + i] = -P[2, i, j]
                    M[6 + i, 6 + j] = P[3, i, j]
            # start the inverse iteration at the current model in normalised coordinates
            for i in range(3):
                for j in range(3):
                    tmp[i, j] = cur[k, i, 0] * T1inv[0, j] + cur[k, i, 1] * T1inv[1, j] + cur[k, i, 2] * T1inv[2, j]
            for i in range(3):
                for j in range(3):
                    vec[3 * i + j] = T2[i, 0] * tmp[0, j] + T2[i, 1] * tmp[1, j] + T2[i, 2] * tmp[2, j]
            if not smallest_eigvec(M, vec, L):
                break
            for i in range(3):
                for j in range(3):
                    Hn[i, j] = vec[3 * i + j]
            for i in range(3):  # Hc = T2^-1 Hn T1
                for j in range(3):
                    tmp[i, j] = Hn[i, 0] * T1[0, j] + Hn[i, 1] * T1[1, j] + Hn[i, 2] * T1[2, j]
            big = 0.0
            for i in range(3):
                for j in range(3):
                    Hc[i, j] = T2inv[i, 0] * tmp[0, j] + T2inv[i, 1] * tmp[1, j] + T2inv[i, 2] * tmp[2, j]
                    big = max(big, abs(Hc[i, j]))
            h33 = Hc[2, 2]
            if not abs(h33) > 1e-12 * big:
                break  # the refit is not taken; the next round would repeat it
            for i in range(3):
                for j in range(3):
                    Hc[i, j] /= h33
            new_n = _inliers(Hc, src, dst, threshold, new_mask)
            if new_n >= n_in:
                cur[k] = Hc
                n_in = new_n
                mask[:] = new_mask
            else:
                break  # same inliers next round: the same refit, rejected again


def refit_homography(H: np.ndarray, src: np.ndarray, dst: np.ndarray, max_nfev: int = 50) -> np.ndarray:
    """Levenberg–Marquardt refinement of ``H`` on the symmetric transfer error.

    Minimises ``Σ_p ||H p - q||² + ||H^-1 q - p||²`` (pixel residuals of both images)
    over 8 parameters of ``H`` in Hartley-normalised coordinates, starting from ``H``
    (``scipy.optimize.least_squares(method="lm")``). With fewer than 4 matches, or if the
    optimiser fails, ``H`` is returned unchanged. The caller decides whether to keep the
    result (PEARL keeps it only when its data energy does not increase).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> src = rng.uniform(0, 100, (30, 2))
    >>> Htrue = np.array([[1.1, 0.02, 3.], [0.01, 0.95, -2.], [1e-4, 2e-4, 1.]])
    >>> dst = apply_homography(Htrue, src) + rng.normal(0, 0.1, (30, 2))
    >>> H = refit_homography(np.array([[1., 0, 0], [0, 1, 0], [0, 0, 1]]), src, dst)
    >>> bool(np.median(symmetric_transfer_error(H, src, dst)) < 0.5)
    True
    """
    if len(src) < 4:
        return H
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    T2inv = np.linalg.inv(T2)
    Hn = T2 @ H @ np.linalg.inv(T1)
    if abs(Hn[2, 2]) < 1e-6 * np.abs(Hn).max():
        return H
    Hn = Hn / Hn[2, 2]
    x0 = Hn.ravel()[:8]

    def model(x):
        return T2inv @ np.r_[x, 1.0].reshape(3, 3) @ T1

    s1 = np.c_[src, np.ones(len(src))]
    d1 = np.c_[dst, np.ones(len(dst))]
    a = s1 @ T1.T  # normalised src, homogeneous

    def dehom_jac(u):
        J = np.zeros((len(u), 2, 3))
        J[:, 0, 0] = J[:, 1, 1] = 1.0 / u[:, 2]
        J[:, 0, 2] = -u[:, 0] / u[:, 2] ** 2
        J[:, 1, 2] = -u[:, 1] / u[:, 2] ** 2
        return J

    def parts(x):
        M = model(x)
        Mi = np.linalg.inv(M)
        u = s1 @ M.T
        v = d1 @ Mi.T
        return M, Mi, u, v

    def resid(x):
        try:
            _, _, u, v = parts(x)
        except np.linalg.LinAlgError:
            return np.full(4 * len(src), 1e6)
        with np.errstate(all="ignore"):
            r = np.concatenate([(u[:, :2] / u[:, 2:] - dst).ravel(), (v[:, :2] / v[:, 2:] - src).ravel()])
        r[~np.isfinite(r)] = 1e6
        return r

    def jac(x):
        # d(H)/d(Hn_ij) = T2inv E_ij T1; d(H^-1) = -H^-1 dH H^-1
        try:
            _, Mi, u, v = parts(x)
        except np.linalg.LinAlgError:
            return np.zeros((4 * len(src), 8))
        with np.errstate(all="ignore"):
            G1 = dehom_jac(u) @ T2inv  # (N, 2, 3)
            b = v @ T1.T
            G2 = dehom_jac(v) @ (-Mi @ T2inv)
            J1 = (G1[:, :, :, None] * a[:, None, None, :]).reshape(len(src), 2, 9)[:, :, :8]
            J2 = (G2[:, :, :, None] * b[:, None, None, :]).reshape(len(src), 2, 9)[:, :, :8]
            J = np.concatenate([J1.reshape(-1, 8), J2.reshape(-1, 8)])
        J[~np.isfinite(J)] = 0.0
        return J

    try:
        sol = least_squares(resid, x0, jac=jac, method="lm", max_nfev=max_nfev)
    except (ValueError, np.linalg.LinAlgError):
        return H
    if not np.all(np.isfinite(sol.x)):
        return H
    return normalize_scale(model(sol.x))


class HomographyModel(Model):
    """Homographies for :func:`fitmatch.pearl` (``model="homography"``).

    Parameters
    ----------
    refit : {"ste", "squared"}
        What :meth:`refine` minimises over a model's members: ``"ste"`` (default) the summed
        symmetric transfer error, PEARL's data term (:func:`~fitmatch.geometry.ste_refine.refine_homography_ste`);
        ``"squared"`` the summed squared transfer errors of both images (:func:`refit_homography`).
    min_area : float
        Degeneracy test of a minimal sample: every triangle of 3 of its 4 points in either image
        must have an area of at least ``min_area`` times the squared extent of the sample.

    Notes
    -----
    PEARL's defaults: T = 20 px of symmetric transfer error (about twice a one-way error),
    β = 200 (a model must explain about 10 matches well), λ = 1 per Delaunay edge, 300 proposals,
    re-estimation budget 5 (``refit_nfev``; the last two chosen by leave-one-scene-out
    cross-validation on AdelaideRMF-H, ``benchmarks/adelaide_cv.py --sweep``).

    Examples
    --------
    >>> import numpy as np
    >>> m = HomographyModel()
    >>> sq = np.array([[[0., 0.], [1., 0.], [0., 1.], [1., 1.]]])
    >>> Hs, k = m.solve_minimal(sq, sq + 2)
    >>> (Hs[0].round(6) + 0.0).tolist(), k.tolist()
    ([[1.0, 0.0, 2.0], [0.0, 1.0, 2.0], [0.0, 0.0, 1.0]], [0])
    """

    name = "homography"
    compiled_sampling = True
    sample_size = 4
    min_matches = 4
    threshold = 20.0
    label_cost = 200.0
    smoothness = 1.0
    n_proposals = 300
    refit_nfev = 5

    def __init__(self, refit: str = "ste", min_area: float = 1e-3):
        if refit not in REFITS:
            raise InputError(f"refit must be one of {REFITS}, got {refit!r}")
        self.refit = refit
        self.min_area = float(min_area)

    def solve_minimal(self, src, dst):
        H, ok = batched_minimal_dlt(src, dst, self.min_area)
        k = np.flatnonzero(ok)
        return H[k], k

    def solve_samples(self, src, dst, idx, n_max):
        return list(_dlt4_samples(np.ascontiguousarray(src, dtype=np.float64),
                                  np.ascontiguousarray(dst, dtype=np.float64),
                                  np.ascontiguousarray(idx, dtype=np.int64), self.min_area, int(n_max)))

    def costs(self, models, src, dst, cap=np.inf):
        return transfer_cost_matrix(models, src, dst, cap=cap)

    def refine(self, model, src, dst, max_nfev=50):
        if self.refit == "ste":
            return refine_homography_ste(model, src, dst, max_nfev=max_nfev)
        return refit_homography(model, src, dst, max_nfev=max_nfev)

    def polish(self, models, src, dst, threshold, iterations=2):
        return inlier_dlt_refine(models, src, dst, threshold, iterations=iterations)

    def translated(self, model, t1, t2):
        # q - t2 ~ A(-t2) H A(t1) (p - t1), A(t) the translation by t
        A1 = np.array([[1.0, 0.0, t1[0]], [0.0, 1.0, t1[1]], [0.0, 0.0, 1.0]])
        A2 = np.array([[1.0, 0.0, -t2[0]], [0.0, 1.0, -t2[1]], [0.0, 0.0, 1.0]])
        return normalize_scale(A2 @ np.asarray(model, dtype=np.float64) @ A1)

    def check(self, model, name):
        M = np.array(model, dtype=np.float64, copy=True)
        if M.shape != (3, 3) or not np.all(np.isfinite(M)):
            raise InputError(f"{name} must be a finite 3x3 array, got shape {M.shape}")
        if abs(np.linalg.det(M)) <= 1e-12 * np.abs(M).max() ** 3:
            raise InputError(f"{name} is singular")
        return M / M[2, 2] if abs(M[2, 2]) > 1e-12 else M / np.linalg.norm(M)


HOMOGRAPHY = HomographyModel()


__all__ = ["HomographyModel", "HOMOGRAPHY", "REFITS", "transfer_cost_matrix", "minimal_sample_homography",
           "batched_minimal_dlt", "sample_homographies", "inlier_dlt_refine", "refit_homography",
           "symmetric_transfer_error"]
