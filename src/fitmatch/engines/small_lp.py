"""Many tiny min-max LPs at once: ``min_x max_r (G_r x - c_r)`` in a few variables.

Each problem ``p`` owns the rows ``ptr[p]:ptr[p + 1]`` of a dense ``(R, n)`` matrix ``G`` and
``c`` (``n`` small, e.g. 3). In ``y = (x, z)`` it is the LP::

    minimise  z   subject to   G_r x - z <= c_r   (every row r of p)

solved here by a primal active-set (inequality-form simplex) method compiled with numba, one
problem after the other in one call. It starts from the feasible point ``(x0, max_r(G_r x0 -
c_r))`` with an empty working set; each step either moves along the projection of ``-e_z`` onto
the null space of the working rows (ratio test; the blocking row joins the working set) or, when
that projection is zero, computes the multipliers ``A_W^T lam = -e_z`` and stops if ``lam >= 0``
(optimal), else drops the row of the most negative multiplier (smallest row index on ties: Bland).
Degenerate (zero-length) steps are allowed; an iteration cap guards against cycling.

Every returned optimum carries a dual certificate, checked on the final ``x`` independently of
the path: ``lam >= 0`` with ``sum(lam) = 1`` (exact by construction, checked), the stationarity
residual ``|sum lam_r G_r|`` small against ``sum lam_r |G_r|``, and the complementarity gap
``z - sum lam_r (G_r x - c_r)`` small against the scale of the values. ``z`` is always reported as
``max_r(G_r x - c_r)`` recomputed at ``x``, so the reported value is attained by the reported
point. Problems that cannot be certified get a status instead of an answer:

``OPTIMAL`` (0)    certified optimum.
``UNBOUNDED`` (1)  a direction lowers every row (``max_r`` unbounded below).
``UNCERTIFIED`` (2) the iteration cap was hit or the certificate failed (numerical trouble).
``EMPTY`` (3)      the problem has no rows (any ``x``).

The caller falls back to a general LP solver for anything but ``OPTIMAL``. Nothing here knows
what the rows mean (the LP engine uses it to complete local variable blocks).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fitmatch.errors import InputError

__all__ = ["minmax_lp", "OPTIMAL", "UNBOUNDED", "UNCERTIFIED", "EMPTY", "MAX_VARS"]

OPTIMAL, UNBOUNDED, UNCERTIFIED, EMPTY = 0, 1, 2, 3
#: largest number of variables per problem (the working set is at most MAX_VARS + 1 rows)
MAX_VARS = 8


@njit(cache=True)
def _row_dot(G, r, n, y):
    """(G_r, -1) . y"""
    s = -y[n]
    for j in range(n):
        s += G[r, j] * y[j]
    return s


@njit(cache=True)
def _max_row(G, c, lo, hi, n, x):
    """``max_r (G_r x[:n] - c_r)`` over rows ``lo:hi`` (``-inf`` for no rows)."""
    z = -np.inf
    for r in range(lo, hi):
        v = -c[r]
        for j in range(n):
            v += G[r, j] * x[j]
        if v > z:
            z = v
    return z


@njit(cache=True)
def _qr_basis(G, W, k, n, Q, Rt):
    """Modified Gram-Schmidt on the columns (G_r, -1), r in W[:k]: Q (m, k) orthonormal,
    Rt (k, k) upper triangular with A_W^T = Q Rt. Returns False on a (numerically) dependent row."""
    m = n + 1
    for i in range(k):
        r = W[i]
        for a in range(m):
            Q[a, i] = G[r, a] if a < n else -1.0
        nrm0 = 0.0
        for a in range(m):
            nrm0 += Q[a, i] * Q[a, i]
        nrm0 = np.sqrt(nrm0)
        for j in range(i):
            Rt[j, i] = 0.0
        for _ in range(2):                 # Gram-Schmidt twice: orthogonal to working precision
            for j in range(i):
                s = 0.0
                for a in range(m):
                    s += Q[a, j] * Q[a, i]
                Rt[j, i] += s
                for a in range(m):
                    Q[a, i] -= s * Q[a, j]
        for j in range(i + 1, k):
            Rt[j, i] = 0.0
        nrm = 0.0
        for a in range(m):
            nrm += Q[a, i] * Q[a, i]
        nrm = np.sqrt(nrm)
        if nrm <= 1e-10 * nrm0:
            return False
        Rt[i, i] = nrm
        for a in range(m):
            Q[a, i] /= nrm
    return True


@njit(cache=True)
def _solve_one(G, c, lo, hi, n, x0, xout, max_iter, tol):
    """One problem (rows lo:hi). Writes x to xout; returns (status, z, iterations)."""
    m = n + 1
    nr = hi - lo
    if nr == 0:
        for j in range(n):
            xout[j] = x0[j]
        return EMPTY, -np.inf, 0
    y = np.empty(m)
    for j in range(n):
        y[j] = x0[j]
    # feasible start: z = max_r (G_r x0 - c_r)
    y[n] = _max_row(G, c, lo, hi, n, x0)
    rnorm = np.empty(nr)
    cscale = 0.0
    for i in range(nr):
        r = lo + i
        s = 1.0
        for j in range(n):
            s += G[r, j] * G[r, j]
        rnorm[i] = np.sqrt(s)
        if abs(c[r]) > cscale:
            cscale = abs(c[r])
    W = np.empty(m, np.int64)
    inw = np.zeros(nr, np.bool_)
    k = 0
    Q = np.empty((m, m))
    Rt = np.empty((m, m))
    d = np.empty(m)
    lam = np.empty(m)
    status = UNCERTIFIED
    it = 0
    while it < max_iter:
        it += 1
        if not _qr_basis(G, W, k, n, Q, Rt):
            status = UNCERTIFIED
            break
        # d = -(I - Q Q^T) e_z
        for a in range(m):
            d[a] = 0.0
        d[n] = -1.0
        for i in range(k):
            s = -Q[n, i]                    # Q[:, i] . d with d = -e_z
            for a in range(m):
                d[a] -= s * Q[a, i]
        dn = 0.0
        for a in range(m):
            dn += d[a] * d[a]
        dn = np.sqrt(dn)
        if k < m and dn > 1e-10:
            # ratio test over the rows outside W (Bland: smallest index on ties)
            best = -1
            tbest = np.inf
            for i in range(nr):
                if inw[i]:
                    continue
                r = lo + i
                ad = _row_dot(G, r, n, d)
                if ad > 1e-11 * rnorm[i] * dn:
                    sl = c[r] - _row_dot(G, r, n, y)
                    if sl < 0.0:
                        sl = 0.0
                    t = sl / ad
                    if t < tbest * (1.0 - 1e-12) - 1e-300:
                        tbest = t
                        best = i
            if best < 0:
                status = UNBOUNDED
                break
            for a in range(m):
                y[a] += tbest * d[a]
            W[k] = lo + best
            inw[best] = True
            k += 1
            continue
        # e_z in the row space of W: multipliers Rt lam = -Q^T e_z (back substitution)
        for i in range(k - 1, -1, -1):
            s = -Q[n, i]
            for j in range(i + 1, k):
                s -= Rt[i, j] * lam[j]
            lam[i] = s / Rt[i, i]
        # leaving row: the most negative multiplier; after nr + m iterations (possible
        # cycling through degenerate steps) Bland's rule, the smallest row index
        jmin = -1
        lmin = -tol
        bland = it > nr + m
        for i in range(k):
            if lam[i] < -tol:
                if bland:
                    if jmin < 0 or W[i] < W[jmin]:
                        jmin = i
                elif lam[i] < lmin:
                    lmin = lam[i]
                    jmin = i
        if jmin < 0:
            status = OPTIMAL
            break
        inw[W[jmin] - lo] = False
        for i in range(jmin, k - 1):
            W[i] = W[i + 1]
        k -= 1
    for j in range(n):
        xout[j] = y[j]
    # the value at x, recomputed, and the certificate
    z = _max_row(G, c, lo, hi, n, y)
    if status != OPTIMAL:
        return status, z, it
    lsum = 0.0
    for i in range(k):
        if lam[i] < 0.0:
            lam[i] = 0.0
        lsum += lam[i]
    if not abs(lsum - 1.0) <= 1e-9:
        return UNCERTIFIED, z, it
    gscale = 0.0
    comp = z
    for i in range(k):
        r = W[i]
        gscale += lam[i] * rnorm[r - lo]
        v = -c[r]
        for j in range(n):
            v += G[r, j] * y[j]
        comp -= lam[i] * v
    for j in range(n):
        s = 0.0
        for i in range(k):
            s += lam[i] * G[W[i], j]
        if abs(s) > tol * gscale:
            return UNCERTIFIED, z, it
    vscale = max(1.0, abs(z), cscale)
    if not (comp <= tol * vscale):
        return UNCERTIFIED, z, it
    return OPTIMAL, z, it


@njit(cache=True)
def _solve_all(G, c, ptr, x0, max_iter_factor, tol):
    P = len(ptr) - 1
    n = G.shape[1]
    X = np.empty((P, n))
    z = np.empty(P)
    st = np.empty(P, np.int64)
    iters = np.empty(P, np.int64)
    for p in range(P):
        lo, hi = ptr[p], ptr[p + 1]
        mi = max_iter_factor * (hi - lo + n + 1) + 10
        s, zz, it = _solve_one(G, c, lo, hi, n, x0[p], X[p], mi, tol)
        st[p] = s
        z[p] = zz
        iters[p] = it
    return X, z, st, iters


def minmax_lp(G, c, ptr, x0=None, *, tol: float = 1e-9, max_iter_factor: int = 20):
    """Solve ``min_x max_r (G_r x - c_r)`` for every problem ``p`` (rows ``ptr[p]:ptr[p+1]``).

    Parameters
    ----------
    G : array (R, n)
        Row coefficients, ``1 <= n <= MAX_VARS``.
    c : array (R,)
    ptr : int array (P + 1,)
        Row ranges of the problems (non-decreasing, ``ptr[0] = 0``, ``ptr[-1] = R``).
    x0 : array (P, n), optional
        Starting points (default 0). Only the path depends on them.
    tol : float
        Relative tolerance of the optimality certificate (multipliers, stationarity, gap).
    max_iter_factor : int
        Iteration cap per problem: ``max_iter_factor * (rows + n + 1) + 10``.

    Returns
    -------
    x : ndarray (P, n)
        Certified minimisers for ``status == OPTIMAL`` (the last iterate otherwise).
    z : ndarray (P,)
        ``max_r (G_r x - c_r)`` at the returned ``x`` (``-inf`` for empty problems).
    status : ndarray of int (P,)
        ``OPTIMAL``, ``UNBOUNDED``, ``UNCERTIFIED`` or ``EMPTY`` (see the module docstring).
    iterations : ndarray of int (P,)

    Raises
    ------
    InputError
        Bad shapes, non-finite values or a bad ``ptr``.

    Examples
    --------
    ``min_x max(x - 1, -x - 1, 2x - 4)`` (x = 0, value -1) and ``min_x max(x, 2 - x)``
    (x = 1, value 1):

    >>> import numpy as np
    >>> G = np.array([[1.], [-1.], [2.], [1.], [-1.]]); c = np.array([1., 1., 4., 0., -2.])
    >>> x, z, status, _ = minmax_lp(G, c, np.array([0, 3, 5]))
    >>> z.round(12).tolist(), status.tolist(), round(float(x[1, 0]), 12)
    ([-1.0, 1.0], [0, 0], 1.0)
    """
    G = np.ascontiguousarray(G, dtype=np.float64)
    c = np.ascontiguousarray(c, dtype=np.float64).ravel()
    ptr = np.ascontiguousarray(ptr, dtype=np.int64).ravel()
    if G.ndim != 2 or not 1 <= G.shape[1] <= MAX_VARS:
        raise InputError(f"G must have shape (R, n) with 1 <= n <= {MAX_VARS}, got {G.shape}")
    R, n = G.shape
    if c.shape != (R,):
        raise InputError(f"c must have shape ({R},), got {c.shape}")
    if len(ptr) < 1 or ptr[0] != 0 or ptr[-1] != R or np.any(np.diff(ptr) < 0):
        raise InputError(f"ptr must be non-decreasing from 0 to {R}, got {ptr[:5].tolist()}...")
    if not (np.all(np.isfinite(G)) and np.all(np.isfinite(c))):
        raise InputError("G and c must be finite")
    P = len(ptr) - 1
    if x0 is None:
        x0 = np.zeros((P, n))
    else:
        x0 = np.ascontiguousarray(x0, dtype=np.float64)
        if x0.shape != (P, n) or not np.all(np.isfinite(x0)):
            raise InputError(f"x0 must be a finite array of shape ({P}, {n}), got {x0.shape}")
    return _solve_all(G, c, ptr, x0, int(max_iter_factor), float(tol))
