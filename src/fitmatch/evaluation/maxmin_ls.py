"""Reference solvers of the least-squares max-min (12) of Nguyen and Welsch.

``V(K) = max_pi min_w sum_i pi_i (x_i . w - y_i)^2`` over ``pi in [0, 1]^N, sum pi = K``.
Two routes that share no code with the K-slack SOCP (:mod:`fitmatch.engines.socp`), used to
check that its first round solves the same problem (section 4 of Yu et al.):

:func:`nguyen_welsch_sdp`
    The inner minimum is the Schur complement ``y'Py - y'PX (X'PX)^+ X'Py`` (``P = diag(pi)``),
    so ``V = max t`` subject to the linear matrix inequality
    ``sum_i pi_i [x_i; y_i][x_i; y_i]' - t e e' >= 0`` of size (d+1) x (d+1): an SDP in the N+1
    variables ``(pi, t)``, solved with Clarabel's PSD cone.
:func:`maxmin_concave`
    ``g(pi) = min_w sum pi_i f_i(w)^2`` is concave (a minimum of linear functions of pi) with
    gradient ``f_i(w*(pi))^2``: maximised directly over the capped simplex with scipy's SLSQP.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fitmatch.errors import SolverError

__all__ = ["nguyen_welsch_sdp", "maxmin_concave", "weighted_rss"]


def weighted_rss(X: np.ndarray, y: np.ndarray, pi: np.ndarray) -> tuple[float, np.ndarray]:
    """``min_w sum_i pi_i (x_i . w - y_i)^2`` and a minimiser (weighted least squares)."""
    r = np.sqrt(np.maximum(pi, 0.0))
    w = np.linalg.lstsq(X * r[:, None], y * r, rcond=None)[0]
    return float(np.sum(pi * (X @ w - y) ** 2)), w


def nguyen_welsch_sdp(X, y, k: float, threads: int = 1) -> tuple[float, np.ndarray]:
    """``(V, pi)`` of (12) by the SDP of Nguyen and Welsch (Clarabel, PSD triangle cone).

    Examples
    --------
    >>> import numpy as np
    >>> X = np.c_[np.arange(5.), np.ones(5)]; y = np.array([0., 1., 2., 3., 10.])
    >>> v, pi = nguyen_welsch_sdp(X, y, 5)          # K = N: the least-squares residual sum
    >>> bool(np.isclose(v, np.linalg.lstsq(X, y, rcond=None)[1][0], rtol=1e-6))
    True
    """
    import clarabel

    X = np.asarray(X, float)
    y = np.asarray(y, float)
    n, d = X.shape
    m = d + 1
    Z = np.c_[X, y]
    iu = [(i, j) for j in range(m) for i in range(j + 1)]     # Clarabel's upper-triangle order
    scale = np.array([1.0 if i == j else np.sqrt(2.0) for i, j in iu])
    ii = np.array([i for i, _ in iu])
    jj = np.array([j for _, j in iu])
    svec_M = (Z[:, ii] * Z[:, jj]) * scale                    # (n, m(m+1)/2): svec(z_i z_i')
    svec_E = np.zeros(len(iu))
    svec_E[iu.index((d, d))] = 1.0
    nv = n + 1
    # s = h - G x:  Zero: sum pi = k;  Nonneg: pi >= 0, 1 - pi >= 0;  PSD: svec(sum pi M_i - t E)
    G = sp.vstack([
        sp.csc_matrix(np.r_[np.ones(n), 0.0][None, :]),
        sp.hstack([-sp.eye(n), sp.csc_matrix((n, 1))]),
        sp.hstack([sp.eye(n), sp.csc_matrix((n, 1))]),
        sp.csc_matrix(-np.c_[svec_M.T, -svec_E]),
    ], format="csc")
    h = np.r_[float(k), np.zeros(n), np.ones(n), np.zeros(len(iu))]
    cones = [clarabel.ZeroConeT(1), clarabel.NonnegativeConeT(2 * n), clarabel.PSDTriangleConeT(m)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_threads = threads
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-9
    cost = np.r_[np.zeros(n), -1.0]
    sol = clarabel.DefaultSolver(sp.csc_matrix((nv, nv)), cost, G, h, cones, settings).solve()
    if str(sol.status) not in ("Solved", "AlmostSolved", "SolverStatus.Solved", "SolverStatus.AlmostSolved"):
        raise SolverError(f"Clarabel did not solve the Nguyen-Welsch SDP: {sol.status}")
    x = np.asarray(sol.x)
    return float(x[-1]), x[:n]


def maxmin_concave(X, y, k: float, pi0=None, maxiter: int = 500) -> tuple[float, np.ndarray]:
    """``(V, pi)`` of (12) by maximising the concave ``g(pi)`` with SLSQP (bounds [0, 1],
    ``sum pi = k``), from ``pi0`` (default uniform ``k / N``).

    Examples
    --------
    >>> import numpy as np
    >>> X = np.c_[np.arange(5.), np.ones(5)]; y = np.array([0., 1., 2., 3., 10.])
    >>> v, _ = maxmin_concave(X, y, 5)
    >>> bool(np.isclose(v, np.linalg.lstsq(X, y, rcond=None)[1][0], rtol=1e-6))
    True
    """
    from scipy.optimize import minimize

    X = np.asarray(X, float)
    y = np.asarray(y, float)
    n = len(y)
    pi0 = np.full(n, k / n) if pi0 is None else np.asarray(pi0, float)

    def fun(pi):
        v, w = weighted_rss(X, y, pi)
        return -v, -((X @ w - y) ** 2)

    res = minimize(fun, pi0, jac=True, method="SLSQP", bounds=[(0.0, 1.0)] * n,
                   constraints=[{"type": "eq", "fun": lambda p: np.sum(p) - k, "jac": lambda p: np.ones(n)}],
                   options={"maxiter": maxiter, "ftol": 1e-14})
    pi = np.clip(res.x, 0.0, 1.0)
    return weighted_rss(X, y, pi)[0], pi
