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
and runs Clarabel's interior point from scratch (it has no warm start). The slacks are
eliminated: with ``alpha, beta >= 0``, "``v <= s_i``, ``s_i >= 0``, ``s_i <= alpha + beta_i``" has a
solution ``s_i`` exactly when ``v <= alpha + beta_i``, so every cone and row takes
``alpha + beta_i`` in place of ``s_i`` (variables ``(w, beta, alpha)``; the same optimum). The engine knows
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

from fitmatch.engines.lp import AliveData, LPSolution, clarabel_settings, clarabel_solved, csr_row_entries
from fitmatch.engines.working_set import BlockWorkingSet
from fitmatch.errors import InputError, SolverError

__all__ = ["KSlackSOCP", "BACKEND"]

#: Backend name reported in the solutions.
BACKEND = "clarabel-socp"


def _field(obj, name):
    return obj[name] if isinstance(obj, dict) else getattr(obj, name)


class KSlackSOCP(AliveData, BlockWorkingSet):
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
    working_set : bool
        With ``blocks``: the block working set of :class:`fitmatch.engines.working_set.BlockWorkingSet`
        (exact: the same optimum), its completions by :meth:`complete_blocks` (an SOCP per
        batch of blocks) after the problem's ``block_guess`` (attribute, optional).
    seed : int
        Seed of the first working set.
    blocks : (var_block, data_block), optional
        Local variable blocks (e.g. SfM points), as for :class:`fitmatch.engines.lp.KSlackLP`.

    Raises
    ------
    InputError
        Inconsistent shapes, non-finite data, a datum without any cone or row, bad k.
    """

    def __init__(self, cones, n_data: int, k: int, rows=None, lb=None, ub=None, threads: int = 1,
                 solver_options: dict | None = None, working_set: bool = False, seed: int = 0, blocks=None):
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
        self.k = self.check_k(k)
        self.lb = np.full(d, -np.inf) if lb is None else np.asarray(lb, float).copy()
        self.ub = np.full(d, np.inf) if ub is None else np.asarray(ub, float).copy()
        if self.lb.shape != (d,) or self.ub.shape != (d,) or np.any(self.lb > self.ub):
            raise InputError(f"lb and ub must have shape ({d},) with lb <= ub")
        self.threads = int(threads)
        self.solver_options = dict(solver_options or {})
        self.alive = np.ones(n_data, dtype=bool)
        self.n_solves = 0
        self.seed = int(seed)
        self.ws_tol = 1e-9
        self._last_w = None
        self._init_block_working_set()
        # the completions are interior-point solutions already: no separate central pass
        self.ws_final_central = False
        self.working_set = False
        if blocks is not None:
            self.set_blocks(*blocks)
            self.working_set = bool(working_set)
        elif working_set:
            raise InputError("working_set=True needs local variable blocks (blocks=...)")

    def set_k(self, k: int) -> None:
        self.k = self.check_k(k)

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

    # ------------------------------------------------------------------ build and solve
    def coefficient_structure(self) -> tuple[np.ndarray, np.ndarray]:
        """``(datum, column)`` of every stored coefficient of the cones and rows (block check)."""
        fo = np.repeat(self.cone_owner, np.diff(self.start))
        return (np.concatenate([np.repeat(fo, np.diff(self.F.indptr)), np.repeat(self.cone_owner, np.diff(self.H.indptr)),
                                np.repeat(self.row_owner, np.diff(self.A.indptr))]),
                np.concatenate([self.F.indices, self.H.indices, self.A.indices]).astype(np.int64))

    def _assemble(self, keep, colmap, slack, g, kc, b, nv, pre=()):
        """``(G csc, h, n_nonneg, cone dims)`` for Clarabel (``G x + z = h``) of the cones and rows
        of the data ``keep`` (bool, (n_data,)): variable ``c`` of w is column ``colmap[c]`` (-1:
        constant, already folded into ``g``, ``kc``, ``b``); datum i's slack is the sum of the
        columns ``slack[j][i]``; ``pre``: extra nonnegative rows ``(I, J, V, h)`` first."""
        I, J, V, hv = [], [], [], []
        m = 0
        for (pi, pj, pv, ph) in pre:
            I.append(m + pi)
            J.append(pj)
            V.append(pv)
            hv.append(ph)
            m += len(ph)
        # linear rows: A w - slack <= b
        rsel = np.flatnonzero(keep[self.row_owner])
        R = len(rsel)
        if R:
            re, ce, ve = csr_row_entries(self.A, rsel)
            ok = colmap[ce] >= 0
            I.append(m + re[ok])
            J.append(colmap[ce[ok]])
            V.append(ve[ok])
            for col in slack:
                I.append(m + np.arange(R))
                J.append(col[self.row_owner[rsel]])
                V.append(-np.ones(R))
            hv.append(b[rsel])
            m += R
        n_nonneg = m
        # cones
        csel = np.flatnonzero(keep[self.cone_owner])
        p = self.start[csel + 1] - self.start[csel]
        dims = p + (2 if self.power == 2 else 1)
        off = m + np.r_[0, np.cumsum(dims)[:-1]].astype(np.int64)
        within = np.arange(p.sum()) - np.repeat(np.r_[0, np.cumsum(p)[:-1]], p)
        frows = np.repeat(self.start[csel], p) + within
        frow_at = np.repeat(off + 1, p) + within
        he, hc, hval = csr_row_entries(self.H, csel)
        fe, fc, fval = csr_row_entries(self.F, frows)
        zs = 2.0 if self.power == 2 else 1.0
        if self.power == 1:
            t_rows, t_consts = [off], [kc[csel]]
        else:
            t_rows, t_consts = [off, off + 1 + p], [kc[csel] + 1.0, kc[csel] - 1.0]
        hcone = np.zeros(int(dims.sum()))
        okh = colmap[hc] >= 0
        for tr, tc in zip(t_rows, t_consts):
            I.append(tr[he[okh]])
            J.append(colmap[hc[okh]])
            V.append(-hval[okh])
            for col in slack:
                I.append(tr)
                J.append(col[self.cone_owner[csel]])
                V.append(-np.ones(len(csel)))
            hcone[tr - m] = tc
        okf = colmap[fc] >= 0
        I.append(frow_at[fe[okf]])
        J.append(colmap[fc[okf]])
        V.append(-zs * fval[okf])
        hcone[frow_at - m] = zs * g[frows]
        hv.append(hcone)
        mt = m + int(dims.sum())
        G = sp.csc_matrix((np.concatenate(V), (np.concatenate(I), np.concatenate(J))), shape=(mt, nv))
        G.sum_duplicates()
        G.sort_indices()
        return G, np.concatenate(hv), n_nonneg, dims

    def _clarabel(self, G, hvec, n_nonneg, dims, cost, what):
        import clarabel

        cones = ([clarabel.NonnegativeConeT(n_nonneg)] if n_nonneg else []) + \
            [clarabel.SecondOrderConeT(int(q)) for q in dims]
        settings = clarabel_settings(self.threads, self.solver_options)
        nv = G.shape[1]
        solver = clarabel.DefaultSolver(sp.csc_matrix((nv, nv)), np.asarray(cost, float), G, hvec, cones, settings)
        t1 = time.perf_counter()
        sol = solver.solve()
        seconds = time.perf_counter() - t1
        if not clarabel_solved(sol.status):
            raise SolverError(f"Clarabel did not solve the {what}: status {str(sol.status)!r}")
        return np.asarray(sol.x), float(sol.obj_val), int(sol.iterations), seconds

    def _solve_on(self, data: np.ndarray, backend: str = BACKEND):
        """(10) with cones over ``data``; returns ``(w, alpha, objective, seconds, setup seconds,
        iterations, warm=False)``. Variables of w in no cone or row of ``data`` are left out (0)."""
        t0 = time.perf_counter()
        data = np.asarray(data, dtype=np.int64)
        n, d = len(data), self.n_vars
        keep = np.zeros(self.n_data, dtype=bool)
        keep[data] = True
        used = np.zeros(d, dtype=bool)
        fo = np.repeat(self.cone_owner, np.diff(self.start))
        for M, own in ((self.F, fo), (self.H, self.cone_owner), (self.A, self.row_owner)):
            used[M.indices[np.repeat(keep[own], np.diff(M.indptr))]] = True
        used |= np.isfinite(self.lb) | np.isfinite(self.ub)
        colmap = np.full(d, -1, dtype=np.int64)
        colmap[used] = np.arange(int(used.sum()))
        nu = int(used.sum())
        pos = np.full(self.n_data, -1, dtype=np.int64)
        pos[data] = np.arange(n)
        beta, acol = nu + pos, nu + n
        pre = [(np.arange(n + 1), nu + np.arange(n + 1), -np.ones(n + 1), np.zeros(n + 1))]   # beta, alpha >= 0
        for bound, sign in ((self.lb, -1.0), (self.ub, 1.0)):
            fin = np.flatnonzero(np.isfinite(bound))
            if len(fin):
                pre.append((np.arange(len(fin)), colmap[fin], np.full(len(fin), sign), sign * bound[fin]))
        G, hvec, n_nonneg, dims = self._assemble(keep, colmap, [beta, np.full(self.n_data, acol)], self.g, self.kc,
                                                 self.b, nu + n + 1, pre)
        cost = np.r_[np.zeros(nu), np.ones(n), float(self.k)]
        update = time.perf_counter() - t0
        x, obj, iters, seconds = self._clarabel(G, hvec, n_nonneg, dims, cost,
                                                f"K-slack SOCP (n_data={n}, k={self.k})")
        w = np.zeros(d)
        w[used] = x[:nu]
        return w, float(x[acol]), obj, seconds, update, iters, False

    def complete_blocks(self, w: np.ndarray, blocks: np.ndarray, data: np.ndarray) -> np.ndarray:
        """Values of the variables of ``blocks`` minimising, per block, the largest violation
        (cone or row) of its ``data``, the other variables fixed: one block-diagonal SOCP
        ``min sum_p z_p`` with ``z`` free (Clarabel). Returns a copy of ``w`` with them set."""
        w = np.array(w, dtype=np.float64)
        blocks = np.unique(np.asarray(blocks, dtype=np.int64))
        blocks = blocks[blocks >= 0]
        data = np.asarray(data, dtype=np.int64)
        db = self._db[data]
        inb = np.zeros(self.n_blocks, dtype=bool)
        inb[blocks] = True
        data = data[(db >= 0) & inb[np.maximum(db, 0)]]
        if len(data) == 0:
            return w
        blocks = np.unique(self._db[data])
        var = self._block_vars(blocks)
        colmap = np.full(self.n_vars, -1, dtype=np.int64)
        colmap[var] = np.arange(len(var))
        w0 = w.copy()
        w0[var] = 0.0
        keep = np.zeros(self.n_data, dtype=bool)
        keep[data] = True
        zcol = np.full(self.n_data, -1, dtype=np.int64)
        zcol[data] = len(var) + np.searchsorted(blocks, self._db[data])
        pre = []
        for bound, sign in ((self.lb, -1.0), (self.ub, 1.0)):
            fin = var[np.isfinite(bound[var])]
            if len(fin):
                pre.append((np.arange(len(fin)), colmap[fin], np.full(len(fin), sign), sign * bound[fin]))
        G, hvec, n_nonneg, dims = self._assemble(keep, colmap, [zcol], self.F @ w0 + self.g, self.kc + self.H @ w0,
                                                 self.b - self.A @ w0, len(var) + len(blocks), pre)
        cost = np.r_[np.zeros(len(var)), np.ones(len(blocks))]
        x = self._clarabel(G, hvec, n_nonneg, dims, cost, "block completion SOCP")[0]
        w[var] = x[:len(var)]
        return w

    def solve(self) -> LPSolution:
        """Solve (10) with its cones over the alive data (Clarabel, cold; exactly, also with the
        block working set).

        Raises
        ------
        SolverError
            Clarabel reports anything but solved (or almost solved).
        """
        if self.n_alive == 0:
            raise InputError("no data left to solve the K-slack SOCP on")
        data = np.flatnonzero(self.alive)
        if self.working_set:
            w, alpha, obj, seconds, update, iters, _, n_inner, n_active, n_start = self._solve_blocks(data, BACKEND)
        else:
            w, alpha, obj, seconds, update, iters, _ = self._solve_on(data)
            n_inner, n_active, n_start = 1, len(data), len(data)
        self.n_solves += 1
        return LPSolution(data=data, slack=self.tight_slacks(w, data), w=w, alpha=alpha, objective=obj, k=self.k,
                          backend=BACKEND, warm=False, seconds=seconds, update_seconds=update, iterations=iters,
                          n_inner=n_inner, n_active=n_active, n_start=n_start)
