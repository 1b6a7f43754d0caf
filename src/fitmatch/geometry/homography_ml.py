"""Maximum-likelihood homography refinement on a given inlier set (compiled Levenberg-Marquardt).

Under i.i.d. Gaussian noise of standard deviation sigma on all four coordinates of every
correspondence ``(x, y) <-> (x', y')``, the maximum-likelihood ("Gold Standard", Hartley &
Zisserman sec. 4.5) homography minimises the squared distance of each measured correspondence
to the nearest correspondence that the homography relates exactly. Its first-order
approximation is the Sampson distance: with the two algebraic residuals of ``x' ~ H x``

    e_1 = x' (h_3 . u) - h_1 . u,      e_2 = y' (h_3 . u) - h_2 . u,      u = (x, y, 1)

and ``J`` their 2 x 4 Jacobian in ``(x, y, x', y')``, the squared Sampson distance is
``e^T (J J^T)^-1 e`` (pixels squared). Its square root is 0 exactly for a perfect fit, and
``d^2 / sigma^2`` follows a chi-square law with 2 degrees of freedom (two constraints per
correspondence), so ``sigma = sqrt(median(d^2) / (2 ln 2))`` is a robust noise-scale estimate
(the median of chi-square with 2 degrees of freedom is ``2 ln 2``).

:func:`refine_homography` minimises a weighted sum of squared residuals by Levenberg-Marquardt
over the 8 entries of H in Hartley-normalised coordinates (``Hn[2, 2] = 1``), compiled with
numba (central-difference Jacobian; no per-call set-up beyond the normalisation).
``cost="sampson"`` is the Sampson approximation of the Gold Standard; ``"transfer"`` the one-way
transfer error ``||H x - x'||`` (noise in image 2 only); ``"symmetric"`` the symmetric transfer
error. :func:`ml_homography` is the Gold Standard fit with a robust scale: fit, estimate sigma,
drop correspondences beyond the chi-square 0.99 bound, refit. :func:`sigma_consensus_homography`
is MAGSAC++'s sigma-consensus polish: iteratively reweighted least squares with the weights of
:func:`magsac_weights` (the likelihood of a residual marginalised over a uniform noise scale).

Examples
--------
>>> import numpy as np
>>> from fitmatch.geometry.homography_ml import refine_homography, sampson_distances
>>> rng = np.random.default_rng(0)
>>> H = np.array([[1.1, 0.05, 3], [-0.02, 0.95, -4], [1e-4, 2e-4, 1]])
>>> src = rng.uniform(0, 400, (60, 2))
>>> dst = src @ H[:2, :2].T + H[:2, 2]; dst /= (src @ H[2, :2] + 1)[:, None]
>>> Hr = refine_homography(src, dst, H + [[0, 0, 1], [0, 0, 0], [0, 0, 0]])
>>> bool(np.allclose(Hr, H, atol=1e-6)), bool(sampson_distances(Hr, src, dst).max() < 1e-6)
(True, True)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fitmatch.errors import InputError
from fitmatch.geometry.homography import dlt_homography, normalize_scale, normalizing_transform
from fitmatch.geometry.small_linalg import inv3

__all__ = ["COSTS", "sampson_distances", "refine_homography", "robust_sigma", "magsac_weights",
           "ml_homography", "sigma_consensus_homography", "consensus_search", "msac_score", "CHI2_2_Q99",
           "readmit_refit", "INLIER_TESTS"]

COSTS = ("sampson", "transfer", "symmetric")
_COST_CODE = {"sampson": 0, "transfer": 1, "symmetric": 2}
#: 0.99 quantile of chi-square with 2 degrees of freedom (``-2 ln 0.01``).
CHI2_2_Q99 = -2.0 * np.log(0.01)
#: MAGSAC++ constants for a homography: 4 degrees of freedom, k = sqrt(chi2_4 0.99 quantile).
MAGSAC_DOF = 4
MAGSAC_K = 3.64


# --------------------------------------------------------------------------- compiled core
@njit(cache=True)
def _matmul3(A, B, out):
    """out = A @ B for 3x3 arrays (out distinct from A and B)."""
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += A[i, k] * B[k, j]
            out[i, j] = s


@njit(cache=True)
def _to_pixel_H(p, T1, T2i, H):
    """H = T2^-1 Hn(p) T1 with Hn = [p, 1] reshaped 3x3."""
    Hn = np.empty((3, 3))
    for i in range(8):
        Hn[i // 3, i % 3] = p[i]
    Hn[2, 2] = 1.0
    M = np.empty((3, 3))
    _matmul3(Hn, T1, M)
    _matmul3(T2i, M, H)


@njit(cache=True)
def _inv3(H, Hi):
    """Hi = inverse of the 3x3 ``H``; False (Hi not written) when its determinant is 0."""
    return inv3(H.ravel(), Hi) != 0.0


@njit(cache=True)
def _solve_small(A, b, x):
    """Solve A x = b (n x n, n small) by Gaussian elimination with partial pivoting on copies of
    A and b; returns False when A is (numerically) singular."""
    return _solve_inplace(A.copy(), b.copy(), x)


@njit(cache=True)
def _solve_inplace(M, r, x):
    """:func:`_solve_small` overwriting M and r (x[:n] receives the solution, n = len(r))."""
    n = len(r)
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(M[i, j]))
    if scale == 0.0:
        return False
    for c in range(n):
        piv = c
        for i in range(c + 1, n):
            if abs(M[i, c]) > abs(M[piv, c]):
                piv = i
        if abs(M[piv, c]) <= 1e-14 * scale:
            return False
        if piv != c:
            for j in range(n):
                t = M[c, j]
                M[c, j] = M[piv, j]
                M[piv, j] = t
            t = r[c]
            r[c] = r[piv]
            r[piv] = t
        for i in range(c + 1, n):
            f = M[i, c] / M[c, c]
            if f != 0.0:
                for j in range(c, n):
                    M[i, j] -= f * M[c, j]
                r[i] -= f * r[c]
    for i in range(n - 1, -1, -1):
        s = r[i]
        for j in range(i + 1, n):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]
    return True


@njit(cache=True)
def _residuals(H, src, dst, sw, cost, out):
    """Per-datum residual vectors (2 or 4 entries) times sqrt(weight); returns False if undefined."""
    n = src.shape[0]
    big = 1e6
    if cost == 2:
        Hi = np.empty((3, 3))
        if not _inv3(H, Hi):
            return False
    for i in range(n):
        x, y = src[i, 0], src[i, 1]
        xp, yp = dst[i, 0], dst[i, 1]
        w3 = H[2, 0] * x + H[2, 1] * y + H[2, 2]
        a1 = H[0, 0] * x + H[0, 1] * y + H[0, 2]
        a2 = H[1, 0] * x + H[1, 1] * y + H[1, 2]
        if cost == 0:
            e1 = xp * w3 - a1
            e2 = yp * w3 - a2
            j11 = xp * H[2, 0] - H[0, 0]
            j12 = xp * H[2, 1] - H[0, 1]
            j21 = yp * H[2, 0] - H[1, 0]
            j22 = yp * H[2, 1] - H[1, 1]
            # J = [[j11, j12, w3, 0], [j21, j22, 0, w3]]
            A = j11 * j11 + j12 * j12 + w3 * w3
            B = j11 * j21 + j12 * j22
            C = j21 * j21 + j22 * j22 + w3 * w3
            t = C - B * B / A if A > 0.0 else 0.0      # Cholesky of J J^T: l11^2 = A, l22^2 = t
            if not t > 0.0:
                out[i, 0] = big
                out[i, 1] = big
                continue
            l11 = np.sqrt(A)
            l21 = B / l11
            l22 = np.sqrt(t)
            r1 = e1 / l11
            r2 = (e2 - l21 * r1) / l22
            out[i, 0] = sw[i] * r1
            out[i, 1] = sw[i] * r2
        else:
            if w3 == 0.0:
                out[i, 0] = big
                out[i, 1] = big
            else:
                out[i, 0] = sw[i] * (a1 / w3 - xp)
                out[i, 1] = sw[i] * (a2 / w3 - yp)
            if cost == 2:
                v3 = Hi[2, 0] * xp + Hi[2, 1] * yp + Hi[2, 2]
                if v3 == 0.0:
                    out[i, 2] = big
                    out[i, 3] = big
                else:
                    out[i, 2] = sw[i] * ((Hi[0, 0] * xp + Hi[0, 1] * yp + Hi[0, 2]) / v3 - x)
                    out[i, 3] = sw[i] * ((Hi[1, 0] * xp + Hi[1, 1] * yp + Hi[1, 2]) / v3 - y)
    return True


@njit(cache=True)
def _cost(p, T1, T2i, src, dst, sw, cost, R):
    H = np.empty((3, 3))
    _to_pixel_H(p, T1, T2i, H)
    if not _residuals(H, src, dst, sw, cost, R):
        return np.inf
    s = 0.0
    for i in range(R.shape[0]):
        for j in range(R.shape[1]):
            v = R[i, j]
            s += v * v
    if not np.isfinite(s):
        return np.inf
    return s


@njit(cache=True)
def _lm(p0, T1, T2i, src, dst, sw, cost, max_iter, tol):
    """Levenberg-Marquardt on the 8 normalised parameters. Returns (p, final cost, iterations)."""
    n = src.shape[0]
    m = 4 if cost == 2 else 2
    p = p0.copy()
    R = np.empty((n, m))
    Rp = np.empty((n, m))
    Rm = np.empty((n, m))
    Jc = np.empty((n, m, 8))
    f = _cost(p, T1, T2i, src, dst, sw, cost, R)
    if not np.isfinite(f):
        return p, f, 0
    lam = -1.0
    it = 0
    h = 1e-6
    dp = np.empty(8)
    while it < max_iter:
        it += 1
        # central-difference Jacobian
        for k in range(8):
            step = h * max(1.0, abs(p[k]))
            q = p.copy()
            q[k] += step
            _cost(q, T1, T2i, src, dst, sw, cost, Rp)
            q[k] -= 2.0 * step
            _cost(q, T1, T2i, src, dst, sw, cost, Rm)
            for i in range(n):
                for j in range(m):
                    Jc[i, j, k] = (Rp[i, j] - Rm[i, j]) / (2.0 * step)
        JtJ = np.zeros((8, 8))
        g = np.zeros(8)
        for i in range(n):
            for j in range(m):
                r = R[i, j]
                for a in range(8):
                    ja = Jc[i, j, a]
                    g[a] += ja * r
                    for b in range(a, 8):
                        JtJ[a, b] += ja * Jc[i, j, b]
        for a in range(8):
            for b in range(a):
                JtJ[a, b] = JtJ[b, a]
        gmax = 0.0
        for a in range(8):
            gmax = max(gmax, abs(g[a]))
        if gmax <= tol * max(f, 1e-300) ** 0.5 * 1e-3 or gmax == 0.0:
            break
        if lam < 0.0:
            dmax = 0.0
            for a in range(8):
                dmax = max(dmax, JtJ[a, a])
            lam = 1e-6 * dmax
        improved = False
        for a in range(8):
            g[a] = -g[a]
        for _ in range(20):
            A = JtJ.copy()
            for a in range(8):
                A[a, a] += lam * max(JtJ[a, a], 1e-12)
            ok = _solve_small(A, g, dp)
            if ok:
                pn = p + dp
                fn = _cost(pn, T1, T2i, src, dst, sw, cost, Rp)
                if fn < f:
                    small = (f - fn) <= tol * f
                    p = pn
                    f = fn
                    for i in range(n):
                        for j in range(m):
                            R[i, j] = Rp[i, j]
                    lam = max(lam / 10.0, 1e-15)
                    improved = True
                    if small:
                        return p, f, it
                    break
            lam *= 10.0
        if not improved:
            break
    return p, f, it


@njit(cache=True)
def _centroid(pts, idx):
    """Mean of pts[idx] (summed in index order)."""
    m = len(idx)
    cx = 0.0
    cy = 0.0
    for i in range(m):
        cx += pts[idx[i], 0]
        cy += pts[idx[i], 1]
    return cx / m, cy / m


@njit(cache=True)
def _normalizer(pts, idx):
    """Hartley's similarity (centroid to 0, mean distance sqrt 2) of pts[idx] and its inverse."""
    m = len(idx)
    cx, cy = _centroid(pts, idx)
    dsum = 0.0
    for i in range(m):
        dsum += np.sqrt((pts[idx[i], 0] - cx) ** 2 + (pts[idx[i], 1] - cy) ** 2)
    dm = dsum / m
    sc = np.sqrt(2.0) / dm if dm > 0.0 else 1.0
    T = np.array([[sc, 0.0, -sc * cx], [0.0, sc, -sc * cy], [0.0, 0.0, 1.0]])
    Ti = np.array([[1.0 / sc, 0.0, cx], [0.0, 1.0 / sc, cy], [0.0, 0.0, 1.0]])
    return T, Ti


@njit(cache=True)
def _collinear(pts, idx, tol):
    """True when fewer than 4 of pts[idx], or their centred coordinates have rank < 2:
    smallest singular value below ``tol * max(1, largest) * sqrt(m)`` after scaling by the
    largest absolute centred coordinate (the test of ``geometry.homography.is_degenerate_sample``),
    the singular values from a QR factorisation (modified Gram-Schmidt) of the m x 2 matrix."""
    m = len(idx)
    if m < 4:
        return True
    cx, cy = _centroid(pts, idx)
    scale = 0.0
    for i in range(m):
        scale = max(scale, abs(pts[idx[i], 0] - cx), abs(pts[idx[i], 1] - cy))
    if scale == 0.0:
        return True
    r11 = 0.0
    for i in range(m):
        r11 += ((pts[idx[i], 0] - cx) / scale) ** 2
    r11 = np.sqrt(r11)
    r12 = 0.0
    if r11 > 0.0:
        for i in range(m):
            r12 += (pts[idx[i], 0] - cx) / scale / r11 * (pts[idx[i], 1] - cy) / scale
    r22 = 0.0
    for i in range(m):
        q = (pts[idx[i], 0] - cx) / scale / r11 if r11 > 0.0 else 0.0
        v = (pts[idx[i], 1] - cy) / scale - r12 * q
        r22 += v * v
    r22 = np.sqrt(r22)
    # singular values of [[r11, r12], [0, r22]]
    fro2 = r11 * r11 + r12 * r12 + r22 * r22
    det = abs(r11 * r22)
    smax = np.sqrt(0.5 * (fro2 + np.sqrt(max(fro2 * fro2 - 4.0 * det * det, 0.0))))
    smin = det / smax if smax > 0.0 else 0.0
    return smin < tol * max(1.0, smax) * np.sqrt(m)


@njit(cache=True)
def _test_residuals(H, src, dst, test, mx, my, out):
    """Inlier-test residual per datum: test 0 one-way transfer error ||H src - dst|| (inf where H
    sends the point to infinity); test 1 max(|dx|, |dy|), inf where the point is not on the same
    side of H's vanishing line as the centroid (mx, my) of src."""
    ref = H[2, 0] * mx + H[2, 1] * my + H[2, 2]
    ref_sign = 1.0 if ref > 0.0 else (-1.0 if ref < 0.0 else 0.0)
    for i in range(src.shape[0]):
        x, y = src[i, 0], src[i, 1]
        w = H[2, 0] * x + H[2, 1] * y + H[2, 2]
        ex = (H[0, 0] * x + H[0, 1] * y + H[0, 2]) / w - dst[i, 0]
        ey = (H[1, 0] * x + H[1, 1] * y + H[1, 2]) / w - dst[i, 1]
        if test == 0:
            r = np.sqrt(ex * ex + ey * ey)
            out[i] = r if np.isfinite(r) else np.inf
        else:
            r = max(abs(ex), abs(ey))
            out[i] = r if (w * ref_sign > 0.0 and np.isfinite(r)) else np.inf


@njit(cache=True)
def _readmit_refit(src, dst, H0, eps, rounds, cost, test, max_iter, tol):
    """Compiled :func:`readmit_refit`: returns (H, mask, fits, status), status 1 when a round
    found fewer than 4 (or collinear) matches within eps."""
    n = src.shape[0]
    mx, my = _centroid(src, np.arange(n))
    H = H0.copy()
    r = np.empty(n)
    _test_residuals(H, src, dst, test, mx, my, r)
    mask = r <= eps
    seen = np.zeros((rounds, n), np.bool_)
    fits = 0
    status = 0
    for it in range(rounds):
        idx = np.flatnonzero(mask)
        if _collinear(src, idx, 1e-9) or _collinear(dst, idx, 1e-9):
            status = 1
            break
        seen[it] = mask
        a = src[idx]
        b = dst[idx]
        T1, _ = _normalizer(src, idx)
        T2, T2i = _normalizer(dst, idx)
        # H0 scaled to H[2, 2] = 1 (unit Frobenius norm when H[2, 2] is tiny)
        hmax = 0.0
        for u in range(3):
            for v in range(3):
                hmax = max(hmax, abs(H[u, v]))
        if abs(H[2, 2]) > 1e-12 * hmax:
            H = H / H[2, 2]
        else:
            H = H / np.sqrt(np.sum(H * H))
        T1i = np.empty((3, 3))
        _inv3(T1, T1i)
        M = np.empty((3, 3))
        Hn = np.empty((3, 3))
        _matmul3(H, T1i, M)
        _matmul3(T2, M, Hn)
        hnmax = 0.0
        for u in range(3):
            for v in range(3):
                hnmax = max(hnmax, abs(Hn[u, v]))
        fits += 1
        if abs(Hn[2, 2]) > 1e-8 * hnmax:
            p0 = np.empty(8)
            for k in range(8):
                p0[k] = Hn[k // 3, k % 3] / Hn[2, 2]
            p, f, _ = _lm(p0, T1, T2i, a, b, np.ones(len(idx)), cost, max_iter, tol)
            Hf = np.empty((3, 3))
            _to_pixel_H(p, T1, T2i, Hf)
            if np.isfinite(f) and np.all(np.isfinite(Hf)):
                hmax = 0.0
                for u in range(3):
                    for v in range(3):
                        hmax = max(hmax, abs(Hf[u, v]))
                if abs(Hf[2, 2]) > 1e-12 * hmax:
                    H = Hf / Hf[2, 2]
                else:
                    H = Hf / np.sqrt(np.sum(Hf * Hf))
        _test_residuals(H, src, dst, test, mx, my, r)
        mask = r <= eps
        again = False
        for j in range(it + 1):
            same = True
            for i in range(n):
                if seen[j, i] != mask[i]:
                    same = False
                    break
            if same:
                again = True
                break
        if again:
            break
    return H, mask, fits, status


# --------------------------------------------------------------------------- public
def _pts(a, name):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be a finite (N, 2) array, got shape {a.shape}")
    return a


def _check_H(H, name="H"):
    H = np.asarray(H, dtype=np.float64)
    if H.shape != (3, 3) or not np.all(np.isfinite(H)):
        raise InputError(f"{name} must be a finite 3x3 matrix, got shape {H.shape}")
    return H


def sampson_distances(H, src, dst) -> np.ndarray:
    """Sampson distance (px) of every correspondence to ``H``: first-order geometric error.

    ``sqrt(e^T (J J^T)^-1 e)`` with ``e`` the two algebraic residuals of ``dst ~ H src`` and ``J``
    their Jacobian in the four coordinates (see the module docstring); ``inf`` where undefined.

    Examples
    --------
    >>> import numpy as np
    >>> H = np.eye(3)
    >>> sampson_distances(H, np.array([[0., 0.]]), np.array([[2., 0.]])).round(6)  # half of 2 px, times sqrt 2
    array([1.414214])
    """
    H = _check_H(H)
    src, dst = _pts(src, "src"), _pts(dst, "dst")
    out = np.empty((len(src), 2))
    _residuals(H, src, dst, np.ones(len(src)), 0, out)
    d = np.sqrt((out ** 2).sum(axis=1))
    d[d >= 1e6] = np.inf
    return d


def refine_homography(src, dst, H0=None, *, cost: str = "sampson", weights=None, max_iter: int = 100,
                      tol: float = 1e-10) -> np.ndarray:
    """Levenberg-Marquardt refinement of H on weighted squared residuals (compiled).

    Parameters
    ----------
    src, dst : array_like (N, 2), N >= 4
        Correspondences (pixels), ``dst ~ H src``.
    H0 : ndarray (3, 3), optional
        Start (default: the normalised DLT of the data).
    cost : {"sampson", "transfer", "symmetric"}, default "sampson"
        Sampson distance (Gold Standard approximation, noise in both images), one-way transfer
        error in image 2, or symmetric transfer error.
    weights : array_like (N,), optional
        Non-negative weight per correspondence on its squared residual (default 1).
    max_iter : int, default 100
    tol : float, default 1e-10
        Stop when an accepted step lowers the cost by less than ``tol`` relative.

    Returns
    -------
    H : ndarray (3, 3)
        ``H[2, 2] == 1``; ``H0`` itself if no step lowered the cost.
    """
    src, dst = _pts(src, "src"), _pts(dst, "dst")
    if len(src) != len(dst) or len(src) < 4:
        raise InputError(f"src and dst need the same length >= 4, got {len(src)} and {len(dst)}")
    if cost not in _COST_CODE:
        raise InputError(f"cost must be one of {COSTS}, got {cost!r}")
    H0 = dlt_homography(src, dst) if H0 is None else normalize_scale(_check_H(H0, "H0"))
    if weights is None:
        sw = np.ones(len(src))
    else:
        w = np.asarray(weights, dtype=np.float64).ravel()
        if w.shape != (len(src),) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise InputError(f"weights must be {len(src)} finite non-negative numbers")
        sw = np.sqrt(w)
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    Hn = T2 @ H0 @ np.linalg.inv(T1)
    if not abs(Hn[2, 2]) > 1e-8 * np.abs(Hn).max():
        return H0
    Hn = Hn / Hn[2, 2]
    T2i = np.linalg.inv(T2)
    p, f, _ = _lm(Hn.ravel()[:8].copy(), T1, T2i, src, dst, sw, _COST_CODE[cost], int(max_iter), float(tol))
    H = np.empty((3, 3))
    _to_pixel_H(p, T1, T2i, H)
    if not (np.isfinite(f) and np.all(np.isfinite(H))):
        return H0
    return normalize_scale(H)


#: Inlier tests of :func:`readmit_refit` (as ``find_homography``'s ``inlier_test``).
INLIER_TESTS = ("reprojection", "kslack")


def readmit_refit(src, dst, H0, eps: float, *, rounds: int = 3, cost: str = "sampson",
                  inlier_test: str = "reprojection", max_iter: int = 100, tol: float = 1e-10):
    """Re-admit every correspondence within ``eps`` of H, refit H on them, repeat (compiled).

    Each round selects the correspondences whose inlier-test residual under the current H is
    ``<= eps`` and refits H on them by :func:`refine_homography` (``cost``), from the current H;
    it stops after ``rounds`` fits or when the selected set repeats one selected before, or when
    fewer than 4 (or collinear) correspondences are selected.

    Parameters
    ----------
    src, dst : array_like (N, 2)
    H0 : ndarray (3, 3)
    eps : float
        Inlier threshold (px).
    rounds : int, default 3
    cost : {"sampson", "transfer", "symmetric"}, default "sampson"
    inlier_test : {"reprojection", "kslack"}, default "reprojection"
        ``||H src - dst|| <= eps`` (OpenCV's) or ``max(|dx|, |dy|) <= eps`` with the point on
        the same side of H's vanishing line as the centroid of src.
    max_iter, tol : as for :func:`refine_homography`.

    Returns
    -------
    H : ndarray (3, 3)
        The last fit (``H0`` scaled to ``H[2, 2] = 1`` if no fit was made).
    mask : ndarray of bool (N,)
        The correspondences within eps of the returned H.
    fits : int
    ok : bool
        False when a round stopped on fewer than 4 (or collinear) selected correspondences.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.geometry.homography_ml import readmit_refit
    >>> rng = np.random.default_rng(3)
    >>> src = rng.uniform(0, 400, (80, 2)); dst = src + [4.0, -2.0] + rng.normal(0, 0.3, (80, 2))
    >>> dst[:20] = rng.uniform(0, 400, (20, 2))                       # outliers
    >>> H, mask, fits, ok = readmit_refit(src, dst, np.eye(3) + [[0, 0, 3], [0, 0, -2], [0, 0, 0]], 2.0)
    >>> bool(mask[20:].all()), int(mask[:20].sum()), ok
    (True, 0, True)
    """
    src, dst = _pts(src, "src"), _pts(dst, "dst")
    if len(src) != len(dst):
        raise InputError(f"src and dst need the same length, got {len(src)} and {len(dst)}")
    if cost not in _COST_CODE:
        raise InputError(f"cost must be one of {COSTS}, got {cost!r}")
    if inlier_test not in INLIER_TESTS:
        raise InputError(f"inlier_test must be one of {INLIER_TESTS}, got {inlier_test!r}")
    H0 = normalize_scale(_check_H(H0, "H0"))
    H, mask, fits, status = _readmit_refit(src, dst, H0, float(eps), max(1, int(rounds)), _COST_CODE[cost],
                                           INLIER_TESTS.index(inlier_test), int(max_iter), float(tol))
    return H, mask, int(fits), status == 0


def robust_sigma(d) -> float:
    """Noise scale sigma from Sampson distances: ``sqrt(median(d^2) / (2 ln 2))``.

    ``d^2 / sigma^2`` is chi-square with 2 degrees of freedom for inliers, whose median is
    ``2 ln 2``; the median makes the estimate insensitive to up to half the data being outliers.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> d = np.hypot(*rng.normal(0, 0.7, (2, 20000)))   # 2-d Gaussian, sigma 0.7
    >>> round(robust_sigma(d), 2)
    0.7
    """
    d = np.asarray(d, dtype=np.float64)
    d = d[np.isfinite(d)]
    if len(d) == 0:
        return float("nan")
    return float(np.sqrt(np.median(d ** 2) / (2.0 * np.log(2.0))))


def magsac_weights(r, sigma_max: float, dof: int = MAGSAC_DOF, k: float = MAGSAC_K) -> np.ndarray:
    """MAGSAC++ weights: the inlier likelihood of residual ``r`` marginalised over sigma in (0, sigma_max].

    ``w(r) ~ Gamma_u((dof - 1) / 2, r^2 / (2 sigma_max^2)) - Gamma_u((dof - 1) / 2, k^2 / 2)`` for
    ``r < k sigma_max`` and 0 beyond (``Gamma_u`` the upper incomplete gamma function), scaled so
    that ``w(0) = 1``.

    Examples
    --------
    >>> w = magsac_weights([0.0, 1.0, 2.0, 10.0], sigma_max=1.0)
    >>> w.round(3).tolist()
    [1.0, 0.8, 0.258, 0.0]
    """
    from scipy.special import gammaincc

    r = np.asarray(r, dtype=np.float64)
    a = (dof - 1) / 2.0
    floor = gammaincc(a, k * k / 2.0)
    with np.errstate(invalid="ignore"):
        w = (gammaincc(a, r * r / (2.0 * sigma_max ** 2)) - floor) / (1.0 - floor)
    w[~(r < k * sigma_max)] = 0.0
    return np.clip(w, 0.0, 1.0)


def ml_homography(src, dst, H0=None, *, trim: float | None = None, max_rounds: int = 10, max_iter: int = 100):
    """Gold Standard (Sampson) homography with a robust noise-scale estimate.

    Fits H by :func:`refine_homography` (``cost="sampson"``) on all given correspondences,
    estimates sigma by :func:`robust_sigma` and, with ``trim``, keeps the correspondences whose
    Sampson distance is within ``trim * sigma`` and refits on them (at most ``max_rounds`` fits,
    until the kept set repeats; the returned H is fitted on the returned ``kept``, unless the
    rounds ran out).

    Parameters
    ----------
    src, dst : array_like (N, 2)
        The inlier set (N >= 4).
    H0 : ndarray (3, 3), optional
    trim : float, optional
        Cut in units of sigma (e.g. ``sqrt(CHI2_2_Q99) = 3.03``, the 0.99 bound); None keeps all.
    max_rounds, max_iter : int

    Returns
    -------
    H : ndarray (3, 3)
    sigma : float
        Robust noise scale (px) of the final fit's Sampson distances over the kept set.
    kept : ndarray of bool (N,)

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.geometry.homography_ml import ml_homography
    >>> rng = np.random.default_rng(1)
    >>> H = np.array([[0.9, 0.1, 10], [-0.1, 1.0, 5], [1e-4, 0, 1]])
    >>> src = rng.uniform(0, 500, (400, 2))
    >>> dst = src @ H[:2, :2].T + H[:2, 2]; dst /= (src @ H[2, :2] + 1)[:, None]
    >>> src_n, dst_n = src + rng.normal(0, 0.5, src.shape), dst + rng.normal(0, 0.5, dst.shape)
    >>> Hm, sigma, kept = ml_homography(src_n, dst_n)
    >>> 0.45 < sigma < 0.55, bool(kept.all())
    (True, True)
    """
    src, dst = _pts(src, "src"), _pts(dst, "dst")
    kept = np.ones(len(src), bool)
    H = H0
    seen = set()
    for _ in range(max(1, int(max_rounds))):
        H = refine_homography(src[kept], dst[kept], H, cost="sampson", max_iter=max_iter)
        seen.add(kept.tobytes())
        if trim is None:
            break
        d = sampson_distances(H, src, dst)
        sigma = robust_sigma(d[kept])
        new = d <= trim * sigma
        if not sigma > 0 or new.sum() < 4 or new.tobytes() in seen:
            break
        kept = new
    d = sampson_distances(H, src, dst)
    return H, robust_sigma(d[kept]), kept


def sigma_consensus_homography(src, dst, H0, sigma_max: float, *, cost: str = "transfer", iterations: int = 3,
                               max_iter: int = 50) -> np.ndarray:
    """MAGSAC++-style sigma-consensus polish: IRLS with :func:`magsac_weights` of the residuals.

    Each iteration weights every correspondence by ``magsac_weights(r, sigma_max)`` (``r`` its
    residual under the current H for ``cost``) and refits by weighted :func:`refine_homography`.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.geometry.homography_ml import sigma_consensus_homography
    >>> rng = np.random.default_rng(2)
    >>> H = np.array([[1.0, 0.02, 4], [0.01, 1.1, -3], [0, 1e-4, 1]])
    >>> src = rng.uniform(0, 500, (300, 2))
    >>> dst = src @ H[:2, :2].T + H[:2, 2]; dst /= (src @ H[2, :2] + 1)[:, None]
    >>> dst[:30] += 40.0                                              # gross outliers
    >>> Hs = sigma_consensus_homography(src, dst + rng.normal(0, 0.3, dst.shape), H, sigma_max=1.0)
    >>> from fitmatch.geometry.homography import apply_homography
    >>> bool(np.abs(apply_homography(Hs, src) - apply_homography(H, src)).max() < 0.3)
    True
    """
    from fitmatch.geometry.homography import transfer_error

    src, dst = _pts(src, "src"), _pts(dst, "dst")
    H = normalize_scale(_check_H(H0, "H0"))
    for _ in range(max(1, int(iterations))):
        r = sampson_distances(H, src, dst) if cost == "sampson" else transfer_error(H, src, dst)
        w = magsac_weights(r, sigma_max)
        if (w > 0).sum() < 4:
            break
        H = refine_homography(src, dst, H, cost=cost, weights=w, max_iter=max_iter)
    return H


# --------------------------------------------------------------------------- consensus search
@njit(cache=True)
def _dlt_sample(src, dst, idx, H):
    """Normalised DLT on the correspondences idx; writes H (pixels); returns False if degenerate."""
    m = len(idx)
    cx = 0.0
    cy = 0.0
    dx = 0.0
    dy = 0.0
    for i in range(m):
        cx += src[idx[i], 0]
        cy += src[idx[i], 1]
        dx += dst[idx[i], 0]
        dy += dst[idx[i], 1]
    cx /= m
    cy /= m
    dx /= m
    dy /= m
    s1 = 0.0
    s2 = 0.0
    for i in range(m):
        s1 += np.sqrt((src[idx[i], 0] - cx) ** 2 + (src[idx[i], 1] - cy) ** 2)
        s2 += np.sqrt((dst[idx[i], 0] - dx) ** 2 + (dst[idx[i], 1] - dy) ** 2)
    if s1 == 0.0 or s2 == 0.0:
        return False
    s1 = np.sqrt(2.0) * m / s1
    s2 = np.sqrt(2.0) * m / s2
    # normal equations of the DLT rows with h33 = 1 (normalised coordinates: the centroid of
    # the sample maps to a finite point, so h33 != 0)
    A = np.zeros((8, 8))
    rhs = np.zeros(8)
    r = np.empty(8)
    for i in range(m):
        x = (src[idx[i], 0] - cx) * s1
        y = (src[idx[i], 1] - cy) * s1
        u = (dst[idx[i], 0] - dx) * s2
        v = (dst[idx[i], 1] - dy) * s2
        for row in range(2):
            # row 0: (x, y, 1, 0, 0, 0, -u x, -u y) h = u;  row 1: (0, 0, 0, x, y, 1, -v x, -v y) h = v
            t = u if row == 0 else v
            for j in range(8):
                r[j] = 0.0
            r[3 * row] = x
            r[3 * row + 1] = y
            r[3 * row + 2] = 1.0
            r[6] = -t * x
            r[7] = -t * y
            for a in range(8):
                rhs[a] += r[a] * t
                for b in range(a, 8):
                    A[a, b] += r[a] * r[b]
    for a in range(8):
        for b in range(a):
            A[a, b] = A[b, a]
    h = np.empty(9)
    if not _solve_inplace(A, rhs, h):
        return False
    h[8] = 1.0
    # H = T2^-1 Hn T1 with T1 = [[s1, 0, -s1 cx], [0, s1, -s1 cy], [0, 0, 1]] and
    # T2^-1 = [[1/s2, 0, dx], [0, 1/s2, dy], [0, 0, 1]], written out (Hn = h reshaped 3x3)
    for i in range(3):
        H[i, 0] = h[3 * i] * s1
        H[i, 1] = h[3 * i + 1] * s1
        H[i, 2] = h[3 * i + 2] - s1 * (cx * h[3 * i] + cy * h[3 * i + 1])
    if H[2, 2] == 0.0:
        return False
    for j in range(3):
        H[0, j] = H[0, j] / s2 + dx * H[2, j]
        H[1, j] = H[1, j] / s2 + dy * H[2, j]
    w = H[2, 2]
    for a in range(3):
        for b in range(3):
            H[a, b] /= w
    return True


@njit(cache=True)
def _msac_score(H, src, dst, t2, bound=np.inf):
    """sum_i min(||H x_i - x'_i||^2, t^2) (lower is better); stops early once above ``bound``."""
    s = 0.0
    for i in range(src.shape[0]):
        if s >= bound:
            return s
        x, y = src[i, 0], src[i, 1]
        w = H[2, 0] * x + H[2, 1] * y + H[2, 2]
        if w == 0.0:
            s += t2
            continue
        ex = (H[0, 0] * x + H[0, 1] * y + H[0, 2]) / w - dst[i, 0]
        ey = (H[1, 0] * x + H[1, 1] * y + H[1, 2]) / w - dst[i, 1]
        r2 = ex * ex + ey * ey
        s += r2 if r2 < t2 else t2
    return s


@njit(cache=True)
def _keep(tops, scores, origins, H, sc, origin):
    """Insert H into the ascending top list if it beats its last entry."""
    M = len(scores)
    if not sc < scores[M - 1]:
        return
    j = M - 1
    while j > 0 and scores[j - 1] > sc:
        scores[j] = scores[j - 1]
        origins[j] = origins[j - 1]
        tops[j, :, :] = tops[j - 1]
        j -= 1
    scores[j] = sc
    origins[j] = origin
    tops[j, :, :] = H


@njit(cache=True)
def _local_opt(src, dst, H, sc, t2_in, t2, rounds):
    """Local optimisation of a hypothesis: DLT on every datum within sqrt(t2_in) of H, kept while
    its MSAC cost (truncation t2) drops; at most ``rounds`` refits. Returns (H, cost)."""
    n = src.shape[0]
    best = H.copy()
    Hn = np.empty((3, 3))
    idx = np.empty(n, np.int64)
    for _ in range(rounds):
        m = 0
        for i in range(n):
            x, y = src[i, 0], src[i, 1]
            w = best[2, 0] * x + best[2, 1] * y + best[2, 2]
            if w == 0.0:
                continue
            ex = (best[0, 0] * x + best[0, 1] * y + best[0, 2]) / w - dst[i, 0]
            ey = (best[1, 0] * x + best[1, 1] * y + best[1, 2]) / w - dst[i, 1]
            if ex * ex + ey * ey <= t2_in:
                idx[m] = i
                m += 1
        if m < 8 or not _dlt_sample(src, dst, idx[:m], Hn):
            break
        c = _msac_score(Hn, src, dst, t2, sc)
        if not c < sc:
            break
        best[:, :] = Hn
        sc = c
    return best, sc


@njit(cache=True)
def _search(src, dst, pool, H0s, t2, n_hyp, sample_size, seed, n_best, lo_rounds, t2_lo):
    np.random.seed(seed)
    tops = np.zeros((n_best, 3, 3))
    scores = np.full(n_best, np.inf)
    origins = np.full(n_best, -2, np.int64)
    for c in range(H0s.shape[0]):
        H0 = H0s[c].copy()
        sc = _msac_score(H0, src, dst, t2)
        if lo_rounds > 0:
            H0, sc = _local_opt(src, dst, H0, sc, t2_lo, t2, lo_rounds)
        _keep(tops, scores, origins, H0, sc, c)
    H = np.empty((3, 3))
    idx = np.empty(sample_size, np.int64)
    npool = len(pool)
    perm = pool.copy()
    for _ in range(n_hyp):
        # a sample without replacement (partial Fisher-Yates)
        for j in range(sample_size):
            k = j + np.random.randint(npool - j)
            tmp = perm[j]
            perm[j] = perm[k]
            perm[k] = tmp
            idx[j] = perm[j]
        if not _dlt_sample(src, dst, idx, H):
            continue
        sc = _msac_score(H, src, dst, t2, scores[n_best - 1])
        if lo_rounds > 0 and sc < scores[0]:  # a new best: optimise it locally first
            Hl, sc = _local_opt(src, dst, H, sc, t2_lo, t2, lo_rounds)
            _keep(tops, scores, origins, Hl, sc, -1)
        else:
            _keep(tops, scores, origins, H, sc, -1)
    return tops, scores, origins


def msac_score(H, src, dst, threshold: float) -> float:
    """Truncated quadratic (MSAC) cost ``sum_i min(||H x_i - x'_i||^2, threshold^2)`` (px^2)."""
    return float(_msac_score(np.asarray(H, np.float64), _pts(src, "src"), _pts(dst, "dst"), float(threshold) ** 2))


def consensus_search(src, dst, threshold: float, *, pool=None, starts=(), n_hypotheses: int = 200,
                     sample_size: int = 8, seed: int = 0, n_best: int = 1, lo_rounds: int = 0,
                     lo_threshold: float | None = None):
    """The models of lowest MSAC cost among ``starts`` and DLT fits of random samples of ``pool``.

    Parameters
    ----------
    src, dst : array_like (N, 2)
    threshold : float
        Truncation of the MSAC cost (px).
    pool : bool array (N,), optional
        Correspondences to draw samples from (default all), e.g. a pre-filter's survivors.
    starts : sequence of (3, 3) arrays
        Models scored as they are (e.g. a RANSAC result).
    n_hypotheses, sample_size : int
        Random samples (without replacement) of ``sample_size`` pooled correspondences, each
        fitted by the normalised DLT.
    seed : int
    n_best : int, default 1
        How many of the best models to return.
    lo_rounds : int, default 0
        Local optimisation: a start, and each sample model that beats the best so far, is
        refitted by the normalised DLT on every correspondence within ``lo_threshold`` of it,
        at most ``lo_rounds`` times, while its MSAC cost drops.
    lo_threshold : float, optional
        Inlier threshold (px) of the local optimisation (default ``threshold``).

    Returns
    -------
    H : ndarray (3, 3) or None, or a list of them with ``n_best > 1``
        Best first; None when no start was given and no sample gave a model (with
        ``n_best > 1``: only the models found).
    cost : float (or list)
    origin : int (or list)
        Index into ``starts`` of the model, -1 for a sample.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.geometry.homography_ml import consensus_search
    >>> rng = np.random.default_rng(0)
    >>> src = rng.uniform(0, 400, (100, 2)); dst = src + [5.0, -3.0] + rng.normal(0, 0.3, (100, 2))
    >>> dst[:30] = rng.uniform(0, 400, (30, 2))                       # 30 % outliers
    >>> H, cost, origin = consensus_search(src, dst, 2.0, starts=[np.eye(3)], n_hypotheses=100)
    >>> from fitmatch.geometry.homography import apply_homography
    >>> bool(np.abs(apply_homography(H, src[30:]) - src[30:] - [5, -3]).max() < 1.0), origin
    (True, -1)
    """
    src, dst = _pts(src, "src"), _pts(dst, "dst")
    pool_idx = np.flatnonzero(np.ones(len(src), bool) if pool is None else np.asarray(pool, bool)).astype(np.int64)
    H0s = np.array([normalize_scale(_check_H(H, "starts")) for H in starts], dtype=np.float64).reshape(-1, 3, 3)
    if sample_size < 4:
        raise InputError(f"sample_size must be >= 4, got {sample_size}")
    if n_best < 1:
        raise InputError(f"n_best must be >= 1, got {n_best}")
    n_hyp = int(n_hypotheses) if len(pool_idx) >= sample_size else 0
    lo_threshold = threshold if lo_threshold is None else lo_threshold
    tops, scores, origins = _search(src, dst, pool_idx, H0s, float(threshold) ** 2, n_hyp, int(sample_size),
                                    int(seed) % (2 ** 31), int(n_best), int(lo_rounds), float(lo_threshold) ** 2)
    found = [i for i in range(n_best) if np.isfinite(scores[i]) and origins[i] != -2]
    if n_best == 1:
        if not found:
            return None, float("inf"), -2
        return normalize_scale(tops[0]), float(scores[0]), int(origins[0])
    return ([normalize_scale(tops[i]) for i in found], [float(scores[i]) for i in found],
            [int(origins[i]) for i in found])
