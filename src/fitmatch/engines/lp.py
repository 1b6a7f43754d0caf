"""The K-slack linear program (10), built sparse, with a live model for warm re-solves.

For data ``i = 0..N-1`` with linear rows ``A[r] @ w - s[owner[r]] <= b[r]`` the engine
solves::

    minimise    K * alpha + sum_i beta_i
    subject to  A[r] @ w - s[owner[r]] <= b[r]          (every residual row r)
                s_i - alpha - beta_i   <= 0              (every datum i)
                s >= 0, beta >= 0, alpha >= 0, lb <= w <= ub

over the data still *alive*. This is eq. (10) of Yu et al. with one change that does not
alter the optimum: ``alpha >= 0`` instead of free. For ``K <= N`` and ``s >= 0``,
``K alpha + sum (s_i - alpha)_+`` does not increase as a negative ``alpha`` grows to 0,
so some optimal ``alpha`` is >= 0; the bound removes the zero-cost ray of ``alpha`` that
``K = N`` would otherwise have and keeps the LP bounded when ``K`` exceeds the data left.

The engine knows nothing of what the rows mean. It keeps one HiGHS model alive: after
:meth:`KSlackLP.remove` it deletes the removed data's rows and columns
(``deleteRows``/``deleteCols``) and the next :meth:`KSlackLP.solve` starts from the kept
basis (dual simplex by default; ``solver_options={"warm_strategy": 4}`` for the primal
simplex, for which the previous optimum stays feasible after a deletion — measured no
better). With ``working_set=True`` each LP is solved on a growing subset of the data
(added with ``addCols``/``addRows``) until it is provably optimal for all of them.

Backends (``backend=``):

``"highs-simplex"``  HiGHS dual simplex, cold or warm from the kept basis.
``"highs-ipm"``      HiGHS interior point (no crossover) on the same live model.
``"clarabel"``       Clarabel interior point on the conic form ``Gx + z = h, z >= 0`` built
                     directly from the same sparse rows (cold every round).
``"auto"``           a choice per LP size: see :func:`choose_backend`.

Slacks are reported *tight*: ``s_i = max(0, max_r A[r] w - b[r])`` recomputed from the
returned ``w``. This is an optimal choice of ``s`` for that ``w`` and makes the potential
outlier set a function of ``w`` alone (the LP's own ``s`` may sit anywhere in
``[tight, alpha]`` for data outside the K largest).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fitmatch.errors import InputError, SolverError

BACKENDS = ("highs-simplex", "highs-ipm", "clarabel")

# "auto": simplex (with warm re-solves) below this many LP rows, interior point above.
# Chosen from benchmarks/kslack_warm_vs_cold.py (see docs/kslack.md).
AUTO_SIMPLEX_MAX_ROWS = 1_500


def choose_backend(n_rows: int) -> str:
    """The backend ``"auto"`` picks for a cold solve of an LP with ``n_rows`` residual rows.

    Measured (benchmarks/kslack_warm_vs_cold.py, docs/kslack.md): HiGHS simplex wins on
    small LPs, Clarabel's interior point on everything larger (5-8x faster than the
    simplex at 25 000 rows; the HiGHS IPM was slowest there).

    Examples
    --------
    >>> choose_backend(1000), choose_backend(100_000)
    ('highs-simplex', 'clarabel')
    """
    return "highs-simplex" if n_rows <= AUTO_SIMPLEX_MAX_ROWS else "clarabel"


@dataclass(frozen=True)
class LPSolution:
    """One solve of (10) on the data alive at that time.

    Attributes
    ----------
    data : ndarray of int64, shape (n,)
        Original indices of the data in this LP (ascending).
    slack : ndarray, shape (n,)
        Tight slacks ``max(0, max_r A[r] w - b[r])`` of those data.
    w : ndarray, shape (d,)
    alpha : float
    objective : float
        The solver's optimal value of ``K alpha + sum beta``.
    k : int
        The K of this LP.
    backend : str
    warm : bool
        True when the solve started from a kept basis.
    seconds : float
        Wall time of the solver call (model updates excluded; see ``update_seconds``).
    update_seconds : float
        Time spent deleting rows/columns (or rebuilding) before this solve.
    iterations : int
        Simplex or interior-point iterations (summed over working-set passes).
    n_inner : int
        LPs solved for this solve (1 without the working set).
    n_active : int
        Data in the last LP (the working set's size; all alive data without it).
    n_start : int
        Data in the first LP of this solve (the working set it started from).
    """

    data: np.ndarray
    slack: np.ndarray
    w: np.ndarray
    alpha: float
    objective: float
    k: int
    backend: str
    warm: bool
    seconds: float
    update_seconds: float
    iterations: int
    n_inner: int = 1
    n_active: int = 0
    n_start: int = 0

    @property
    def topk_objective(self) -> float:
        """Sum of the K largest tight slacks: the value of (10) at ``w``."""
        kk = min(self.k, len(self.slack))
        if kk == 0:
            return 0.0
        return float(np.sort(self.slack)[::-1][:kk].sum())


class KSlackLP:
    """Problem (10) over a set of data, with removal and warm re-solve.

    Parameters
    ----------
    A : sparse matrix, shape (R, d)
    b : ndarray, shape (R,)
    owner : ndarray of int, shape (R,)
        Datum (0..n_data-1) of each row; every datum needs at least one row.
    n_data : int
    k : int
        K of (10), >= 1. May exceed the data left (then (10) is the L1 problem).
    lb, ub : ndarray, shape (d,), optional
        Bounds on ``w`` (default free).
    backend : {"auto", "highs-simplex", "highs-ipm", "clarabel"}
    warm : bool
        Re-solve from the kept basis after removals (HiGHS backends). With False every
        solve rebuilds the model from scratch (a cold solve, for comparison).
    threads : int
        Solver threads (1 keeps runs reproducible on a shared machine).
    solver_options : dict, optional
        Extra HiGHS options (name -> value), e.g. ``{"time_limit": 10.0}``, or Clarabel
        settings attributes for the Clarabel backend. ``"warm_strategy"``: HiGHS
        ``simplex_strategy`` of warm re-solves (default 1, dual).
    working_set : bool
        Solve each LP on a working set of data, adding the data whose rows the current
        solution violates beyond ``alpha`` until there are none (exact: the final solution
        is optimal for all alive data). The working set carries over between rounds,
        trimmed to the ``ws_keep * K`` (attribute, default 1.2; at least max(4d, 200);
        None keeps all) data most active at the previous optimum (largest
        ``max_r A[r] w - b[r]``), or filled up to that size with the alive data the
        previous optimum violates most when removing O left fewer.
    seed : int
        Seed of the initial working set.
    blocks : (var_block, data_block), optional
        Local variable blocks (see :meth:`set_blocks`; e.g. SfM points). With
        ``working_set=True`` the working set is then a set of blocks: (10) is solved on W,
        the variables of the blocks outside W are completed with the others fixed (previous
        values, ``block_guess`` (attribute, optional callable ``(w, blocks, alive) -> w``),
        else the per-block min-max LP :meth:`complete_blocks`: the compiled kernel
        :func:`fitmatch.engines.small_lp.minmax_lp`, HiGHS for blocks it cannot certify,
        ``n_minmax`` / ``n_minmax_fallback`` count them), and W grows by the blocks
        that then exceed alpha until none does (exact). Attributes ``ws_init_fraction``
        (0.05: first W, seeded random blocks), ``ws_add_k`` / ``ws_add_blocks`` (a pass adds
        at most max(64, 0.3 K) violating blocks, the worst, and a quarter as many near ones),
        ``ws_drop`` ("auto": for K >= 1% of the data the first 3 passes drop W blocks strictly
        inactive at the optimum), later
        rounds start from the previous W. ``pass_log``: one dict per pass.

    Examples
    --------
    Three data on the line y = x (eps = 0.1) and one far off; K = 1:

    >>> import numpy as np, scipy.sparse as sp
    >>> x = np.array([0., 1., 2., 3.]); y = np.array([0., 1., 2., 9.])
    >>> X = np.c_[x, np.ones(4)]
    >>> A = sp.csr_matrix(np.r_[X, -X]); b = np.r_[y + .1, -y + .1]
    >>> lp = KSlackLP(A, b, np.r_[np.arange(4), np.arange(4)], 4, k=1)
    >>> sol = lp.solve()
    >>> round(sol.objective, 6) > 0
    True
    >>> lp.remove([int(np.argmax(sol.slack))])
    >>> round(lp.solve().objective, 9)
    0.0
    """

    def __init__(self, A, b, owner, n_data: int, k: int, lb=None, ub=None, backend: str = "auto",
                 warm: bool = True, threads: int = 1, solver_options: dict | None = None,
                 working_set: bool = False, seed: int = 0, blocks=None):
        A = sp.csr_matrix(A, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64).ravel()
        owner = np.asarray(owner).ravel()
        R, d = A.shape
        if b.shape[0] != R or owner.shape[0] != R:
            raise InputError(f"A has {R} rows but b has {b.shape[0]} and owner {owner.shape[0]}")
        if not np.all(np.isfinite(A.data)) or not np.all(np.isfinite(b)):
            raise InputError("A and b must be finite")
        if n_data < 1:
            raise InputError(f"n_data must be >= 1, got {n_data}")
        if R and (owner.min() < 0 or owner.max() >= n_data):
            raise InputError(f"owner must lie in 0..{n_data - 1}, got range {owner.min()}..{owner.max()}")
        counts = np.bincount(owner.astype(np.int64), minlength=n_data)
        if np.any(counts == 0):
            raise InputError(f"every datum needs a row; datum {int(np.argmin(counts))} has none")
        if backend != "auto" and backend not in BACKENDS:
            raise InputError(f"backend must be 'auto' or one of {BACKENDS}, got {backend!r}")
        self.k = self._check_k(k)
        order = np.argsort(owner, kind="stable")
        self._A = A[order]                      # rows grouped by datum, data ascending
        self._b = b[order]
        self._owner = owner[order].astype(np.int64)
        self._row_start = np.r_[0, np.cumsum(counts)].astype(np.int64)
        self._counts = counts.astype(np.int64)
        self.n_data = int(n_data)
        self.n_vars = int(d)
        self.lb = np.full(d, -np.inf) if lb is None else np.asarray(lb, float).copy()
        self.ub = np.full(d, np.inf) if ub is None else np.asarray(ub, float).copy()
        if self.lb.shape != (d,) or self.ub.shape != (d,) or np.any(self.lb > self.ub):
            raise InputError(f"lb and ub must have shape ({d},) with lb <= ub")
        self.backend = backend
        self.warm = bool(warm)
        self.threads = int(threads)
        self.solver_options = dict(solver_options or {})
        self.alive = np.ones(n_data, dtype=bool)
        self.working_set = bool(working_set)
        self.ws_tol = 1e-9
        self.seed = int(seed)
        self.ws_keep = 1.2        # working-set data kept into a later round, x K (None: all)
        self._active = None       # working set (original indices), when used
        self._last_w = None       # last working-set solution (ranks the kept data)
        self._h = None            # live HiGHS model
        self._model_data = None   # data in the live model
        self._has_basis = False
        self.n_solves = 0
        # block working set (problems with local variable blocks, see set_blocks)
        self.n_blocks = 0
        self.ws_init_fraction = 0.05  # first LP: this fraction of the blocks, seeded random
        self.ws_min_blocks = 32       # at least this many blocks in W
        self.ws_add_blocks = 64       # a pass adds at most max(ws_add_blocks, ws_add_k K) violating
        self.ws_add_k = 0.3           #   blocks (the worst), plus a quarter as many near-violators
        # drop strictly inactive W blocks in the first passes: True, False or "auto" (when
        # K >= ws_drop_min_k x data; measured on Dino: faster for K = 10%, 2-4x slower for
        # K = 1, whose large optimal face lets a trimmed W's solution wander off)
        self.ws_drop = "auto"
        self.ws_drop_min_k = 0.01
        self.ws_round_keep = 0.5      # without dropping: per-round trim (None: keep all of W)
        self.ws_round_min_frac = None  # ... keeping at least this fraction of the previous W
        self._last_alpha = None
        self.ws_drop_passes = 3
        self.ws_drop_tol = 1e-3
        self.ws_complete_backend = "minmax"  # compiled per-block min-max LP (HiGHS fallback)
        self.n_minmax = 0             # blocks completed by the compiled kernel
        self.n_minmax_fallback = 0    # blocks it could not certify (solved by HiGHS instead)
        self.ws_complete_chunk = 50   # blocks per completion LP
        self.ws_final_central = True  # reported w: central completion where the guess does not fit
        # ... only in reported_w (the model kept), not every round, except for blocks whose largest
        # row is within ws_defer_rtol of alpha. Off by default: not exact on Dino 2 1-slack (the
        # deferred blocks' values rank the near-violators added to W, so W and then a tie in
        # round 18's O differ; docs/sfm.md)
        self.ws_defer_central = False
        self.ws_defer_rtol = 1e-3
        self._pending_central = None
        self.n_deferred_central = 0   # blocks whose central completion was deferred (summed)
        self._wb = None               # blocks in W (bool, n_blocks)
        self._w_full = None           # last completed solution (every alive block has values)
        self.block_guess = None       # optional callable(w, blocks, alive) -> w (problem's guess)
        self.pass_log = []            # block working set: one dict per pass (sizes, seconds)
        if blocks is not None:
            self.set_blocks(*blocks)

    # ------------------------------------------------------------------ blocks
    def set_blocks(self, var_block, data_block) -> None:
        """Declare local variable blocks for the block working set.

        ``var_block[c]`` (shape (d,)) is the block of variable c, -1 for a global variable;
        ``data_block[i]`` (shape (N,)) the block of datum i, -1 for a datum that touches only
        global variables. Every row of datum i may involve only global variables and those of
        block ``data_block[i]`` (checked). With ``working_set=True`` the working set is then a
        set of blocks (see :meth:`solve`).
        """
        vb = np.asarray(var_block).ravel()
        db = np.asarray(data_block).ravel()
        if vb.shape != (self.n_vars,) or db.shape != (self.n_data,):
            raise InputError(f"blocks must be (var_block ({self.n_vars},), data_block ({self.n_data},)), "
                             f"got shapes {vb.shape} and {db.shape}")
        if not (np.issubdtype(vb.dtype, np.integer) and np.issubdtype(db.dtype, np.integer)):
            raise InputError(f"var_block and data_block must be integer arrays, got {vb.dtype} and {db.dtype}")
        vb = vb.astype(np.int64)
        db = db.astype(np.int64)
        if (len(vb) and vb.min() < -1) or (len(db) and db.min() < -1):
            raise InputError("var_block and data_block must be >= -1 (-1: global)")
        B = int(max(vb.max(initial=-1), db.max(initial=-1))) + 1
        rows_owner = np.repeat(self._owner, np.diff(self._A.indptr))
        colblk = vb[self._A.indices]
        bad = np.flatnonzero((colblk >= 0) & (colblk != db[rows_owner]))
        if len(bad):
            i = int(rows_owner[bad[0]])
            raise InputError(f"datum {i} (data_block {int(db[i])}) has a row on variable "
                             f"{int(self._A.indices[bad[0]])} of block {int(colblk[bad[0]])}")
        self._vb, self._db, self.n_blocks = vb, db, B
        loc = np.flatnonzero(vb >= 0)
        order = loc[np.argsort(vb[loc], kind="stable")]
        self._bvar = order                                   # variables grouped by block
        bcnt = np.bincount(vb[loc], minlength=B)
        self._bvar_start = np.r_[0, np.cumsum(bcnt)].astype(np.int64)
        self._var_pos = np.full(self.n_vars, -1, dtype=np.int64)  # position within its block
        self._var_pos[order] = np.arange(len(order)) - np.repeat(self._bvar_start[:-1], bcnt)
        self._wb = None
        self._w_full = None
        self._blk_free = None

    def _block_vars(self, blocks: np.ndarray) -> np.ndarray:
        blocks = np.asarray(blocks, dtype=np.int64)
        st = self._bvar_start[blocks]
        cnt = self._bvar_start[blocks + 1] - st
        rep = np.repeat(st - np.r_[0, np.cumsum(cnt)[:-1]], cnt)
        return self._bvar[rep + np.arange(cnt.sum(), dtype=np.int64)]

    def _block_max(self, g: np.ndarray, data: np.ndarray) -> np.ndarray:
        """Per block, the largest ``g`` of its data in ``data`` (-inf for blocks without any)."""
        gb = np.full(self.n_blocks, -np.inf)
        db = self._db[data]
        m = db >= 0
        np.maximum.at(gb, db[m], g[m])
        return gb

    def complete_blocks(self, w: np.ndarray, blocks: np.ndarray, data: np.ndarray):
        """Values of the variables of ``blocks`` minimising, per block, its largest positive row
        ``max(0, max_r A_r w - b_r)`` over its ``data`` (their rows), the other variables of
        ``w`` fixed. The blocks decouple, so this is one block-diagonal LP
        ``min sum_p z_p  s.t.  A_r w - z_block(r) <= b_r, z >= 0`` (backend
        ``ws_complete_backend``: "clarabel" or "highs"). Returns a copy of ``w`` with them set.
        Backend "minmax" (default): every block's ``min_x max_r`` LP by the compiled
        active-set kernel :func:`fitmatch.engines.small_lp.minmax_lp` (z free, a certified
        optimum, as "highs"); blocks it cannot certify (or with bounded variables) go to "highs"
        (counted in ``n_minmax_fallback``).
        """
        w = np.array(w, dtype=np.float64)
        blocks = np.unique(np.asarray(blocks, dtype=np.int64))
        data = np.asarray(data, dtype=np.int64)
        db = self._db[data]
        mask = np.zeros(self.n_blocks, dtype=bool)
        mask[blocks[blocks >= 0]] = True
        data = data[(db >= 0) & mask[np.maximum(db, 0)]]
        if len(data) == 0:
            return w
        if self.ws_complete_backend == "minmax":
            w, blocks = self._complete_minmax(w, blocks, data)
            if len(blocks) == 0:
                return w
            data = data[np.isin(self._db[data], blocks)]
            be, self.ws_complete_backend = self.ws_complete_backend, "highs"
            try:
                return self.complete_blocks(w, blocks, data)
            finally:
                self.ws_complete_backend = be
        ch = self.ws_complete_chunk
        if ch and len(blocks) > ch:
            # the blocks decouple: small LPs are much faster than one big one (the solvers'
            # iteration counts and per-iteration costs grow with the size, measured)
            db = self._db[data]
            order = np.argsort(db, kind="stable")
            data, db = data[order], db[order]
            for i in range(0, len(blocks), ch):
                lo, hi = np.searchsorted(db, [blocks[i], blocks[min(i + ch, len(blocks)) - 1]], side="left")[0], \
                    np.searchsorted(db, blocks[min(i + ch, len(blocks)) - 1], side="right")
                w = self._complete_once(w, blocks[i:i + ch], data[lo:hi])
            return w
        return self._complete_once(w, blocks, data)

    def _complete_minmax(self, w, blocks, data):
        """The compiled per-block min-max completion; returns (w, blocks left uncertified)."""
        from fitmatch.engines.small_lp import MAX_VARS, OPTIMAL, EMPTY, minmax_lp

        nbv = self._bvar_start[blocks + 1] - self._bvar_start[blocks]
        if self._blk_free is None:
            # blocks whose variables are all free (the kernel has no bounds)
            fin = ~(np.isneginf(self.lb[self._bvar]) & np.isposinf(self.ub[self._bvar]))
            self._blk_free = np.ones(self.n_blocks, dtype=bool)
            self._blk_free[self._vb[self._bvar[fin]]] = False
        ok_b = self._blk_free[blocks] & (nbv <= MAX_VARS) & (nbv > 0)
        if not np.any(ok_b):
            return w, blocks
        kb = blocks[ok_b]
        mask = np.zeros(self.n_blocks, dtype=bool)
        mask[kb] = True
        data = data[mask[self._db[data]]]
        data = data[np.argsort(self._db[data], kind="stable")]
        rows = self.rows_of(data)
        R = len(rows)
        n = int(nbv[ok_b].max())
        r_e, c_e, v_e = self._row_entries(rows)
        loc = self._vb[c_e] >= 0
        rhs = self._b[rows] - np.bincount(r_e[~loc], v_e[~loc] * w[c_e[~loc]], minlength=R)
        G = np.zeros((R, n))
        G[r_e[loc], self._var_pos[c_e[loc]]] = v_e[loc]     # (row, column) pairs are unique (CSR)
        rb = self._db[self._owner[rows]]
        ptr = np.r_[np.searchsorted(rb, kb, side="left"), R].astype(np.int64)
        # variable index of each (block, position); padding (-1) for smaller blocks
        cnt = nbv[ok_b]
        if np.all(cnt == n):
            vi = self._bvar[self._bvar_start[kb][:, None] + np.arange(n)]
        else:
            vi = np.full((len(kb), n), -1, dtype=np.int64)
            vi[np.repeat(np.arange(len(kb)), cnt), np.arange(cnt.sum()) - np.repeat(np.r_[0, np.cumsum(cnt)[:-1]], cnt)] = \
                self._block_vars(kb)
        x0 = np.where(vi >= 0, w[np.maximum(vi, 0)], 0.0)
        x, _, status, _ = minmax_lp(G, rhs, ptr, x0)
        good = (status == OPTIMAL) | (status == EMPTY)
        sel = good[:, None] & (vi >= 0)
        w[vi[sel]] = x[sel]
        self.n_minmax += int(good.sum())
        left = np.r_[blocks[~ok_b], kb[~good]]
        self.n_minmax_fallback += len(left)
        return w, np.sort(left)

    def _row_entries(self, rows: np.ndarray):
        """(local row position, column, value) of every stored entry of the grouped rows
        ``rows``, straight from the CSR arrays (no scipy fancy indexing)."""
        A = self._A
        st = A.indptr[rows].astype(np.int64)
        cnt = A.indptr[rows + 1].astype(np.int64) - st
        rep = np.repeat(st - np.r_[0, np.cumsum(cnt)[:-1]], cnt)
        e = rep + np.arange(cnt.sum(), dtype=np.int64)
        return np.repeat(np.arange(len(rows), dtype=np.int64), cnt), A.indices[e].astype(np.int64), A.data[e]

    def _complete_once(self, w, blocks, data):
        if len(data) == 0:
            return w
        rows = self.rows_of(data)
        R = len(rows)
        r_e, c_e, v_e = self._row_entries(rows)
        loc = self._vb[c_e] >= 0          # a row's local entries are its own block's variables
        rhs = self._b[rows] - np.bincount(r_e[~loc], v_e[~loc] * w[c_e[~loc]], minlength=R)
        cols, cpos = np.unique(c_e[loc], return_inverse=True)   # block variables in some row
        nl, nb = len(cols), len(blocks)
        zpos = np.searchsorted(blocks, self._db[self._owner[rows]])
        G = sp.csr_matrix((np.r_[v_e[loc], -np.ones(R)],
                           (np.r_[r_e[loc], np.arange(R)], np.r_[cpos.ravel(), nl + zpos])), shape=(R, nl + nb))
        cost = np.r_[np.zeros(nl), np.ones(nb)]
        lb = np.r_[self.lb[cols], np.zeros(nb)]
        ub = np.r_[self.ub[cols], np.full(nb, np.inf)]
        if self.ws_complete_backend == "highs":
            # z free: the deepest point of each block (min max_r), a vertex, strictly inside
            # where the block fits; z >= 0 only if some block's rows leave z unbounded below
            lb[nl:] = -np.inf
            x = self._highs_lp(G, rhs, cost, lb, ub)
            if x is None:
                lb[nl:] = 0.0
                x = self._highs_lp(G, rhs, cost, lb, ub)
            if x is None:
                raise SolverError("HiGHS did not solve the block completion LP")
        else:
            x = self._clarabel_solve(G, rhs, cost, lb, ub, "block completion LP")[0]
        w[cols] = x[:nl]
        return w

    def _highs_lp(self, G, rhs, cost, lb, ub):
        """min cost x s.t. G x <= rhs, lb <= x <= ub (HiGHS, default solver); None unless optimal."""
        import highspy

        h = self._new_highs()
        if "presolve" not in self.solver_options:
            # small block LPs: presolve costs more than it saves (Dino 2 1-slack, first 15 LPs:
            # completions 3.8 s -> 3.1 s)
            h.setOptionValue("presolve", "off")
        inf = highspy.kHighsInf
        Gc = sp.csc_matrix(G)
        Gc.sort_indices()
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = Gc.shape[1], Gc.shape[0]
        lp.col_cost_ = np.asarray(cost, float)
        lp.col_lower_ = np.where(np.isfinite(lb), lb, -inf)
        lp.col_upper_ = np.where(np.isfinite(ub), ub, inf)
        lp.row_lower_ = np.full(Gc.shape[0], -inf)
        lp.row_upper_ = np.asarray(rhs, float)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = Gc.indptr.astype(np.int32)
        lp.a_matrix_.index_ = Gc.indices.astype(np.int32)
        lp.a_matrix_.value_ = Gc.data
        h.passModel(lp)
        h.run()
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            return None
        return np.asarray(h.getSolution().col_value)

    def _solve_blocks(self, data: np.ndarray, backend: str):
        """Block working set: W is a set of blocks (all their alive data) plus the global data.

        (10) on W is a relaxation of (10) on all alive data. Its solution leaves the variables
        of blocks outside W unconstrained; they are *completed* with the global variables
        fixed (previous values when those already fit, else :meth:`complete_blocks`). When no
        datum outside W then has ``max_r A_r w - b_r > alpha``, its ``s_j <= alpha`` and
        ``beta_j = 0`` extend the solution at the same objective: optimal for all data.
        Otherwise the violating blocks (plus the most nearly violating) join W; repeat.
        """
        self._pending_central = None
        db = self._db[data]
        B = self.n_blocks
        blk_alive = np.zeros(B, dtype=bool)
        blk_alive[db[db >= 0]] = True
        cand = np.flatnonzero(blk_alive)
        kk = min(self.k, len(data))
        if self._wb is None or self._w_full is None:
            rng = np.random.default_rng(self.seed)
            m = min(len(cand), max(self.ws_min_blocks, int(np.ceil(self.ws_init_fraction * len(cand)))))
            wb = np.zeros(B, dtype=bool)
            wb[rng.choice(cand, m, replace=False)] = True
            have = np.zeros(B, dtype=bool)
            w_prev = np.zeros(self.n_vars)
        else:
            w_prev = self._w_full
            have = blk_alive.copy()
            # a later round: the previous W minus the removed data (the first passes drop
            # its blocks that are no longer active), at least ws_min_blocks blocks (the alive
            # blocks most active at the previous optimum)
            wb = self._wb & blk_alive
            nb = min(len(cand), self.ws_min_blocks)
            g = gb = None
            drop0 = self.ws_drop if self.ws_drop != "auto" else kk >= self.ws_drop_min_k * len(data)
            if not drop0 and self.ws_round_keep is not None and self._last_alpha is not None:
                # no dropping within passes (small K): trim once per round instead, to the W
                # blocks whose largest row was within ws_round_keep x alpha of alpha
                g = self.row_max(w_prev, data)
                gb = self._block_max(g, data)
                a0 = max(self._last_alpha, 0.0)
                prev = np.flatnonzero(wb)
                wb &= gb >= a0 * (1.0 - self.ws_round_keep) - self.ws_drop_tol * max(1.0, a0)
                nmin = int(np.ceil(self.ws_round_min_frac * len(prev))) if self.ws_round_min_frac else 0
                if wb.sum() < nmin:
                    # keep at least this fraction of the previous W: its blocks most active there
                    wb[prev[np.argsort(-gb[prev], kind="stable")[:nmin]]] = True
            if wb.sum() < nb:
                if gb is None:
                    g = self.row_max(w_prev, data)
                    gb = self._block_max(g, data)
                rest = cand[~wb[cand]]
                wb[rest[np.argsort(-gb[rest], kind="stable")[: nb - int(wb.sum())]]] = True
        glob = db < 0
        seconds = update = 0.0
        iters = n_inner = 0
        warm = None
        n_start = None
        while True:
            act = data[glob | ((db >= 0) & wb[np.maximum(db, 0)])]
            n_start = len(act) if n_start is None else n_start
            w, alpha, obj, sec, upd, it, wm = self._solve_on(act, backend)
            warm = wm if warm is None else warm
            seconds += sec
            update += upd
            iters += it
            n_inner += 1
            entry = {"n_data": int(len(act)), "n_blocks": int(wb.sum()), "seconds": sec, "setup": upd,
                     "iterations": it, "alpha": alpha}
            self.pass_log.append(entry)
            out = cand[~wb[cand]]
            if len(out) == 0:
                break
            t0 = time.perf_counter()
            ov = self._block_vars(out)
            w[ov] = w_prev[ov]
            rest = data[(db >= 0) & ~wb[np.maximum(db, 0)]]
            thr = max(alpha, 0.0) + self.ws_tol * max(1.0, alpha)
            g = self.row_max(w, rest)
            gb = self._block_max(g, rest)
            redo = out[(gb[out] > thr) | ~have[out]]
            entry["redo"] = int(len(redo))
            if len(redo) and self.block_guess is not None:
                # a cheap guess from the problem first; the LP only where it does not fit
                w = self.block_guess(w, redo, self.alive)
                sel = np.isin(self._db[rest], redo)
                g[sel] = self.row_max(w, rest[sel])
                gb = self._block_max(g, rest)
                have[redo] = True
                redo = redo[gb[redo] > thr]
            entry["redo_lp"] = int(len(redo))
            if len(redo):
                w = self.complete_blocks(w, redo, rest)
                sel = np.isin(self._db[rest], redo)
                g[sel] = self.row_max(w, rest[sel])
                gb = self._block_max(g, rest)
                have[redo] = True
            update += time.perf_counter() - t0
            w_prev = w.copy()     # every alive block has values now (W: this pass's LP)
            have = blk_alive.copy()
            viol = out[gb[out] > thr]
            entry["complete_seconds"] = time.perf_counter() - t0
            entry["violating_blocks"] = int(len(viol))
            if len(viol) == 0:
                break
            viol = viol[np.argsort(-gb[viol], kind="stable")]
            viol = viol[: max(self.ws_add_blocks, int(np.ceil(self.ws_add_k * kk)))]
            drop = self.ws_drop if self.ws_drop != "auto" else kk >= self.ws_drop_min_k * len(data)
            if drop and n_inner <= self.ws_drop_passes:
                # drop the W blocks whose data are all strictly inactive (max_r A_r w - b_r below
                # alpha by a margin): their rows do not bind near w, so (10) on the smaller W has
                # the same optimum; later passes only grow W (no cycling)
                inw = cand[wb[cand]]
                actd = data[(db >= 0) & wb[np.maximum(db, 0)]]
                gw = self._block_max(self.row_max(w, actd), actd)
                margin = self.ws_drop_tol * max(1.0, alpha)
                drop = inw[gw[inw] < alpha - margin]
                if len(drop):
                    wb[drop] = False
                    entry["dropped_blocks"] = int(len(drop))
            near = out[~np.isin(out, viol)]
            n_near = min(len(near), max(16, len(viol) // 4))
            if n_near:
                near = near[np.argsort(-gb[near], kind="stable")[:n_near]]
                viol = np.r_[viol, near]
            wb[viol] = True
        out = cand[~wb[cand]]
        if self.block_guess is not None and len(out):
            # the reported optimum: outside W prefer the problem's guess (SfM: least-squares
            # triangulation, the lowest reprojection RMS) wherever it raises no block's largest
            # row above max(0, its current value), which keeps the certificate above
            rest = data[(db >= 0) & ~wb[np.maximum(db, 0)]]
            wg = self.block_guess(w, out, self.alive)
            cur = self._block_max(self.row_max(w, rest), rest)
            new = self._block_max(self.row_max(wg, rest), rest)
            ok = new[out] <= np.maximum(cur[out], 0.0)
            if np.any(ok):
                v = self._block_vars(out[ok])
                w[v] = wg[v]
            if self.ws_final_central and not np.all(ok):
                pend = out[~ok]
                if self.ws_defer_central:
                    # now only the blocks whose largest row is near alpha (their data may join O
                    # through ties, which the central point changes); the others cannot: their
                    # slacks stay below alpha (1 - ws_defer_rtol) + ws_tol either way
                    near = cur[pend] >= max(alpha, 0.0) * (1.0 - self.ws_defer_rtol) - self.ws_tol
                    if np.any(near):
                        w = self._central_completion(w, pend[near], rest, alpha, cur)
                    if not np.all(near):
                        self._pending_central = (w.copy(), pend[~near], rest, float(alpha), cur)
                        self.n_deferred_central += int((~near).sum())
                else:
                    w = self._central_completion(w, pend, rest, alpha, cur)
        self._wb = wb
        self._last_alpha = float(alpha)
        self._w_full = w.copy()
        self._last_w = w.copy()
        n_active = int(len(act))
        return w, alpha, obj, seconds, update, iters, bool(warm), n_inner, n_active, int(n_start)

    def _central_completion(self, w, blocks, rest, alpha, cur):
        """Where the guess does not fit: a central completion (interior point, z >= 0) instead
        of the vertex of the min-max LP (which, on SfM, trades reprojection error for depth),
        kept per block only where it raises no block's largest row above max(0, current) (+ws_tol)."""
        w = np.array(w, dtype=np.float64)
        be, self.ws_complete_backend = self.ws_complete_backend, "clarabel"
        try:
            wc = self.complete_blocks(w, blocks, rest)
        finally:
            self.ws_complete_backend = be
        thr = max(alpha, 0.0) + self.ws_tol * max(1.0, alpha)
        new = self._block_max(self.row_max(wc, rest), rest)
        good = blocks[new[blocks] <= np.minimum(np.maximum(cur[blocks], 0.0) + self.ws_tol, thr)]
        if len(good):
            v = self._block_vars(good)
            w[v] = wc[v]
        return w

    def reported_w(self, w: np.ndarray) -> np.ndarray:
        """The solution to report for the last :meth:`solve` (whose ``w`` is passed back).

        With the block working set and ``ws_defer_central=True`` (default False), the central
        completion of the blocks outside W where the problem's guess does not fit and whose
        largest row is below ``alpha (1 - ws_defer_rtol)`` is only computed here, for the model
        a caller keeps, not in every round (their slacks cannot reach a tie with alpha either
        way). It is not the default because later rounds differ: those blocks' values rank the
        near-violators that join W, and a different W moves a tie of O (Dino 2 1-slack: round
        18, docs/sfm.md). Otherwise ``w`` is returned unchanged.
        """
        pend = self._pending_central
        if pend is None or not np.array_equal(pend[0], w):
            return np.array(w, dtype=np.float64)
        self._pending_central = None
        return self._central_completion(w, *pend[1:])

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _check_k(k) -> int:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or int(k) < 1:
            raise InputError(f"k must be an integer >= 1, got {k!r}")
        return int(k)

    def set_k(self, k: int) -> None:
        """Change K (the model's cost of alpha)."""
        self.k = self._check_k(k)
        if self._h is not None:
            self._h.changeColCost(int(self._alpha_col), float(self.k))

    @property
    def n_alive(self) -> int:
        return int(self.alive.sum())

    def rows_of(self, data: np.ndarray) -> np.ndarray:
        """Indices (into the grouped row arrays) of all rows of ``data``."""
        data = np.asarray(data, dtype=np.int64)
        if len(data) == 0:
            return np.zeros(0, dtype=np.int64)
        starts = self._row_start[data]
        cnt = self._counts[data]
        rep = np.repeat(starts - np.r_[0, np.cumsum(cnt)[:-1]], cnt)
        return rep + np.arange(cnt.sum(), dtype=np.int64)

    def submatrix(self, data: np.ndarray):
        """``(A, b, local_owner)`` of the rows of ``data`` (local owner = position in data)."""
        rows = self.rows_of(data)
        local = np.repeat(np.arange(len(data), dtype=np.int64), self._counts[np.asarray(data, np.int64)])
        return self._A[rows], self._b[rows], local

    def row_max(self, w: np.ndarray, data: np.ndarray) -> np.ndarray:
        """``max_r A[r] w - b[r]`` per datum of ``data`` (negative: strictly inside)."""
        data = np.asarray(data, dtype=np.int64)
        if len(data) == 0:
            return np.zeros(0)
        rows = self.rows_of(data)
        if 8 * len(rows) >= self._A.shape[0]:
            g = (self._A @ w - self._b)[rows]     # one product over all rows: cheaper than slicing
        else:
            g = self._A[rows] @ w - self._b[rows]
        starts = np.r_[0, np.cumsum(self._counts[data])[:-1]]
        return np.maximum.reduceat(g, starts)

    def tight_slacks(self, w: np.ndarray, data: np.ndarray) -> np.ndarray:
        """``max(0, max_r A[r] w - b[r])`` per datum of ``data``."""
        return np.maximum(self.row_max(w, data), 0.0)

    def _lp_arrays(self, data: np.ndarray):
        """Column-wise sparse (10) over ``data``: returns (M csc, row_upper, col_lb, col_ub, cost)."""
        data = np.asarray(data, dtype=np.int64)
        n = len(data)
        d = self.n_vars
        rows = self.rows_of(data)
        R = len(rows)
        local = np.repeat(np.arange(n, dtype=np.int64), self._counts[data])
        r_e, c_e, v_e = self._row_entries(rows)
        # residual rows: [A | -E | 0 | 0]; link rows: [0 | I | -I | -1] (one COO assembly)
        ln = np.arange(n, dtype=np.int64)
        M = sp.csc_matrix((np.r_[v_e, -np.ones(R), np.ones(n), -np.ones(2 * n)],
                           (np.r_[r_e, np.arange(R), R + ln, R + ln, R + ln],
                            np.r_[c_e, d + local, d + ln, d + n + ln, np.full(n, d + 2 * n)])),
                          shape=(R + n, d + 2 * n + 1))
        row_ub = np.r_[self._b[rows], np.zeros(n)]
        col_lb = np.r_[self.lb, np.zeros(2 * n + 1)]
        col_ub = np.r_[self.ub, np.full(2 * n + 1, np.inf)]
        cost = np.r_[np.zeros(d + n), np.ones(n), float(self.k)]
        return M, row_ub, col_lb, col_ub, cost

    # ------------------------------------------------------------------ HiGHS
    def _new_highs(self):
        import highspy

        h = highspy._core._Highs()   # the core class: same API, no banner on stdout
        h.setOptionValue("output_flag", False)
        h.setOptionValue("threads", self.threads)
        h.setOptionValue("random_seed", 0)
        for name, value in self.solver_options.items():
            if name != "warm_strategy":
                h.setOptionValue(name, value)
        return h

    # The live model holds the data self._model_data (any order). Index maps (size n_data,
    # -1 when absent) give each datum's s column, beta column, first residual row (its rows
    # are contiguous) and link row; they are shifted after every deletion.
    def _build_highs(self, data: np.ndarray):
        import highspy

        data = np.asarray(data, dtype=np.int64)
        M, row_ub, col_lb, col_ub, cost = self._lp_arrays(data)
        M.sort_indices()
        lp = highspy.HighsLp()
        lp.num_col_ = M.shape[1]
        lp.num_row_ = M.shape[0]
        lp.col_cost_ = cost
        inf = highspy.kHighsInf
        lp.col_lower_ = np.where(np.isfinite(col_lb), col_lb, -inf)
        lp.col_upper_ = np.where(np.isfinite(col_ub), col_ub, inf)
        lp.row_lower_ = np.full(M.shape[0], -inf)
        lp.row_upper_ = row_ub
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = M.indptr.astype(np.int32)
        lp.a_matrix_.index_ = M.indices.astype(np.int32)
        lp.a_matrix_.value_ = M.data
        h = self._new_highs()
        h.passModel(lp)
        self._h = h
        n, d = len(data), self.n_vars
        self._model_data = data.copy()
        self._s_col = np.full(self.n_data, -1, dtype=np.int64)
        self._b_col = np.full(self.n_data, -1, dtype=np.int64)
        self._row0 = np.full(self.n_data, -1, dtype=np.int64)
        self._link = np.full(self.n_data, -1, dtype=np.int64)
        self._s_col[data] = d + np.arange(n)
        self._b_col[data] = d + n + np.arange(n)
        cnt = self._counts[data]
        R = int(cnt.sum())
        self._row0[data] = np.r_[0, np.cumsum(cnt)[:-1]]
        self._link[data] = R + np.arange(n)
        self._alpha_col = d + 2 * n
        self._ncol, self._nrow = M.shape[1], M.shape[0]
        self._has_basis = False

    def _delete_from_highs(self, removed: np.ndarray) -> None:
        removed = np.asarray(removed, dtype=np.int64)
        cnt = self._counts[removed]
        res_rows = np.repeat(self._row0[removed] - np.r_[0, np.cumsum(cnt)[:-1]], cnt) + np.arange(cnt.sum())
        rows = np.sort(np.r_[res_rows, self._link[removed]])
        cols = np.sort(np.r_[self._s_col[removed], self._b_col[removed]])
        self._h.deleteRows(len(rows), rows.astype(np.int32))
        self._h.deleteCols(len(cols), cols.astype(np.int32))
        for arr in (self._s_col, self._b_col, self._row0, self._link):
            arr[removed] = -1
        keep = self._model_data[~np.isin(self._model_data, removed)]
        for arr, dele in ((self._s_col, cols), (self._b_col, cols), (self._row0, rows), (self._link, rows)):
            arr[keep] -= np.searchsorted(dele, arr[keep])
        self._alpha_col -= int(np.searchsorted(cols, self._alpha_col))
        self._ncol -= len(cols)
        self._nrow -= len(rows)
        self._model_data = keep

    def _add_to_highs(self, added: np.ndarray) -> None:
        import highspy

        added = np.asarray(added, dtype=np.int64)
        n, d = len(added), self.n_vars
        inf = highspy.kHighsInf
        c0, r0 = self._ncol, self._nrow
        cost = np.r_[np.zeros(n), np.ones(n)]
        self._h.addCols(2 * n, cost, np.zeros(2 * n), np.full(2 * n, inf), 0,
                        np.zeros(2 * n, dtype=np.int32), np.zeros(0, dtype=np.int32), np.zeros(0))
        self._s_col[added] = c0 + np.arange(n)
        self._b_col[added] = c0 + n + np.arange(n)
        self._ncol += 2 * n
        A, b, local = self.submatrix(added)
        R = A.shape[0]
        nc = self._ncol
        Aw = sp.csr_matrix((A.data, A.indices, A.indptr), shape=(R, nc))
        E = sp.csr_matrix((-np.ones(R), (np.arange(R), self._s_col[added][local])), shape=(R, nc))
        link = sp.csr_matrix((np.r_[np.ones(n), -np.ones(n), -np.ones(n)],
                              (np.r_[np.arange(n), np.arange(n), np.arange(n)],
                               np.r_[self._s_col[added], self._b_col[added], np.full(n, self._alpha_col)])),
                             shape=(n, nc))
        M = sp.vstack([Aw + E, link], format="csr")
        M.sort_indices()
        ub = np.r_[b, np.zeros(n)]
        self._h.addRows(M.shape[0], np.full(M.shape[0], -inf), ub, M.nnz, M.indptr[:-1].astype(np.int32),
                        M.indices.astype(np.int32), M.data)
        cnt = self._counts[added]
        self._row0[added] = r0 + np.r_[0, np.cumsum(cnt)[:-1]]
        self._link[added] = r0 + R + np.arange(n)
        self._nrow += M.shape[0]
        self._model_data = np.r_[self._model_data, added]

    def _solve_highs(self, data: np.ndarray, method: str):
        import highspy

        t0 = time.perf_counter()
        rebuilt = False
        if self._h is None or not self.warm:
            self._build_highs(data)
            rebuilt = True
        else:
            in_model = np.zeros(self.n_data, dtype=bool)
            in_model[self._model_data] = True
            want = np.zeros(self.n_data, dtype=bool)
            want[data] = True
            removed = np.flatnonzero(in_model & ~want)
            added = np.flatnonzero(want & ~in_model)
            if len(removed):
                self._delete_from_highs(removed)
            if len(added):
                self._add_to_highs(added)
        update = time.perf_counter() - t0
        h = self._h
        warm = (not rebuilt) and self._has_basis and method == "simplex"
        if method == "simplex":
            h.setOptionValue("solver", "simplex")
            h.setOptionValue("simplex_strategy", int(self.solver_options.get("warm_strategy", 1)) if warm else 1)
        else:
            h.setOptionValue("solver", "ipm")
            h.setOptionValue("run_crossover", "off")
            if self._has_basis:
                h.clearSolver()
        t1 = time.perf_counter()
        h.run()
        seconds = time.perf_counter() - t1
        status = h.getModelStatus()
        if status != highspy.HighsModelStatus.kOptimal:
            raise SolverError(f"HiGHS ({method}) did not solve the K-slack LP: status "
                              f"{h.modelStatusToString(status)!r} (n_data={len(data)}, k={self.k})")
        info = h.getInfo()
        iters = int(info.simplex_iteration_count if method == "simplex" else info.ipm_iteration_count)
        col = np.asarray(h.getSolution().col_value)
        self._has_basis = method == "simplex"
        w = col[: self.n_vars].copy()
        alpha = float(col[self._alpha_col])
        obj = float(info.objective_function_value)
        return w, alpha, obj, seconds, update, iters, warm

    # ------------------------------------------------------------------ Clarabel
    def _clarabel_solve(self, M, row_ub, cost, col_lb, col_ub, what: str):
        """min cost x s.t. M x <= row_ub, col_lb <= x <= col_ub with Clarabel; returns (x,
        objective, iterations, seconds, setup seconds). Columns in no row get their value
        clipped 0 (any value within the bounds is optimal for them) and are left out."""
        import clarabel

        t0 = time.perf_counter()
        M = sp.csc_matrix(M)
        nv_all = M.shape[1]
        empty = (np.diff(M.indptr) == 0) & (cost == 0)
        x_all = np.clip(np.zeros(nv_all), col_lb, col_ub)
        keep = np.flatnonzero(~empty)
        if len(keep) < nv_all:
            M, cost, col_lb, col_ub = M[:, keep], cost[keep], col_lb[keep], col_ub[keep]
        nv = M.shape[1]
        # G x + z = h, z in R_+ : rows, then -x <= -lb, x <= ub for finite bounds
        blocks, rhs = [M], [row_ub]
        fl = np.flatnonzero(np.isfinite(col_lb))
        fu = np.flatnonzero(np.isfinite(col_ub))
        if len(fl):
            blocks.append(sp.csc_matrix((-np.ones(len(fl)), (np.arange(len(fl)), fl)), shape=(len(fl), nv)))
            rhs.append(-col_lb[fl])
        if len(fu):
            blocks.append(sp.csc_matrix((np.ones(len(fu)), (np.arange(len(fu)), fu)), shape=(len(fu), nv)))
            rhs.append(col_ub[fu])
        G = sp.vstack(blocks, format="csc")
        G.sort_indices()
        hvec = np.concatenate(rhs)
        P = sp.csc_matrix((nv, nv))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.max_threads = self.threads
        settings.tol_gap_abs = 1e-9
        settings.tol_gap_rel = 1e-9
        settings.tol_feas = 1e-9
        # Clarabel's default of 200 iterations is too few for the largest SfM LPs (Alcatraz,
        # 1 017 708 rows: 296 iterations; failed after 20 min with the default)
        settings.max_iter = 1000
        for name, value in self.solver_options.items():
            if hasattr(settings, name):
                setattr(settings, name, value)
        solver = clarabel.DefaultSolver(P, np.asarray(cost, float), G, hvec,
                                        [clarabel.NonnegativeConeT(G.shape[0])], settings)
        update = time.perf_counter() - t0
        t1 = time.perf_counter()
        sol = solver.solve()
        seconds = time.perf_counter() - t1
        status = str(sol.status)
        if status not in ("Solved", "AlmostSolved", "SolverStatus.Solved", "SolverStatus.AlmostSolved"):
            raise SolverError(f"Clarabel did not solve the {what}: status {status!r}")
        x_all[keep] = np.asarray(sol.x)
        return x_all, float(sol.obj_val), int(sol.iterations), seconds, update

    def _solve_clarabel(self, data: np.ndarray):
        t0 = time.perf_counter()
        M, row_ub, col_lb, col_ub, cost = self._lp_arrays(data)
        build = time.perf_counter() - t0
        x, obj, iters, seconds, update = self._clarabel_solve(
            M, row_ub, cost, col_lb, col_ub, f"K-slack LP (n_data={len(data)}, k={self.k})")
        return x[: self.n_vars].copy(), float(x[-1]), obj, seconds, build + update, iters, False

    # ------------------------------------------------------------------ public
    def backend_for_next_solve(self) -> str:
        if self.backend != "auto":
            return self.backend
        if self._h is not None and self._has_basis and self.warm:
            return "highs-simplex"          # warm re-solve from the kept basis
        n_rows = int(self._counts[self.alive].sum())
        if self.working_set and self.n_blocks > 0:
            n_rows = int(np.ceil(self.ws_init_fraction * n_rows))
        elif self.working_set:
            n_rows = min(n_rows, int(self._counts[self.alive].mean() * self._ws_initial_size()))
        return choose_backend(n_rows)

    def _ws_initial_size(self) -> int:
        return min(self.n_alive, max(2 * self.k, 4 * self.n_vars, 200))

    def _ws_keep_size(self) -> int:
        """Working-set data carried into a later round: ``ws_keep`` x K (at least 4d, 200)."""
        if self.ws_keep is None:
            return self.n_data
        return max(int(np.ceil(self.ws_keep * self.k)), 4 * self.n_vars, 200)

    def _solve_on(self, data: np.ndarray, backend: str):
        if backend == "clarabel":
            return self._solve_clarabel(data)
        return self._solve_highs(data, "simplex" if backend == "highs-simplex" else "ipm")

    def solve(self) -> LPSolution:
        """Solve (10) over the alive data (exactly, also with the working set).

        Raises
        ------
        SolverError
            The solver reports anything but optimal.
        """
        if self.n_alive == 0:
            raise InputError("no data left to solve the K-slack LP on")
        backend = self.backend_for_next_solve()
        data = np.flatnonzero(self.alive)
        if not self.working_set:
            w, alpha, obj, seconds, update, iters, warm = self._solve_on(data, backend)
            n_inner, n_active = 1, len(data)
            n_start = n_active
        elif self.n_blocks > 0:
            w, alpha, obj, seconds, update, iters, warm, n_inner, n_active, n_start = \
                self._solve_blocks(data, backend)
        else:
            # Working set W: (10) on W is a relaxation of (10) on all data; its optimum is
            # optimal for all data when no datum j outside W has A_j w - b_j > alpha (then
            # s_j = max(0, .) <= alpha, beta_j = 0 extends it at the same cost).
            if self._active is None:
                rng = np.random.default_rng(self.seed)
                self._active = np.sort(rng.choice(data, self._ws_initial_size(), replace=False))
            else:
                self._active = self._active[self.alive[self._active]]
                keep = min(self._ws_keep_size(), len(data))
                if self._last_w is not None and len(self._active) > keep:
                    # a later round: keep the working-set data most active at the previous
                    # optimum (largest max_r A_r w - b_r); the rest are the dead weight of
                    # the removed outliers' rounds (measured in docs/kslack.md)
                    g = self.row_max(self._last_w, self._active)
                    self._active = np.sort(self._active[np.argsort(-g, kind="stable")[:keep]])
                elif self._last_w is not None and len(self._active) < keep and self.ws_keep is not None:
                    # removing O emptied the set: fill it with the alive data the previous
                    # optimum violates most
                    rest = np.setdiff1d(data, self._active, assume_unique=True)
                    g = self.row_max(self._last_w, rest)
                    fill = rest[np.argsort(-g, kind="stable")[: keep - len(self._active)]]
                    self._active = np.sort(np.r_[self._active, fill])
            seconds = update = 0.0
            iters = n_inner = 0
            warm = None
            n_start = len(self._active)
            while True:
                w, alpha, obj, sec, upd, it, wm = self._solve_on(self._active, backend)
                warm = wm if warm is None else warm
                seconds += sec
                update += upd
                iters += it
                n_inner += 1
                rest = np.setdiff1d(data, self._active, assume_unique=True)
                if len(rest) == 0:
                    break
                g = self.tight_slacks(w, rest)
                viol = np.flatnonzero(g > max(alpha, 0.0) + self.ws_tol * max(1.0, alpha))
                if len(viol) == 0:
                    break
                cap = max(2 * self.k, 500)
                if len(viol) > cap:
                    viol = viol[np.argsort(-g[viol], kind="stable")[:cap]]
                else:
                    # also bring in the largest non-violating slacks: each pass costs a full
                    # solve, and they are the likeliest violators of the next pass
                    extra = min(len(rest) - len(viol), max(64, self.k // 4))
                    if extra > 0:
                        g2 = g.copy()
                        g2[viol] = -np.inf
                        near = np.argpartition(-g2, extra - 1)[:extra]
                        viol = np.r_[viol, near[g2[near] > 0]]
                self._active = np.sort(np.r_[self._active, rest[viol]])
                if self.backend == "auto" and backend != "highs-simplex" and self._h is None:
                    backend = choose_backend(int(self._counts[self._active].sum()))
            n_active = len(self._active)
            self._last_w = w.copy()
        self.n_solves += 1
        slack = self.tight_slacks(w, data)
        return LPSolution(data=data, slack=slack, w=w, alpha=alpha, objective=obj, k=self.k,
                          backend=backend, warm=bool(warm), seconds=seconds, update_seconds=update,
                          iterations=iters, n_inner=n_inner, n_active=n_active, n_start=n_start)

    def remove(self, data) -> None:
        """Remove data (original indices) from the LP; the live model is updated lazily."""
        data = np.unique(np.asarray(data, dtype=np.int64))
        if len(data) == 0:
            return
        if data.min() < 0 or data.max() >= self.n_data:
            raise InputError(f"data to remove must lie in 0..{self.n_data - 1}")
        if not np.all(self.alive[data]):
            raise InputError(f"datum {int(data[~self.alive[data]][0])} was already removed")
        self.alive[data] = False
