"""The K-slack problem (10) with second-order cone rows, solved by Clarabel.

For data ``i = 0..N-1`` described by cones ``c`` (``owner[c] = i``) and, optionally, linear
rows ``r`` (``owner[r] = i``), the engine solves::

    minimise    K * alpha + sum_i beta_i
    subject to  ||F_c w + g_c||_2 ** q <= h_c . w + k_c + s_owner[c]     (every cone c)
                A[r] @ w - s[owner[r]] <= b[r]                            (every linear row r)
                s_i - alpha - beta_i <= 0,   s, beta, alpha >= 0,   lb <= w <= ub

over the data still alive: eq. (10) of Yu et al. with cone constraints in (10b) and, as in
:mod:`fitmatch.engines.lp`, ``alpha >= 0`` (the same optimum). ``q = 1`` is a second-order
cone ``(h_c . w + k_c + s, F_c w + g_c)``; ``q = 2`` (a squared residual, the paper's
section-4 reformulation of Nguyen and Welsch's least-squares problem) is a rotated cone,
written for Clarabel as the second-order cone ``||(2 (F_c w + g_c), t - 1)|| <= t + 1`` with
``t = h_c . w + k_c + s`` (equivalent to ``||F_c w + g_c||^2 <= t``).

Every solve builds the conic program ``G x + z = h, z in K`` directly from the sparse arrays
and runs Clarabel's interior point from scratch (it has no warm start). The engine knows
nothing of what the cones mean. Slacks are reported tight, as by the LP engine:
``s_i = max(0, its largest cone or row violation)`` at the returned ``w``.

Examples
--------
Squared line residuals (one rotated cone per datum); with K = N the optimum is the least-squares
residual sum, with K = 1 the squared minimax (Chebyshev) error:

>>> import numpy as np, scipy.sparse as sp
>>> x = np.array([0., 1., 2., 3.]); y = np.array([0., 1., 2., 9.])
>>> cones = dict(F=sp.csr_matrix(np.c_[x, np.ones(4)]), g=-y, start=np.arange(5),
...              h=sp.csr_matrix((4, 2)), k=np.zeros(4), owner=np.arange(4), power=2)
>>> rss = np.linalg.lstsq(np.c_[x, np.ones(4)], y, rcond=None)[1][0]
>>> bool(np.isclose(KSlackSOCP(cones, 4, k=4).solve().objective, rss, rtol=1e-6))
True
>>> round(KSlackSOCP(cones, 4, k=1).solve().objective, 6)
4.0
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from fitmatch.engines.lp import LPSolution, clarabel_settings, clarabel_solved, csr_row_entries
from fitmatch.errors import InputError, SolverError

__all__ = ["KSlackSOCP", "BACKEND"]

#: Backend name reported in the solutions.
BACKEND = "clarabel-socp"


def _field(obj, name):
    return obj[name] if isinstance(obj, dict) else getattr(obj, name)


class KSlackSOCP:
    """Problem (10) with cone rows over a set of data, with removal (cold re-solves).

    Parameters
    ----------
    cones : ConeRows or dict
        Anything with ``F`` (sparse (P, d)), ``g`` (P,), ``start`` (C+1,), ``h`` (sparse (C, d)),
        ``k`` (C,), ``owner`` (C,) and ``power`` (1 or 2): see
        :class:`fitmatch.problems.base.ConeRows`.
    n_data : int
    k : int
        K of (10), >= 1.
    rows : ResidualRows or dict, optional
        Linear rows ``A w - s[owner] <= b`` (``A``, ``b``, ``owner``), e.g. a depth range.
    lb, ub : ndarray, shape (d,), optional
        Bounds on ``w``.
    threads : int
    solver_options : dict, optional
        Clarabel settings (attribute name -> value).

    Raises
    ------
    InputError
        Inconsistent shapes, non-finite data, a datum without any cone or row, bad k.
    """

    def __init__(self, cones, n_data: int, k: int, rows=None, lb=None, ub=None, threads: int = 1,
                 solver_options: dict | None = None):
        F = sp.csr_matrix(_field(cones, "F"), dtype=np.float64)
        g = np.asarray(_field(cones, "g"), dtype=np.float64).ravel()
        start = np.asarray(_field(cones, "start"), dtype=np.int64).ravel()
        H = sp.csr_matrix(_field(cones, "h"), dtype=np.float64)
        kc = np.asarray(_field(cones, "k"), dtype=np.float64).ravel()
        cown = np.asarray(_field(cones, "owner"), dtype=np.int64).ravel()
        power = int(_field(cones, "power"))
        C = len(cown)
        d = F.shape[1]
        if (start.shape != (C + 1,) or g.shape[0] != F.shape[0] or (C and start[-1] != F.shape[0])
                or H.shape != (C, d) or kc.shape != (C,) or np.any(np.diff(start) < 1)):
            raise InputError("cones: inconsistent F, g, start, h, k, owner")
        if power not in (1, 2):
            raise InputError(f"cones: power must be 1 or 2, got {power!r}")
        if n_data < 1:
            raise InputError(f"n_data must be >= 1, got {n_data}")
        if C and (cown.min() < 0 or cown.max() >= n_data):
            raise InputError(f"cone owners must lie in 0..{n_data - 1}")
        for name, arr in (("F", F.data), ("g", g), ("h", H.data), ("k", kc)):
            if not np.all(np.isfinite(arr)):
                raise InputError(f"cones: {name} must be finite")
        if rows is not None:
            A = sp.csr_matrix(_field(rows, "A"), dtype=np.float64)
            b = np.asarray(_field(rows, "b"), dtype=np.float64).ravel()
            rown = np.asarray(_field(rows, "owner"), dtype=np.int64).ravel()
            if A.shape[1] != d or b.shape[0] != A.shape[0] or rown.shape[0] != A.shape[0]:
                raise InputError(f"rows: A {A.shape}, b {b.shape}, owner {rown.shape} do not match d = {d}")
            if len(rown) and (rown.min() < 0 or rown.max() >= n_data):
                raise InputError(f"row owners must lie in 0..{n_data - 1}")
            if not (np.all(np.isfinite(A.data)) and np.all(np.isfinite(b))):
                raise InputError("rows: A and b must be finite")
        else:
            A, b, rown = sp.csr_matrix((0, d)), np.zeros(0), np.zeros(0, dtype=np.int64)
        has = np.bincount(cown, minlength=n_data) + np.bincount(rown, minlength=n_data)
        if np.any(has == 0):
            raise InputError(f"every datum needs a cone or a row; datum {int(np.argmin(has))} has none")
        self.F, self.g, self.start, self.H, self.kc, self.cone_owner, self.power = F, g, start, H, kc, cown, power
        self.A, self.b, self.row_owner = A, b, rown
        self.n_data, self.n_vars = int(n_data), int(d)
        self.k = self._check_k(k)
        self.lb = np.full(d, -np.inf) if lb is None else np.asarray(lb, float).copy()
        self.ub = np.full(d, np.inf) if ub is None else np.asarray(ub, float).copy()
        if self.lb.shape != (d,) or self.ub.shape != (d,) or np.any(self.lb > self.ub):
            raise InputError(f"lb and ub must have shape ({d},) with lb <= ub")
        self.threads = int(threads)
        self.solver_options = dict(solver_options or {})
        self.alive = np.ones(n_data, dtype=bool)
        self.block_guess = None     # accepted for the algorithms' sake; unused (no working set)
        self.n_solves = 0

    @staticmethod
    def _check_k(k) -> int:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or int(k) < 1:
            raise InputError(f"k must be an integer >= 1, got {k!r}")
        return int(k)

    def set_k(self, k: int) -> None:
        self.k = self._check_k(k)

    @property
    def n_alive(self) -> int:
        return int(self.alive.sum())

    def remove(self, data) -> None:
        """Remove data (original indices)."""
        data = np.unique(np.asarray(data, dtype=np.int64))
        if len(data) == 0:
            return
        if data.min() < 0 or data.max() >= self.n_data:
            raise InputError(f"data to remove must lie in 0..{self.n_data - 1}")
        if not np.all(self.alive[data]):
            raise InputError(f"datum {int(data[~self.alive[data]][0])} was already removed")
        self.alive[data] = False

    # ------------------------------------------------------------------ violations
    def cone_violations(self, w: np.ndarray) -> np.ndarray:
        """``||F_c w + g_c||^q - h_c . w - k_c`` of every cone (the slack each one needs)."""
        r = self.F @ w + self.g
        sq = np.add.reduceat(r * r, self.start[:-1]) if len(self.kc) else np.zeros(0)
        lhs = sq if self.power == 2 else np.sqrt(sq)
        return lhs - (self.H @ w) - self.kc

    def row_max(self, w: np.ndarray, data: np.ndarray) -> np.ndarray:
        """Largest violation (cone or linear row) per datum of ``data`` (negative: strictly inside)."""
        data = np.asarray(data, dtype=np.int64)
        v = np.full(self.n_data, -np.inf)
        if len(self.kc):
            np.maximum.at(v, self.cone_owner, self.cone_violations(w))
        if self.A.shape[0]:
            np.maximum.at(v, self.row_owner, self.A @ w - self.b)
        return v[data]

    def tight_slacks(self, w: np.ndarray, data: np.ndarray) -> np.ndarray:
        return np.maximum(self.row_max(w, data), 0.0)

    def reported_w(self, w: np.ndarray) -> np.ndarray:
        return np.array(w, dtype=np.float64)

    # ------------------------------------------------------------------ build and solve
    def conic_arrays(self, data: np.ndarray):
        """``(G csc, h, cone dims)`` of (10) over ``data`` for Clarabel (``G x + z = h``):
        a nonnegative block of ``n_nonneg`` rows, then one second-order cone per cone."""
        data = np.asarray(data, dtype=np.int64)
        n, d = len(data), self.n_vars
        pos = np.full(self.n_data, -1, dtype=np.int64)
        pos[data] = np.arange(n)
        nv = d + 2 * n + 1
        scol = d + pos                       # s column of each datum (valid where pos >= 0)
        I, J, V, hv = [], [], [], []
        # linear rows: A w - s <= b
        rsel = np.flatnonzero(pos[self.row_owner] >= 0)
        R = len(rsel)
        if R:
            re, ce, ve = csr_row_entries(self.A, rsel)
            I += [re, np.arange(R)]
            J += [ce, scol[self.row_owner[rsel]]]
            V += [ve, -np.ones(R)]
            hv.append(self.b[rsel])
        ln = np.arange(n)
        # link s - beta - alpha <= 0; -s <= 0; -beta <= 0; -alpha <= 0
        I += [R + ln, R + ln, R + ln, R + n + ln, R + 2 * n + ln, np.array([R + 3 * n])]
        J += [d + ln, d + n + ln, np.full(n, d + 2 * n), d + ln, d + n + ln, np.array([d + 2 * n])]
        V += [np.ones(n), -np.ones(n), -np.ones(n), -np.ones(n), -np.ones(n), -np.ones(1)]
        hv.append(np.zeros(3 * n + 1))
        m = R + 3 * n + 1
        for bound, sign in ((self.lb, -1.0), (self.ub, 1.0)):
            fin = np.flatnonzero(np.isfinite(bound))
            if len(fin):
                I.append(m + np.arange(len(fin)))
                J.append(fin)
                V.append(np.full(len(fin), sign))
                hv.append(sign * bound[fin])
                m += len(fin)
        n_nonneg = m
        # cones
        csel = np.flatnonzero(pos[self.cone_owner] >= 0)
        p = self.start[csel + 1] - self.start[csel]
        extra = 2 if self.power == 2 else 1
        dims = p + extra
        off = m + np.r_[0, np.cumsum(dims)[:-1]]
        sc = scol[self.cone_owner[csel]]
        he, hc, hval = csr_row_entries(self.H, csel)
        frows = np.repeat(self.start[csel], p) + (np.arange(p.sum()) - np.repeat(np.r_[0, np.cumsum(p)[:-1]], p))
        fe, fc, fval = csr_row_entries(self.F, frows)
        frow_off = np.repeat(off + 1, p) + (np.arange(p.sum()) - np.repeat(np.r_[0, np.cumsum(p)[:-1]], p))
        zs = 2.0 if self.power == 2 else 1.0
        t_rows = [off] if self.power == 1 else [off, off + 1 + p]
        t_consts = [self.kc[csel]] if self.power == 1 else [self.kc[csel] + 1.0, self.kc[csel] - 1.0]
        hcone = np.zeros(int(dims.sum()))
        for tr, tc in zip(t_rows, t_consts):
            I += [tr[he], tr]
            J += [hc, sc]
            V += [-hval, -np.ones(len(csel))]
            hcone[tr - m] = tc
        I.append(frow_off[fe])
        J.append(fc)
        V.append(-zs * fval)
        hcone[frow_off - m] = zs * self.g[frows]
        hv.append(hcone)
        mt = m + int(dims.sum())
        G = sp.csc_matrix((np.concatenate(V), (np.concatenate(I), np.concatenate(J))), shape=(mt, nv))
        G.sum_duplicates()
        G.sort_indices()
        return G, np.concatenate(hv), n_nonneg, dims

    def solve(self) -> LPSolution:
        """Solve (10) with its cones over the alive data (Clarabel, cold).

        Raises
        ------
        SolverError
            Clarabel reports anything but solved (or almost solved).
        """
        import clarabel

        if self.n_alive == 0:
            raise InputError("no data left to solve the K-slack SOCP on")
        t0 = time.perf_counter()
        data = np.flatnonzero(self.alive)
        n, d = len(data), self.n_vars
        G, hvec, n_nonneg, dims = self.conic_arrays(data)
        cost = np.r_[np.zeros(d + n), np.ones(n), float(self.k)]
        cones = [clarabel.NonnegativeConeT(n_nonneg)] + [clarabel.SecondOrderConeT(int(q)) for q in dims]
        settings = clarabel_settings(self.threads, self.solver_options)
        solver = clarabel.DefaultSolver(sp.csc_matrix((G.shape[1], G.shape[1])), cost, G, hvec, cones, settings)
        update = time.perf_counter() - t0
        t1 = time.perf_counter()
        sol = solver.solve()
        seconds = time.perf_counter() - t1
        if not clarabel_solved(sol.status):
            raise SolverError(f"Clarabel did not solve the K-slack SOCP: status {str(sol.status)!r} "
                              f"(n_data={n}, k={self.k})")
        x = np.asarray(sol.x)
        w = x[:d].copy()
        self.n_solves += 1
        return LPSolution(data=data, slack=self.tight_slacks(w, data), w=w, alpha=float(x[d + 2 * n]),
                          objective=float(sol.obj_val), k=self.k, backend=BACKEND, warm=False,
                          seconds=seconds, update_seconds=update, iterations=int(sol.iterations),
                          n_inner=1, n_active=n, n_start=n)
