"""Refit a homography to matched points by minimising the summed symmetric transfer error.

The objective is the geometric part of eq. (2) of Isack & Boykov summed over the matches,
``sum_i ||H p_i - q_i|| + ||H^-1 q_i - p_i||`` (norms, not squares: the energies of the paper are
sums of these distances). It is minimised by Levenberg-Marquardt least squares
(a compiled Levenberg–Marquardt loop by default, MINPACK's ``lmder`` through
:func:`scipy.optimize.leastsq` on request) on a smoothed square root of each distance,
``r = (e² + ε²)^(1/4)`` (so ``Σ r² ≈ Σ e``), over the 9 entries of H in Hartley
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
from fitmatch.geometry.small_linalg import cholesky_solve, inv3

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


@njit(cache=True)
def _inv3(x, Hi):  # pragma: no cover - compiled
    """Hi = inverse of the row-major 3x3 ``x`` (NaN when singular or not finite)."""
    det = inv3(x, Hi)
    if not (np.isfinite(det) and det != 0.0):
        Hi[:, :] = np.nan


@njit(cache=True)
def _damped_step(A, g, mu, step):  # pragma: no cover - compiled
    """Solve ``(A + mu diag(A)) step = -g`` (9x9, Cholesky); False if not positive definite."""
    n = 9
    M = np.empty((n, n))
    dmax = 0.0
    for i in range(n):
        dmax = max(dmax, A[i, i])
    for i in range(n):
        for j in range(n):
            M[i, j] = A[i, j]
        M[i, i] += mu * max(A[i, i], 1e-12 * dmax + 1e-300)
    rhs = np.empty(n)
    for i in range(n):
        rhs[i] = -g[i]
    return cholesky_solve(M, rhs, step)


@njit(cache=True)
def _normal(J, r, A, g):  # pragma: no cover - compiled
    m = r.shape[0]
    for i in range(9):
        g[i] = 0.0
        for j in range(9):
            A[i, j] = 0.0
    for k in range(m):
        rk = r[k]
        for i in range(9):
            ji = J[k, i]
            if ji == 0.0:
                continue
            g[i] += ji * rk
            for j in range(i, 9):
                A[i, j] += ji * J[k, j]
    for i in range(9):
        for j in range(i):
            A[i, j] = A[j, i]


@njit(cache=True)
def _lm_kernel(x0, a, b, s1, s2, max_fev, ftol, xtol, gtol):  # pragma: no cover - compiled
    """Levenberg–Marquardt on :func:`ste_residuals` from ``x0``: the best x found.

    Steps solve ``(JᵀJ + μ diag(JᵀJ)) δ = −Jᵀr``; a step is taken when it lowers ``‖r‖²``, and μ
    follows Nielsen's rule (``μ ← μ max(1/3, 1 − (2ρ − 1)³)`` after a step with gain ratio ρ,
    ``μ ← ν μ, ν ← 2ν`` after a rejected one). Stops when a step lowers ``‖r‖²`` by less than
    ``ftol`` relatively, moves x by less than ``xtol (‖x‖ + xtol)``, when ``max|Jᵀr| <= gtol ‖r‖²``,
    or after ``max_fev`` evaluations (each gives residuals and Jacobian in one pass).
    """
    n = a.shape[0]
    m = 2 * n + 1
    x = x0.copy()
    xn = np.empty(9)
    r = np.empty(m)
    J = np.empty((m, 9))
    rn = np.empty(m)
    Jn = np.empty((m, 9))
    Hi = np.empty((3, 3))
    A = np.empty((9, 9))
    g = np.empty(9)
    step = np.empty(9)
    _inv3(x, Hi)
    _ste_fill(x, a, b, s1, s2, Hi, r, J)
    cost = 0.0
    for k in range(m):
        cost += r[k] * r[k]
    fev = 1
    mu = 1e-3
    nu = 2.0
    while fev < max_fev:
        _normal(J, r, A, g)
        gmax = 0.0
        for i in range(9):
            gmax = max(gmax, abs(g[i]))
        if gmax <= gtol * cost:
            break
        done = False
        while fev < max_fev:
            if not _damped_step(A, g, mu, step):
                mu *= nu
                nu *= 2.0
                if mu > 1e30:
                    done = True
                    break
                continue
            for i in range(9):
                xn[i] = x[i] + step[i]
            _inv3(xn, Hi)
            _ste_fill(xn, a, b, s1, s2, Hi, rn, Jn)
            fev += 1
            cn = 0.0
            for k in range(m):
                cn += rn[k] * rn[k]
            if cn < cost:
                # predicted decrease of the damped model: δᵀ(μ D δ − g)
                pred = 0.0
                sx = 0.0
                snorm = 0.0
                dmax = 0.0
                for i in range(9):
                    dmax = max(dmax, A[i, i])
                for i in range(9):
                    pred += step[i] * (mu * max(A[i, i], 1e-12 * dmax + 1e-300) * step[i] - g[i])
                    sx += x[i] * x[i]
                    snorm += step[i] * step[i]
                rho = (cost - cn) / pred if pred > 0 else 0.0
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                small = cost - cn <= ftol * cost or np.sqrt(snorm) <= xtol * (np.sqrt(sx) + xtol)
                x[:] = xn
                r[:] = rn
                J[:, :] = Jn
                cost = cn
                if small:
                    done = True
                break
            mu *= nu
            nu *= 2.0
        if done:
            break
    return x


@njit(cache=True)
def _scaled(H):  # pragma: no cover - compiled
    """:func:`~fitmatch.geometry.homography.normalize_scale`."""
    big = 0.0
    fro = 0.0
    for i in range(3):
        for j in range(3):
            big = max(big, abs(H[i, j]))
            fro += H[i, j] * H[i, j]
    return H / H[2, 2] if abs(H[2, 2]) > 1e-12 * big else H / np.sqrt(fro)


@njit(cache=True)
def _ste_total(H, src, dst):  # pragma: no cover - compiled
    """:func:`ste_sum` (inf for a singular H or a point mapped to infinity)."""
    G = np.empty((3, 3))
    _inv3(H.ravel(), G)
    total = 0.0
    for n in range(src.shape[0]):
        x, y = src[n, 0], src[n, 1]
        u, v = dst[n, 0], dst[n, 1]
        w1 = H[2, 0] * x + H[2, 1] * y + H[2, 2]
        w2 = G[2, 0] * u + G[2, 1] * v + G[2, 2]
        ex = (H[0, 0] * x + H[0, 1] * y + H[0, 2]) / w1 - u
        ey = (H[1, 0] * x + H[1, 1] * y + H[1, 2]) / w1 - v
        fx = (G[0, 0] * u + G[0, 1] * v + G[0, 2]) / w2 - x
        fy = (G[1, 0] * u + G[1, 1] * v + G[1, 2]) / w2 - y
        e = np.sqrt(ex * ex + ey * ey) + np.sqrt(fx * fx + fy * fy)
        if not np.isfinite(e):
            return np.inf
        total += e
    return total


@njit(cache=True)
def _hartley_scale(p, c):  # pragma: no cover - compiled
    """:func:`~fitmatch.geometry.homography.normalizing_transform`: centroid into c, the scale."""
    n = p.shape[0]
    c[0] = 0.0
    c[1] = 0.0
    for i in range(n):
        c[0] += p[i, 0]
        c[1] += p[i, 1]
    c[0] /= n
    c[1] /= n
    d = 0.0
    for i in range(n):
        d += np.sqrt((p[i, 0] - c[0]) ** 2 + (p[i, 1] - c[1]) ** 2)
    d /= n
    return np.sqrt(2.0) / d if d > 0 else 1.0


@njit(cache=True)
def _refine_compiled(H0, src, dst, max_fev, ftol, xtol, gtol):  # pragma: no cover - compiled
    """:func:`refine_homography_ste` with ``solver="compiled"``, normalisations included."""
    H = _scaled(H0)
    n = src.shape[0]
    if n < 4:
        return H
    c1 = np.empty(2)
    c2 = np.empty(2)
    s1 = _hartley_scale(src, c1)
    s2 = _hartley_scale(dst, c2)
    a = np.empty((n, 2))
    b = np.empty((n, 2))
    for i in range(n):
        a[i, 0], a[i, 1] = s1 * src[i, 0] - s1 * c1[0], s1 * src[i, 1] - s1 * c1[1]
        b[i, 0], b[i, 1] = s2 * dst[i, 0] - s2 * c2[0], s2 * dst[i, 1] - s2 * c2[1]
    T1 = np.array([[s1, 0.0, -s1 * c1[0]], [0.0, s1, -s1 * c1[1]], [0.0, 0.0, 1.0]])
    T1i = np.array([[1.0 / s1, 0.0, c1[0]], [0.0, 1.0 / s1, c1[1]], [0.0, 0.0, 1.0]])
    T2 = np.array([[s2, 0.0, -s2 * c2[0]], [0.0, s2, -s2 * c2[1]], [0.0, 0.0, 1.0]])
    T2i = np.array([[1.0 / s2, 0.0, c2[0]], [0.0, 1.0 / s2, c2[1]], [0.0, 0.0, 1.0]])
    Hn = T2 @ H @ T1i
    x0 = (Hn / np.sqrt(np.sum(Hn * Hn))).ravel().copy()
    x = _lm_kernel(x0, a, b, s1, s2, max_fev, ftol, xtol, gtol)
    for i in range(9):
        if not np.isfinite(x[i]):
            return H
    Hr = T2i @ x.reshape(3, 3) @ T1
    for i in range(3):
        for j in range(3):
            if not np.isfinite(Hr[i, j]):
                return H
    Hr = _scaled(Hr)
    for i in range(3):
        for j in range(3):
            if not np.isfinite(Hr[i, j]):
                return H
    return Hr if _ste_total(Hr, src, dst) < _ste_total(H, src, dst) else H


def refine_homography_ste(H: np.ndarray, src: np.ndarray, dst: np.ndarray, max_nfev: int = 200,
                          solver: str = "compiled") -> np.ndarray:
    """H (3x3) lowering :func:`ste_sum` from the start ``H``; ``H`` itself if no lower one is found.

    Levenberg-Marquardt with the analytic Jacobian (:func:`ste_residuals`, residuals and Jacobian
    from one compiled pass), at most ``2 · max_nfev`` residual evaluations. ``solver="compiled"``
    (default): the whole loop compiled (damping by Nielsen's rule, see ``_lm_kernel``);
    ``solver="minpack"``: MINPACK's ``lmder`` through :func:`scipy.optimize.leastsq` (the routine
    behind ``least_squares(method="lm")``; about ``max_nfev`` Jacobians). Both stop at relative
    decrease / step 1e-10. Needs at least 4 matches (returns ``H`` unchanged otherwise).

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
    if solver == "compiled":
        return _refine_compiled(np.ascontiguousarray(H, np.float64), np.ascontiguousarray(src, np.float64),
                                np.ascontiguousarray(dst, np.float64), max(2, 2 * int(max_nfev)),
                                _FTOL, _FTOL, _GTOL)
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
    if solver != "minpack":
        raise ValueError(f"solver must be 'compiled' or 'minpack', got {solver!r}")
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
    return _accept(x, T1, T2, H, src, dst)


def _accept(x, T1, T2, H, src, dst):
    """The refit x (normalised coordinates) in pixels if it lowers the exact objective, else H."""
    if not np.all(np.isfinite(x)):
        return H
    try:
        Hr = normalize_scale(np.linalg.inv(T2) @ x.reshape(3, 3) @ T1)
    except Exception:  # pragma: no cover
        return H
    if not np.all(np.isfinite(Hr)):
        return H
    return Hr if ste_sum(Hr, src, dst) < ste_sum(H, src, dst) else H
