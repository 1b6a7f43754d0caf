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
basis (dual simplex by default; ``solver_options={"warm_strategy": 4}`` selects the primal
simplex, for which the previous optimum stays feasible after a deletion). With ``working_set=True`` each LP is solved on a growing subset of the data
(added with ``addCols``/``addRows``) until it is provably optimal for all of them: the
working-set schemes are in :mod:`fitmatch.engines.working_set` (mixins of
:class:`KSlackLP`; their names are importable from here too).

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

from fitmatch.engines.working_set import BlockWorkingSet, RowWorkingSet
from fitmatch.errors import InputError, SolverError
from fitmatch.validation import check_seed, check_threads

__all__ = ["BACKENDS", "AUTO_SIMPLEX_MAX_ROWS", "choose_backend", "check_solver_options", "csr_row_entries",
           "clarabel_settings", "LPSolution", "AliveData", "KSlackLP", "RowWorkingSet", "BlockWorkingSet"]

BACKENDS = ("highs-simplex", "highs-ipm", "clarabel")

# "auto": simplex (with warm re-solves) below this many LP rows, interior point above.
# Chosen from benchmarks/kslack_warm_vs_cold.py (see docs/log/kslack.md).
AUTO_SIMPLEX_MAX_ROWS = 1_500


def choose_backend(n_rows: int) -> str:
    """The backend ``"auto"`` picks for a cold solve of an LP with ``n_rows`` residual rows.

    HiGHS simplex is the faster backend on small LPs, Clarabel's interior point on larger
    ones (``benchmarks/kslack_warm_vs_cold.py``).

    Examples
    --------
    >>> choose_backend(1000), choose_backend(100_000)
    ('highs-simplex', 'clarabel')
    """
    return "highs-simplex" if n_rows <= AUTO_SIMPLEX_MAX_ROWS else "clarabel"


def check_solver_options(options, backend: str) -> dict:
    """A validated copy of ``solver_options`` for ``backend``.

    Every key must be ``"warm_strategy"`` or an option of a backend the run may use (HiGHS
    option names for the HiGHS backends, Clarabel ``DefaultSettings`` attributes for
    ``"clarabel"``, either for ``"auto"``) and every value must be accepted by that backend;
    otherwise ``InputError`` names the key.

    Examples
    --------
    >>> check_solver_options({"time_limit": 10.0}, "highs-simplex")
    {'time_limit': 10.0}
    """
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise InputError(f"solver_options must be a dict or None, got {type(options).__name__}")
    use_highs = backend in ("auto", "highs-simplex", "highs-ipm")
    use_clarabel = backend in ("auto", "clarabel")
    for name, value in options.items():
        if name == "warm_strategy":
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= int(value) <= 4:
                raise InputError(f"solver_options['warm_strategy'] must be a HiGHS simplex_strategy 0..4, got {value!r}")
            continue
        ok = False
        if use_highs and isinstance(name, str):
            import highspy

            h = highspy._core._Highs()
            h.setOptionValue("output_flag", False)
            try:
                ok = h.setOptionValue(name, value) == highspy.HighsStatus.kOk
            except (TypeError, ValueError, OverflowError):
                ok = False
        if not ok and use_clarabel and isinstance(name, str) and not name.startswith("_"):
            import clarabel

            settings = clarabel.DefaultSettings()
            if hasattr(settings, name):
                try:
                    setattr(settings, name, value)
                    ok = True
                except (TypeError, ValueError, OverflowError):
                    ok = False
        if not ok:
            raise InputError(f"solver_options[{name!r}] = {value!r} is not an option (or not a valid value) "
                             f"of backend {backend!r}")
    return dict(options)


def csr_row_entries(A: sp.csr_matrix, rows: np.ndarray):
    """(position in ``rows``, column, value) of every stored entry of the rows ``rows`` of the
    CSR matrix ``A``, straight from its arrays (no scipy fancy indexing).

    Examples
    --------
    >>> A = sp.csr_matrix(np.array([[1., 0., 2.], [0., 3., 0.]]))
    >>> [a.tolist() for a in csr_row_entries(A, np.array([1, 0]))]
    [[0, 1, 1], [1, 0, 2], [3.0, 1.0, 2.0]]
    """
    rows = np.asarray(rows, dtype=np.int64)
    st = A.indptr[rows].astype(np.int64)
    cnt = A.indptr[rows + 1].astype(np.int64) - st
    rep = np.repeat(st - np.r_[0, np.cumsum(cnt)[:-1]], cnt)
    e = rep + np.arange(cnt.sum(), dtype=np.int64)
    return np.repeat(np.arange(len(rows), dtype=np.int64), cnt), A.indices[e].astype(np.int64), A.data[e]


def clarabel_settings(threads: int = 1, solver_options: dict | None = None):
    """Clarabel settings of the K-slack engines: quiet, tolerances 1e-9, 1000 iterations,
    then any ``solver_options`` that name a Clarabel setting."""
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_threads = int(threads)
    settings.tol_gap_abs = 1e-9
    settings.tol_gap_rel = 1e-9
    settings.tol_feas = 1e-9
    # Clarabel's default of 200 iterations is too few for the largest SfM LPs (Alcatraz,
    # 1 017 708 rows: 296 iterations; failed after 20 min with the default)
    settings.max_iter = 1000
    for name, value in (solver_options or {}).items():
        if hasattr(settings, name):
            setattr(settings, name, value)
    return settings


def clarabel_solved(status) -> bool:
    """Whether a Clarabel status counts as solved (Solved or AlmostSolved)."""
    return str(status) in ("Solved", "AlmostSolved", "SolverStatus.Solved", "SolverStatus.AlmostSolved")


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


class AliveData:
    """What the K-slack engines share: K (``check_k``), the alive data (``alive``, ``n_alive``)
    and :meth:`remove`. Subclasses set ``n_data``, ``alive`` and ``k``."""

    @staticmethod
    def check_k(k) -> int:
        """``k`` as an int >= 1 (InputError otherwise)."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or int(k) < 1:
            raise InputError(f"k must be an integer >= 1, got {k!r}")
        return int(k)

    @property
    def n_alive(self) -> int:
        return int(self.alive.sum())

    def remove(self, data) -> None:
        """Remove data (original indices); the solver's model is updated at the next solve."""
        data = np.unique(np.asarray(data, dtype=np.int64))
        if len(data) == 0:
            return
        if data.min() < 0 or data.max() >= self.n_data:
            raise InputError(f"data to remove must lie in 0..{self.n_data - 1}")
        if not np.all(self.alive[data]):
            raise InputError(f"datum {int(data[~self.alive[data]][0])} was already removed")
        self.alive[data] = False


class KSlackLP(AliveData, RowWorkingSet, BlockWorkingSet):
    """Problem (10) over a set of data, with removal and warm re-solve.

    The two working-set schemes (``working_set=True``; the row working set, and the block
    working set with its block completions) are in :mod:`fitmatch.engines.working_set`.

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
        self.k = self.check_k(k)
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
        self.threads = check_threads(threads)
        self.solver_options = check_solver_options(solver_options, backend)
        self.alive = np.ones(n_data, dtype=bool)
        self.working_set = bool(working_set)
        self.ws_tol = 1e-9
        self.seed = check_seed(seed)
        self._last_w = None       # last working-set solution (ranks the kept data; both schemes)
        self._h = None            # live HiGHS model
        self._model_data = None   # data in the live model
        self._has_basis = False
        self.n_solves = 0
        self._init_row_working_set()
        self._init_block_working_set()
        if blocks is not None:
            self.set_blocks(*blocks)

    # ------------------------------------------------------------------ helpers

    def set_k(self, k: int) -> None:
        """Change K (the model's cost of alpha)."""
        self.k = self.check_k(k)
        if self._h is not None:
            self._h.changeColCost(int(self._alpha_col), float(self.k))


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

    def coefficient_structure(self) -> tuple[np.ndarray, np.ndarray]:
        """``(datum, column)`` of every stored coefficient of the rows (for the block check)."""
        return np.repeat(self._owner, np.diff(self._A.indptr)), self._A.indices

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

    def _row_entries(self, rows: np.ndarray):
        """(local row position, column, value) of every stored entry of the grouped rows ``rows``."""
        return csr_row_entries(self._A, rows)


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

        # HiGHS fixes its global thread scheduler at the first solve of the process; a solve asking
        # for another thread count would fail with status 'Not Set' (and resetting the scheduler
        # under a concurrent solve is unsafe), so it is refused here with the reason
        running = int(highspy.Highs.getThreadSchedulerNumThreads())
        if running and running != self.threads:
            raise InputError(f"threads={self.threads}, but HiGHS's thread scheduler in this process already "
                             f"runs {running} thread(s) (HiGHS fixes it at its first solve): use one threads "
                             "value per process for the HiGHS backends")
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
        settings = clarabel_settings(self.threads, self.solver_options)
        solver = clarabel.DefaultSolver(P, np.asarray(cost, float), G, hvec,
                                        [clarabel.NonnegativeConeT(G.shape[0])], settings)
        update = time.perf_counter() - t0
        t1 = time.perf_counter()
        sol = solver.solve()
        seconds = time.perf_counter() - t1
        if not clarabel_solved(sol.status):
            raise SolverError(f"Clarabel did not solve the {what}: status {str(sol.status)!r}")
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
    @staticmethod
    def auto_backend(n_rows: int) -> str:
        """:func:`choose_backend` (the working sets call it through the engine)."""
        return choose_backend(n_rows)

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
            w, alpha, obj, seconds, update, iters, warm, n_inner, n_active, n_start, backend = \
                self._solve_rows(data, backend)
        self.n_solves += 1
        slack = self.tight_slacks(w, data)
        return LPSolution(data=data, slack=slack, w=w, alpha=alpha, objective=obj, k=self.k,
                          backend=backend, warm=bool(warm), seconds=seconds, update_seconds=update,
                          iterations=iters, n_inner=n_inner, n_active=n_active, n_start=n_start)
