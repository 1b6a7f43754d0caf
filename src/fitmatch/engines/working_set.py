"""The working-set schemes of the K-slack LP engine (:class:`fitmatch.engines.lp.KSlackLP`).

Both solve (10) exactly on a subset W of the alive data and grow W until the solution is
provably optimal for all of them; :class:`~fitmatch.engines.lp.KSlackLP` (``working_set=True``)
picks one per problem:

:class:`RowWorkingSet`
    W is a set of data. (10) on W is a relaxation of (10) on all data; its optimum is optimal
    for all data when no datum j outside W has ``max_r A_r w - b_r > alpha`` (then
    ``s_j = max(0, .) <= alpha``, ``beta_j = 0`` extend it at the same cost). The violators
    (plus the most nearly violating) join W; W carries over between rounds, trimmed to the
    ``ws_keep`` x K data most active at the previous optimum.
:class:`BlockWorkingSet`
    For problems with local variable blocks (:meth:`BlockWorkingSet.set_blocks`; e.g. the
    points of structure from motion): W is a set of blocks with all their alive data, the
    variables of the blocks outside W are *completed* with the global variables fixed
    (previous values, the problem's guess ``block_guess``, else the per-block min-max LP
    :meth:`BlockWorkingSet.complete_blocks`), and W grows by the blocks that then exceed alpha.

They are mixins of :class:`~fitmatch.engines.lp.KSlackLP` and use its row storage and solvers
(``rows_of``, ``row_max``, ``_row_entries``, ``_solve_on``, ``_new_highs``,
``_clarabel_solve``, ``auto_backend``, ``coefficient_structure``). The block working set also
serves the cone engine :class:`fitmatch.engines.socp.KSlackSOCP`, which provides ``row_max``,
``_solve_on`` and ``coefficient_structure`` for its cones and its own ``complete_blocks``. Their options are attributes of the engine (``ws_*``, documented in
:class:`~fitmatch.engines.lp.KSlackLP`). Exactness is tested against independent scipy builds
of the full LP (``tests/test_lp_engine.py``, ``tests/test_lp_blocks.py``).

Examples
--------
>>> import numpy as np, scipy.sparse as sp
>>> from fitmatch.engines.lp import KSlackLP
>>> rng = np.random.default_rng(0)
>>> x = rng.uniform(0, 1, 400); y = 0.5 * x + rng.uniform(-0.01, 0.01, 400); y[:20] += 1.0
>>> X = np.c_[x, np.ones(400)]
>>> A = sp.csr_matrix(np.r_[X, -X]); b = np.r_[y + 0.02, -y + 0.02]; own = np.r_[np.arange(400), np.arange(400)]
>>> full = KSlackLP(A, b, own, 400, k=40, backend="highs-simplex").solve()
>>> ws = KSlackLP(A, b, own, 400, k=40, backend="highs-simplex", working_set=True).solve()
>>> ws.n_active < 400, bool(np.isclose(ws.objective, full.objective, rtol=1e-7, atol=1e-9))
(True, True)
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from fitmatch.errors import InputError, SolverError

__all__ = ["RowWorkingSet", "BlockWorkingSet"]


class RowWorkingSet:
    """Mixin of :class:`~fitmatch.engines.lp.KSlackLP`: the working set of data (see the module
    docstring). Attributes: ``ws_keep`` (1.2: data carried into a later round, x K; at least
    max(4d, 200); None keeps all), ``_active`` (W, original indices)."""

    def _init_row_working_set(self) -> None:
        self.ws_keep = 1.2        # working-set data kept into a later round, x K (None: all)
        self._active = None       # working set (original indices), when used

    def _ws_initial_size(self) -> int:
        return min(self.n_alive, max(2 * self.k, 4 * self.n_vars, 200))

    def _ws_keep_size(self) -> int:
        """Working-set data carried into a later round: ``ws_keep`` x K (at least 4d, 200)."""
        if self.ws_keep is None:
            return self.n_data
        return max(int(np.ceil(self.ws_keep * self.k)), 4 * self.n_vars, 200)

    def _solve_rows(self, data: np.ndarray, backend: str):
        """(10) on a working set of ``data`` grown until optimal for all of them; returns
        ``(w, alpha, objective, seconds, update_seconds, iterations, warm, n_inner, n_active,
        n_start, backend)`` (``backend``: the one of the last pass, ``"auto"`` may change it
        as W grows)."""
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
                # the removed outliers' rounds (measured in docs/log/kslack.md)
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
                backend = self.auto_backend(int(self._counts[self._active].sum()))
        n_active = len(self._active)
        self._last_w = w.copy()
        return w, alpha, obj, seconds, update, iters, warm, n_inner, n_active, n_start, backend


class BlockWorkingSet:
    """Mixin of :class:`~fitmatch.engines.lp.KSlackLP`: the block working set and its block
    completions (see the module docstring and :meth:`_solve_blocks`)."""

    def _init_block_working_set(self) -> None:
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
        # round 18's O differ; docs/log/sfm.md)
        self.ws_defer_central = False
        self.ws_defer_rtol = 1e-3
        self._pending_central = None
        self.n_deferred_central = 0   # blocks whose central completion was deferred (summed)
        self._wb = None               # blocks in W (bool, n_blocks)
        self._w_full = None           # last completed solution (every alive block has values)
        self.block_guess = None       # optional callable(w, blocks, alive) -> w (problem's guess)
        self.pass_log = []            # block working set: one dict per pass (sizes, seconds)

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
        rows_owner, cols = self.coefficient_structure()
        colblk = vb[cols]
        bad = np.flatnonzero((colblk >= 0) & (colblk != db[rows_owner]))
        if len(bad):
            i = int(rows_owner[bad[0]])
            raise InputError(f"datum {i} (data_block {int(db[i])}) has a row on variable "
                             f"{int(cols[bad[0]])} of block {int(colblk[bad[0]])}")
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
        way). It is not the default because later rounds can differ: those blocks' values rank the
        near-violators that join W, and a different W can move a tie of O. Otherwise ``w`` is
        returned unchanged.
        """
        pend = self._pending_central
        if pend is None or not np.array_equal(pend[0], w):
            return np.array(w, dtype=np.float64)
        self._pending_central = None
        return self._central_completion(w, *pend[1:])
