"""Refit a homography to matched points by minimising the summed symmetric transfer error.

The objective is the geometric part of eq. (2) of Isack & Boykov summed over the matches,
``sum_i ||H p_i - q_i|| + ||H^-1 q_i - p_i||`` (norms, not squares: the energies of the paper are
sums of these distances). It is minimised by Levenberg-Marquardt least squares
(MINPACK's ``lmder``, :func:`scipy.optimize.leastsq`) on a smoothed square root of each
distance, ``r = (e² + ε²)^(1/4)`` (so ``Σ r² ≈ Σ e``), over the 9 entries of H in Hartley
normalised coordinates (plus the residual ``‖h‖² − 1`` fixing the scale), with the **analytic
Jacobian** of these residuals (:func:`ste_residuals`); the result is returned only if it lowers
the exact objective, so a refit never increases it.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> H = np.array([[1.1, 0.05, 3.], [-0.02, 0.95, -2.], [1e-4, 2e-5, 1.]])
>>> p = rng.uniform(0, 500, (40, 2))
>>> from fitmatch.geometry.homography import apply_homography
>>> q = apply_homography(H, p) + rng.normal(0, 0.3, (40, 2))
>>> H0 = H + np.diag([0.01, -0.01, 0.0])
>>> H1 = refine_homography_ste(H0, p, q)
>>> bool(ste_sum(H1, p, q) < ste_sum(H0, p, q))
True
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.optimize import leastsq

from fitmatch.geometry.homography import normalize_scale, normalizing_transform, symmetric_transfer_error

_EPS = 1e-3
_BIG = 1e6
_FTOL = 1e-10
_GTOL = 1e-8  # least_squares' default, kept
_NAN33 = np.full((3, 3), np.nan)


def ste_sum(H: np.ndarray, src: np.ndarray, dst: np.ndarray) -> float:
    """``sum_i ||H p_i - q_i|| + ||H^-1 q_i - p_i||`` (``inf`` for a singular H)."""
    if len(src) == 0:
        return 0.0
    return float(np.sum(symmetric_transfer_error(H, src, dst)))


@njit(cache=True)
def _ste_kernel(x, a, b, s1, s2, Hi, want_jac, r, J):  # pragma: no cover - compiled
    n = a.shape[0]
    eps2 = _EPS * _EPS
    for i in range(n):
        ax, ay = a[i, 0], a[i, 1]
        bx, by = b[i, 0], b[i, 1]
        # forward: H a~
        p0 = x[0] * ax + x[1] * ay + x[2]
        p1 = x[3] * ax + x[4] * ay + x[5]
        w = x[6] * ax + x[7] * ay + x[8]
        fx, fy = p0 / w, p1 / w
        dx, dy = fx - bx, fy - by
        uf = np.sqrt((dx * dx + dy * dy) / (s2 * s2) + eps2)
        rf = np.sqrt(uf)
        # backward: H^-1 b~
        g0 = Hi[0, 0] * bx + Hi[0, 1] * by + Hi[0, 2]
        g1 = Hi[1, 0] * bx + Hi[1, 1] * by + Hi[1, 2]
        g2 = Hi[2, 0] * bx + Hi[2, 1] * by + Hi[2, 2]
        gx, gy = g0 / g2, g1 / g2
        ex, ey = gx - ax, gy - ay
        ub = np.sqrt((ex * ex + ey * ey) / (s1 * s1) + eps2)
        rb = np.sqrt(ub)
        okf = np.isfinite(rf)
        okb = np.isfinite(rb)
        r[i] = rf if okf else _BIG
        r[n + i] = rb if okb else _BIG
        if not want_jac:
            continue
        # forward: d fa_c / d H_jk = (δ_cj − fa_c δ_2j) a~_k / w ; dr = (d · dfa) / (2 s2² rf uf)
        cf = 1.0 / (2.0 * s2 * s2 * rf * uf * w)
        rows0 = dx * cf
        rows1 = dy * cf
        rows2 = -(dx * fx + dy * fy) * cf
        # backward: d fb_c / d H_jk = −(Hi_cj − fb_c Hi_2j) [fb, 1]_k ; dr = (e · dfb) / (2 s1² rb ub)
        cb = -1.0 / (2.0 * s1 * s1 * rb * ub)
        sf = ex * gx + ey * gy
        for j in range(3):
            rowf = rows0 if j == 0 else (rows1 if j == 1 else rows2)
            tb = (ex * Hi[0, j] + ey * Hi[1, j] - sf * Hi[2, j]) * cb
            vf0, vf1, vf2 = rowf * ax, rowf * ay, rowf
            vb0, vb1, vb2 = tb * gx, tb * gy, tb
            if okf and np.isfinite(vf0) and np.isfinite(vf1) and np.isfinite(vf2):
                J[i, 3 * j] = vf0
                J[i, 3 * j + 1] = vf1
                J[i, 3 * j + 2] = vf2
            else:
                J[i, 3 * j] = 0.0
                J[i, 3 * j + 1] = 0.0
                J[i, 3 * j + 2] = 0.0
            if okb and np.isfinite(vb0) and np.isfinite(vb1) and np.isfinite(vb2):
                J[n + i, 3 * j] = vb0
                J[n + i, 3 * j + 1] = vb1
                J[n + i, 3 * j + 2] = vb2
            else:
                J[n + i, 3 * j] = 0.0
                J[n + i, 3 * j + 1] = 0.0
                J[n + i, 3 * j + 2] = 0.0
    ss = 0.0
    for k in range(9):
        ss += x[k] * x[k]
        if want_jac:
            J[2 * n, k] = 2.0 * x[k]
    r[2 * n] = ss - 1.0


@njit(cache=True)
def _ste_fill(x, a, b, s1, s2, Hi, r, J):  # pragma: no cover - compiled
    """:func:`ste_residuals` with ``jac=True`` into ``r``, ``J`` given ``Hi = inv(x)`` (NaN if singular)."""
    for i in range(3):
        for j in range(3):
            if not np.isfinite(Hi[i, j]):
                r[:] = _BIG
                J[:] = 0.0
                return
    _ste_kernel(x, a, b, s1, s2, Hi, True, r, J)


def ste_residuals(x: np.ndarray, a: np.ndarray, b: np.ndarray, s1: float, s2: float, jac: bool = False):
    """The least-squares residuals of the STE refit, and optionally their Jacobian.

    Parameters
    ----------
    x : ndarray (9,)
        The homography in normalised coordinates, row-major (``a -> b``).
    a, b : ndarray (n, 2)
        Normalised source / destination points (``a = s1·p + t1``, ``b = s2·q + t2``).
    s1, s2 : float
        The normalisations' scales: errors are measured in pixels, ``‖H a − b‖ / s2`` and
        ``‖H⁻¹ b − a‖ / s1``.
    jac : bool
        Also return the Jacobian ``∂r/∂x`` (2n + 1, 9).

    Returns
    -------
    r : ndarray (2n + 1,)
        ``(e_f² + ε²)^(1/4)`` for the n forward errors, the same for the n backward ones, and
        ``‖x‖² − 1``. Non-finite entries (a point mapped to infinity, singular H) are set to 1e6
        and their Jacobian rows to 0.
    J : ndarray (2n + 1, 9), if ``jac``

    Examples
    --------
    >>> import numpy as np
    >>> a = np.array([[0., 0.], [1., 0.], [0., 1.], [1., 1.]])
    >>> r = ste_residuals(np.eye(3).ravel() / np.sqrt(3), a, a, 1.0, 1.0)
    >>> bool(np.allclose(r[:8], np.sqrt(1e-3)))
    True
    """
    a = np.ascontiguousarray(a, np.float64)
    b = np.ascontiguousarray(b, np.float64)
    x = np.ascontiguousarray(x, np.float64)
    n = len(a)
    r = np.empty(2 * n + 1)
    J = np.empty((2 * n + 1, 9)) if jac else np.empty((0, 9))
    try:
        Hi = np.linalg.inv(x.reshape(3, 3))
    except np.linalg.LinAlgError:
        r[:] = _BIG
        if jac:
            J[:] = 0.0
            return r, J
        return r
    if not np.all(np.isfinite(Hi)):
        r[:] = _BIG
        if jac:
            J[:] = 0.0
            return r, J
        return r
    with np.errstate(all="ignore"):
        _ste_kernel(x, a, b, float(s1), float(s2), Hi, bool(jac), r, J)
    return (r, J) if jac else r


def refine_homography_ste(H: np.ndarray, src: np.ndarray, dst: np.ndarray, max_nfev: int = 200) -> np.ndarray:
    """H (3x3) lowering :func:`ste_sum` from the start ``H``; ``H`` itself if no lower one is found.

    Levenberg-Marquardt (MINPACK's ``lmder`` through :func:`scipy.optimize.leastsq`, the routine
    behind ``least_squares(method="lm")``, called without that wrapper's per-evaluation overhead)
    with the analytic Jacobian (:func:`ste_residuals`, residuals and Jacobian from one compiled
    pass), at most ``2 · max_nfev`` residual evaluations (about ``max_nfev`` Jacobians). Needs at
    least 4 matches (returns ``H`` unchanged otherwise).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> src = rng.uniform(0, 100, (30, 2)); H_true = np.array([[1.1, 0.05, 3], [0, 0.95, -2], [1e-4, 0, 1]])
    >>> from fitmatch.geometry.homography import apply_homography
    >>> dst = apply_homography(H_true, src) + rng.normal(0, 0.3, (30, 2))
    >>> H0 = H_true + np.diag([0.02, -0.02, 0.0])
    >>> bool(ste_sum(refine_homography_ste(H0, src, dst), src, dst) < ste_sum(H0, src, dst))
    True
    """
    src = np.asarray(src, np.float64)
    dst = np.asarray(dst, np.float64)
    H = normalize_scale(np.asarray(H, np.float64))
    if len(src) < 4:
        return H
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    a = np.ascontiguousarray(src @ T1[:2, :2].T + T1[:2, 2])
    b = np.ascontiguousarray(dst @ T2[:2, :2].T + T2[:2, 2])
    s1, s2 = float(T1[0, 0]), float(T2[0, 0])  # the similarity scales; errors are measured in pixels
    Hn = T2 @ H @ np.linalg.inv(T1)
    x0 = (Hn / np.linalg.norm(Hn)).ravel()
    n = len(a)
    r = np.empty(2 * n + 1)
    J = np.empty((2 * n + 1, 9))
    last = np.full(9, np.nan)  # the x whose Jacobian J holds

    def fun(x):
        # MINPACK asks for the Jacobian at the point it evaluated last: compute both in one pass
        last[:] = x
        try:
            Hi = np.linalg.inv(x.reshape(3, 3))
        except np.linalg.LinAlgError:
            Hi = _NAN33
        _ste_fill(x, a, b, s1, s2, Hi, r, J)
        return r.copy()

    def jac(x):
        if not np.array_equal(x, last):
            fun(x)
        return J.copy()

    try:
        # full_output: MINPACK's status comes back instead of a warning ("maxfev reached" is normal
        # here; the result is kept only if it lowers the objective), and warning filters, which
        # are process-wide, are not touched from concurrent threads
        x = leastsq(fun, x0, Dfun=jac, full_output=True, ftol=_FTOL, xtol=_FTOL, gtol=_GTOL,
                    maxfev=max(2, 2 * int(max_nfev)))[0]
    except Exception:  # pragma: no cover - MINPACK failure keeps the start
        return H
    try:
        Hr = normalize_scale(np.linalg.inv(T2) @ x.reshape(3, 3) @ T1)
    except Exception:  # pragma: no cover
        return H
    if not np.all(np.isfinite(Hr)):
        return H
    return Hr if ste_sum(Hr, src, dst) < ste_sum(H, src, dst) else H
