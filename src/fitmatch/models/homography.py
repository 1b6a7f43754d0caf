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
    """DLT homographies of K 4-point samples at once, shape (K, 4, 2) each.

    Returns (H (K, 3, 3) scaled so H[2, 2] = 1 where possible, ok (K,) bool) with the same
    rejection rules as :func:`minimal_sample_homography`.
    """
    K = len(a)

    def tri_ok(p):
        spread = np.ptp(p, axis=1).max(axis=1)
        ok = spread > 0
        for i, j, k in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
            u, v = p[:, j] - p[:, i], p[:, k] - p[:, i]
            area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
            ok &= area >= min_area * spread * spread
        return ok

    ok = tri_ok(a) & tri_ok(b)

    def norm(p):
        c = p.mean(axis=1, keepdims=True)
        d = np.sqrt(((p - c) ** 2).sum(axis=2)).mean(axis=1)
        s = np.where(d > 0, np.sqrt(2.0) / np.where(d > 0, d, 1.0), 1.0)
        T = np.zeros((K, 3, 3))
        T[:, 0, 0] = T[:, 1, 1] = s
        T[:, 0, 2] = -s * c[:, 0, 0]
        T[:, 1, 2] = -s * c[:, 0, 1]
        T[:, 2, 2] = 1.0
        return (p - c) * s[:, None, None], T

    an, T1 = norm(a)
    bn, T2 = norm(b)
    M = np.zeros((K, 8, 9))
    x, y, u, v = an[..., 0], an[..., 1], bn[..., 0], bn[..., 1]
    M[:, 0::2, 0], M[:, 0::2, 1], M[:, 0::2, 2] = -x, -y, -1
    M[:, 0::2, 6], M[:, 0::2, 7], M[:, 0::2, 8] = u * x, u * y, u
    M[:, 1::2, 3], M[:, 1::2, 4], M[:, 1::2, 5] = -x, -y, -1
    M[:, 1::2, 6], M[:, 1::2, 7], M[:, 1::2, 8] = v * x, v * y, v
    _, sv, vt = np.linalg.svd(M, full_matrices=True)
    ok &= sv[:, -1] > 1e-10 * sv[:, 0]  # rank 8: a unique solution
    Hn = vt[:, -1].reshape(K, 3, 3)
    H = np.linalg.solve(T2, Hn @ T1)
    with np.errstate(all="ignore"):
        h33 = H[:, 2, 2]
        big = np.abs(H).reshape(K, -1).max(axis=1)
        scale = np.where(np.abs(h33) > 1e-12 * big, h33, np.linalg.norm(H.reshape(K, -1), axis=1))
        H = H / scale[:, None, None]
        w = a[..., 0] * H[:, 2, 0, None] + a[..., 1] * H[:, 2, 1, None] + H[:, 2, 2, None]
        ok &= np.all(w > 0, axis=1) | np.all(w < 0, axis=1)
        svH = np.linalg.svd(H, compute_uv=False)
        ok &= np.all(np.isfinite(H).reshape(K, -1), axis=1) & (svH[:, -1] > 1e-8 * svH[:, 0])
    return H, ok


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

    All models are refitted at once: each match contributes a fixed 9x9 block
    ``a_p^T a_p`` of the DLT normal matrix, so the normal matrices of all models are one
    matrix product (inlier indicators times blocks) and one batched eigen-decomposition.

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
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    a = src @ T1[:2, :2].T + T1[:2, 2]
    b = dst @ T2[:2, :2].T + T2[:2, 2]
    N = len(a)
    r1 = np.zeros((N, 9))
    r2 = np.zeros((N, 9))
    x, y, u, v = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    r1[:, 0], r1[:, 1], r1[:, 2], r1[:, 6], r1[:, 7], r1[:, 8] = -x, -y, -1, u * x, u * y, u
    r2[:, 3], r2[:, 4], r2[:, 5], r2[:, 6], r2[:, 7], r2[:, 8] = -x, -y, -1, v * x, v * y, v
    blocks = (r1[:, :, None] * r1[:, None, :] + r2[:, :, None] * r2[:, None, :]).reshape(N, 81)
    T2inv = np.linalg.inv(T2)
    cur = np.asarray(models, dtype=np.float64).reshape(K, 3, 3).copy()
    err = transfer_cost_matrix(cur, src, dst)
    n_in = (err < threshold).sum(axis=0)
    for _ in range(iterations):
        W = (err < threshold).astype(np.float64)  # (N, K)
        todo = n_in >= min_inliers
        if not todo.any():
            break
        Mn = (W[:, todo].T @ blocks).reshape(-1, 9, 9)
        _, vecs = np.linalg.eigh(Mn)
        Hn = vecs[:, :, 0].reshape(-1, 3, 3)
        Hc = T2inv[None] @ Hn @ T1[None]
        h33 = Hc[:, 2, 2]
        ok = np.abs(h33) > 1e-12 * np.abs(Hc).reshape(len(Hc), -1).max(axis=1)
        Hc[ok] /= h33[ok, None, None]
        new_err = transfer_cost_matrix(Hc, src, dst)
        new_n = (new_err < threshold).sum(axis=0)
        better = ok & (new_n >= n_in[todo])
        idx = np.flatnonzero(todo)[better]
        cur[idx] = Hc[better]
        err[:, idx] = new_err[:, better]
        n_in[idx] = new_n[better]
    return [cur[k] for k in range(K)]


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
    β = 200 (a model must explain about 10 matches well), λ = 1 per Delaunay edge, 500 proposals.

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
    sample_size = 4
    min_matches = 4
    threshold = 20.0
    label_cost = 200.0
    smoothness = 1.0
    n_proposals = 500

    def __init__(self, refit: str = "ste", min_area: float = 1e-3):
        if refit not in REFITS:
            raise InputError(f"refit must be one of {REFITS}, got {refit!r}")
        self.refit = refit
        self.min_area = float(min_area)

    def solve_minimal(self, src, dst):
        H, ok = batched_minimal_dlt(src, dst, self.min_area)
        k = np.flatnonzero(ok)
        return H[k], k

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
