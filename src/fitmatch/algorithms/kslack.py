"""K-slack outlier removal (Algorithm 1 of Yu, Eriksson, Chin, Suter, CVPR 2011).

Each round solves the LP (10) on the data left, forms the potential outlier set (6)
``O = {i : s_i >= s^K > 0}`` (``s^K`` the K-th largest positive slack; slacks within a
relative ``tie_rtol`` of ``s^K`` count as ties and all go into O; with fewer than K
positive slacks O is all of them), removes O plus whatever the problem says must leave
with it (:meth:`~fitmatch.problems.base.LinearResidualProblem.dependent_removals`), and
repeats until every slack is zero within ``tol`` (the optimum of (10) is then zero).

All tied: when O with its dependent removals would remove every datum left (on small data
all slacks can attain the optimum together: 4 observations of a 3-dof point at K = 1), the
LP cannot tell the outliers among them. Then one datum of O goes, the one whose removal leaves
the smallest optimum of (10) (each candidate solved cold; equal optima within ``tol``: the
first in the canonical data order), and the loop goes on. Ties that leave data follow (6)
unchanged: all tied data go together, inliers among them.

Exact early stop (``early_stop=True``, default): after a removal, when every datum left
already satisfies all its rows at the current solution w (``max_r A_r w - b_r <= tol``), the
next LP's optimum is 0 and w attains it (slacks >= 0, so 0 is a lower bound), hence that LP
is not solved and the run stops; ``KSlackResult.certified`` records it. ``rounds`` holds
only the LPs actually solved and ``n_lps == len(rounds)``, so L1 counts 1 LP, as in the paper.
``k=1`` is the 1-slack method (2)/(8), ``k=N`` (or ``"all"``) the L1 method (3).

Cones: ``cost="squared"`` (a problem whose residual is affine in w, e.g. :class:`~fitmatch.LineFit`)
replaces (10b) by ``f_i(w)^2 <= eps^2 + s_i``, and a problem with cone rows (``norm="l2"``:
the Euclidean reprojection error) brings its own second-order cones; each round is then an
SOCP solved by :class:`fitmatch.engines.socp.KSlackSOCP` (Clarabel), the rest of Algorithm 1
unchanged. With ``eps=0`` the first round's optimum is Nguyen and Welsch's
``max_pi min_w sum_i pi_i f_i(w)^2`` (section 4 of the paper; docs/guide/socp.md).
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import scipy.sparse as sp

from fitmatch.engines.lp import BACKENDS, KSlackLP, check_solver_options
from fitmatch.engines.socp import KSlackSOCP
from fitmatch.errors import InputError, SolverError
from fitmatch.problems.base import ConeRows, LinearResidualProblem, canonical_data_order
from fitmatch.results import Result
from fitmatch.validation import (check_bool, check_choice, check_seed, check_threads, optional_callable,
                                 positive_float, positive_int, real_in_range)

#: Largest accepted ``tol`` (a numerical zero of the slacks, in the LP's normalised units).
MAX_TOL = 1e-3


@dataclass(frozen=True)
class KSlackRound(Result):
    """One LP of Algorithm 1.

    Attributes
    ----------
    index : int
    n_data : int
        Data in this LP.
    k : int
        K used (the run's K capped at ``n_data``).
    objective : float
        Optimal value of (10) reported by the solver.
    potential_outliers : ndarray of int64
        O of (6), original indices (empty in the last round).
    removed : ndarray of int64
        Everything removed after this LP: O and the dependent removals (original indices); when
        O would have removed every datum left, the one datum chosen from it and its dependent
        removals.
    dependent : ndarray of int64
        The part of ``removed`` that ``problem.dependent_removals`` asked for.
    seconds, iterations, backend, warm
        Solver wall time, iterations, backend name, whether it started from a kept basis.
    update_seconds : float
        Time to delete rows/columns from the live model (or rebuild it) before the solve
        (with a working set: also the checks and block completions).
    n_inner, n_start, n_active : int
        Working set: LPs solved for this round (passes), data in the first and the last pass
        (1, n_data, n_data without it).
    w : ndarray or None
        This LP's solution vector (only with ``kslack(..., keep_w=True)``).
    tie_break_lps : int
        LPs solved after this round to choose the one datum removed when O (with its
        dependent removals) would have removed every datum left (see :func:`kslack`); 0 otherwise.
        Not counted in ``n_lps``.
    """

    index: int
    n_data: int
    k: int
    objective: float
    potential_outliers: np.ndarray
    removed: np.ndarray
    dependent: np.ndarray
    seconds: float
    iterations: int
    backend: str
    warm: bool
    update_seconds: float
    w: np.ndarray | None = None
    n_inner: int = 1
    n_start: int = 0
    n_active: int = 0
    tie_break_lps: int = 0


@dataclass(frozen=True)
class KSlackResult(Result):
    """Outcome of :func:`kslack`.

    Attributes
    ----------
    inliers : ndarray of bool, shape (N,)
        Data kept, over the caller's original data.
    model : object
        ``problem.model_from_vector`` of the last LP's solution.
    w : ndarray
        The last LP's solution vector (the problem's own coordinates).
    rounds : list of KSlackRound
    n_lps : int
    k : int
        The K of the run (before capping at the data left).
    max_inlier_residual : float
        ``max(problem.vector_residuals(w)[inliers])`` (``problem.residuals(model)`` evaluated in
        the problem's normalised frame), checked to be <= eps.
    seconds : float
        Wall time of the whole run.
    certified : bool
        True when the run stopped by the exact early stop: the LP that would have confirmed a
        zero optimum was not solved because the last LP's w already fits every datum left
        (within ``tol``). ``rounds`` / ``n_lps`` count only LPs actually solved.
    """

    inliers: np.ndarray
    model: Any
    w: np.ndarray
    rounds: list = field(default_factory=list)
    n_lps: int = 0
    k: int = 1
    max_inlier_residual: float = 0.0
    seconds: float = 0.0
    certified: bool = False

    @property
    def removed(self) -> np.ndarray:
        """Original indices of the removed data, ascending."""
        return np.flatnonzero(~self.inliers)

    @property
    def solver_seconds(self) -> float:
        return float(sum(r.seconds for r in self.rounds))


def resolve_k(k, n: int) -> int:
    """The integer K for ``k`` (int >= 1, fraction in (0, 1] of n rounded up, or "all").

    Examples
    --------
    >>> resolve_k(0.1, 38), resolve_k(5, 38), resolve_k("all", 38), resolve_k(1.0, 38)
    (4, 5, 38, 38)
    """
    if isinstance(k, str):
        if k.strip().lower() == "all":
            return n
        raise InputError(f"k must be an int >= 1, a fraction in (0, 1] or 'all', got {k!r}")
    if isinstance(k, bool) or not isinstance(k, numbers.Real):
        raise InputError(f"k must be an int >= 1, a fraction in (0, 1] or 'all', got {k!r}")
    if isinstance(k, numbers.Integral):
        if not 1 <= int(k) <= n:
            raise InputError(f"k must lie in 1..{n} (the number of data), got {k!r}")
        return int(k)
    kf = float(k)
    if not (math.isfinite(kf) and 0.0 < kf <= 1.0):
        raise InputError(f"a fractional k must lie in (0, 1], got {k!r}")
    return max(1, min(n, math.ceil(kf * n - 1e-9)))


def potential_outlier_set(slack: np.ndarray, k: int, tol: float, tie_rtol: float) -> np.ndarray:
    """Positions in ``slack`` forming O of (6).

    ``O = {i : s_i >= s^K (1 - tie_rtol), s_i > tol}`` with ``s^K`` the K-th largest slack
    above ``tol``; all slacks above ``tol`` when there are fewer than K.

    Examples
    --------
    >>> potential_outlier_set(np.array([0., 3., 1., 2., 2.]), 2, 1e-9, 1e-6).tolist()
    [1, 3, 4]
    >>> potential_outlier_set(np.array([0., 3., 0.]), 2, 1e-9, 1e-6).tolist()
    [1]
    """
    pos = np.flatnonzero(slack > tol)
    if len(pos) <= k:
        return pos
    sk = np.partition(slack[pos], len(pos) - k)[len(pos) - k]
    return pos[slack[pos] >= sk * (1.0 - tie_rtol)]


def with_dependent_removals(problem: LinearResidualProblem, alive: np.ndarray,
                            removed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(alive after removing `removed`, the dependent removals that follow)``: the problem's
    :meth:`~fitmatch.problems.base.LinearResidualProblem.dependent_removals`, repeated until
    it asks for nothing more."""
    after = alive.copy()
    dependent = np.zeros(0, dtype=np.int64)
    if len(removed) == 0:
        return after, dependent
    after[removed] = False
    while True:
        extra = np.asarray(problem.dependent_removals(after.copy()), dtype=np.int64)
        extra = extra[after[extra]] if len(extra) else extra
        if len(extra) == 0:
            return after, np.sort(dependent)
        after[extra] = False
        dependent = np.r_[dependent, extra]


def all_tie_choice(problem, alive, candidates_lp, order, rank, k, tol, make_engine):
    """The one datum K-slack removes when O of (6) (with its dependent removals) covers every
    datum left, and the number of LPs solved to choose it.

    Each candidate (a datum of O) is removed in turn, with its dependent removals, and (10) is
    solved cold on the rest; the candidate leaving the smallest optimum goes (optima within
    ``tol`` of the smallest are equal: the first in the LP's canonical data order then, so the
    choice does not depend on the caller's order). The optimum being positive, no model fits
    all the data left, so at least one must go; removing all of O would end the run with no
    data, and the smallest optimum left is the greedy step towards a set that fits.

    Raises
    ------
    SolverError
        Every candidate's removal leaves no data (one datum left that no model fits within
        eps, or dependent removals that take the rest).
    """
    values, n_lps = [], 0
    cands = np.sort(np.asarray(candidates_lp, dtype=np.int64))
    for j in cands:
        after, _ = with_dependent_removals(problem, alive, np.array([order[j]]))
        if not after.any():
            values.append(math.inf)
            continue
        eng = make_engine(False)
        eng.remove(rank[np.flatnonzero(~after)])
        eng.set_k(min(k, int(after.sum())))
        values.append(float(eng.solve().objective))
        n_lps += 1
    values = np.asarray(values)
    if not np.isfinite(values).any():
        left = np.flatnonzero(alive)
        what = (f"datum {int(left[0])} alone" if len(left) == 1 else
                f"the {len(left)} data left (each has positive slack and removing any one of them, "
                "with its dependent removals, leaves none)")
        raise SolverError(f"kslack: no model fits {what} within eps (check eps and the data)")
    best = np.flatnonzero(values <= values.min() + tol)[0]
    return np.array([order[cands[best]]], dtype=np.int64), n_lps


def conic_form(problem: LinearResidualProblem, cost: str = "linear", eps: float | None = None):
    """``(cones, eps)`` of K-slack on ``problem``: the cone rows of the round's SOCP, or None
    for the LP (10), and the tolerance the final check uses.

    ``cost="squared"``: one rotated cone ``||F_i w + g_i||^2 <= eps^2 + s_i`` per datum from
    ``problem.affine_residuals()``; ``cost="linear"``: ``problem.cone_rows()`` (None for LP
    problems).

    Examples
    --------
    >>> import numpy as np, fitmatch
    >>> prob = fitmatch.LineFit(np.arange(4.), np.arange(4.), 0.5)
    >>> cones, e = conic_form(prob, "squared")
    >>> cones.power, cones.k.tolist(), e
    (2, [0.25, 0.25, 0.25, 0.25], 0.5)
    >>> conic_form(prob)
    (None, 0.5)
    """
    if cost not in ("linear", "squared"):
        raise InputError(f"cost must be 'linear' or 'squared', got {cost!r}")
    if cost == "linear":
        if eps is not None:
            raise InputError("eps is only an option of cost='squared' (the problem holds its own eps)")
        return problem.cone_rows(), float(problem.eps)
    aff = problem.affine_residuals()
    if aff is None or problem.cone_rows() is not None:
        raise InputError(f"cost='squared' needs a problem whose residual is affine in w; "
                         f"{type(problem).__name__} has none")
    e = float(problem.eps) if eps is None else positive_float(eps, "eps", allow_zero=True)
    F, g, start = aff
    F = sp.csr_matrix(F, dtype=np.float64)
    n = len(start) - 1
    cones = ConeRows(F=F, g=np.asarray(g, np.float64), start=np.asarray(start, np.int64),
                     h=sp.csr_matrix((n, F.shape[1])), k=np.full(n, e * e), owner=np.arange(n, dtype=np.int64),
                     power=2)
    return cones, e


def kslack(problem: LinearResidualProblem, k=0.1, backend: str = "auto", tol: float = 1e-7,
           tie_rtol: float = 1e-6, warm: bool = True, verify: str = "raise", verify_rtol: float = 1e-4,
           max_rounds: int | None = None, threads: int = 1, solver_options: dict | None = None,
           keep_w: bool = False, working_set="auto", seed: int = 0, early_stop: bool = True,
           progress: Callable[[KSlackRound, np.ndarray], None] | None = None, cost: str = "linear",
           eps: float | None = None) -> KSlackResult:
    """Remove outliers from ``problem`` by K-slack (Alg. 1): one LP (10) (or SOCP) per round.

    Parameters
    ----------
    problem : LinearResidualProblem
        E.g. :class:`fitmatch.LineFit` or :class:`fitmatch.Homography`.
    k : int, float or "all"
        K >= 1 (an int up to N), a fraction in (0, 1] of the initial N (rounded up), or
        "all" (= N, the L1 method). Fixed for the run, capped at the data left.
    backend : {"auto", "highs-simplex", "highs-ipm", "clarabel"}
        LP solver (see :mod:`fitmatch.engines.lp`). Cone programs (``cost="squared"`` or a
        problem with cone rows) always use Clarabel ("auto" or "clarabel").
    tol : float in (0, 1e-3]
        A slack counts as positive above ``tol`` (the LP's own, normalised units; squared units
        with ``cost="squared"``): a numerical zero, not a tolerance of the fit; the run stops
        when no slack is positive.
    tie_rtol : float in [0, 1)
        Slacks >= ``s^K (1 - tie_rtol)`` tie with ``s^K`` and join O.
    warm : bool
        Re-solve from the kept basis (HiGHS) after each removal.
    verify : {"raise", "warn", "off"}
        Check at the end that the model fits every inlier: residual <= eps (1 + verify_rtol).
    max_rounds : int >= 1, optional
        Stop (with SolverError) after this many LPs; default N + 1.
    threads : int in 1..1024
        Solver threads. HiGHS fixes its thread count at the first solve of a process, so
        a later call asking for another count with a HiGHS backend is an ``InputError``.
    solver_options : dict, optional
        Passed to the LP engine (HiGHS option names, or Clarabel settings); an unknown key or
        a value the backend refuses is an ``InputError``
        (:func:`~fitmatch.engines.lp.check_solver_options`).
    working_set : bool or "auto"
        Solve every LP on a working set grown until it is exact (see
        :class:`fitmatch.engines.lp.KSlackLP`); same optima, much faster on large N.
        "auto": on when N >= 1000 and K <= N / 4. When the
        problem declares local variable blocks (``problem.local_blocks()``, e.g. SfM points)
        the working set is a set of blocks (see :class:`~fitmatch.engines.lp.KSlackLP`).
        Cone programs: only the block working set (``norm="l2"`` SfM), same "auto" rule.
    seed : int in 0..2**63-1
        Seed of the initial working set.
    early_stop : bool
        Skip the final LP when the current w already fits every datum left within ``tol``
        (exact: that LP's optimum is 0 and w attains it); see ``KSlackResult.certified``.
    keep_w : bool
        Store every round's solution vector in ``rounds[i].w``.
    progress : callable, optional
        Called as ``progress(round_record, alive)`` after every LP (alive: bool (N,)).
    cost : {"linear", "squared"}
        "linear": the problem's own rows (LP (10); SOCP for a problem with cone rows such as
        ``norm="l2"``). "squared": ``f_i(w)^2 <= eps^2 + s_i`` in (10b), one rotated cone per
        datum, for problems whose residual is affine in w (``problem.affine_residuals()``).
    eps : float, optional
        ``cost="squared"`` only: the tolerance (>= 0, default ``problem.eps``). ``eps=0`` is the
        paper's setting of the equivalence with the least-squares max-min (12): then only an
        exactly interpolated subset has a zero optimum, so Algorithm 1 removes data until the
        rest fit exactly.

    Returns
    -------
    KSlackResult

    Order invariance: the LP is solved on the data in a canonical order
    (:func:`~fitmatch.problems.base.canonical_data_order`, a function of the data's rows only),
    so the same data given in any order give the same inliers (mapped back to the caller's
    order) with every LP backend. The problems normalise their coordinates: a power-of-two
    scaling, or a translation that moves the data exactly, gives the same LP bit for bit; other
    similarities the same LP up to rounding (tests/test_invariance.py).
    Cone programs (``norm="l2"``, ``cost="squared"``) are solved in the caller's order.

    Raises
    ------
    InputError
        Any argument outside its documented type or range (``k``, ``tol``, ``tie_rtol``,
        ``backend``, ``verify``, ``max_rounds``, ``threads``, ``seed``, ``solver_options``,
        ``progress``, ``cost``, ``eps``, the bools), naming it; ``cost="squared"`` on a problem
        without an affine residual.
    SolverError
        The LP solver failed; no model fits the data left within eps (a single datum alone,
        or data that each take all the rest with them as dependent removals), after the
        all-tied rule of the module docstring; ``max_rounds`` reached; or the final model
        does not fit its inliers within eps.

    Examples
    --------
    >>> import numpy as np, fitmatch
    >>> x = np.linspace(0, 1, 10); y = 2 * x + 1 + 0.005 * (-1) ** np.arange(10); y[3] += 5
    >>> res = fitmatch.kslack(fitmatch.LineFit(x, y, 0.01), k=0.2)
    >>> np.flatnonzero(~res.inliers).tolist(), res.n_lps, res.certified, bool(res.max_inlier_residual <= 0.01)
    ([3], 1, True, True)
    """
    if not isinstance(problem, LinearResidualProblem):
        raise InputError(f"problem must be a LinearResidualProblem, got {type(problem).__name__}")
    n = int(problem.n_data)
    kk = resolve_k(k, n)
    tol = real_in_range(tol, "tol", low=0.0, high=MAX_TOL, low_open=True)
    tie_rtol = real_in_range(tie_rtol, "tie_rtol", low=0.0, high=1.0, high_open=True)
    verify_rtol = positive_float(verify_rtol, "verify_rtol", allow_zero=True)
    if verify not in ("raise", "warn", "off"):
        raise InputError(f"verify must be 'raise', 'warn' or 'off', got {verify!r}")
    max_rounds = n + 1 if max_rounds is None else positive_int(max_rounds, "max_rounds")
    threads = check_threads(threads)
    seed = check_seed(seed)
    progress = optional_callable(progress, "progress")
    warm, keep_w, early_stop = (check_bool(v, nm) for v, nm in ((warm, "warm"), (keep_w, "keep_w"),
                                                                 (early_stop, "early_stop")))
    if backend != "auto":
        check_choice(backend, "backend", BACKENDS)
    t_start = time.perf_counter()
    if isinstance(working_set, str) and working_set == "auto":
        working_set = n >= 1000 and 4 * kk <= n
    elif not isinstance(working_set, (bool, np.bool_)):
        raise InputError(f"working_set must be True, False or 'auto', got {working_set!r}")
    cones, eps_used = conic_form(problem, cost, eps)
    solver_options = check_solver_options(solver_options, "clarabel" if cones is not None else backend)
    lb, ub = problem.var_bounds()
    order = np.arange(n, dtype=np.int64)   # LP datum j is the caller's datum order[j]; rank maps back
    rank = order
    if cones is not None:
        if backend not in ("auto", "clarabel"):
            raise InputError(f"backend must be 'auto' or 'clarabel' for a cone program, got {backend!r}")
        blocks = problem.local_blocks() if cost == "linear" else None
        if blocks is None and working_set is True:
            raise InputError("working_set=True for a cone program needs a problem with local variable blocks "
                             "(e.g. KnownRotationSfM)")
        working_set = bool(working_set) and blocks is not None
        cone_lp_rows = None if cost == "squared" else problem.rows()

        def make_engine(ws):
            eng = KSlackSOCP(cones, n, k=kk, rows=cone_lp_rows, lb=lb, ub=ub, threads=threads,
                             solver_options=solver_options, working_set=ws, seed=seed,
                             blocks=blocks if ws else None)
            eng.block_guess = getattr(problem, "local_guess", None)
            return eng
    else:
        # the LP sees the data in a canonical order (a function of their rows only): the same data
        # in another order give the same LP, hence the same simplex vertex and the same inliers
        rows = problem.rows()
        order = canonical_data_order(rows, n)
        rank = np.empty(n, dtype=np.int64)
        rank[order] = np.arange(n)
        blocks = problem.local_blocks()
        if blocks is not None:
            blocks = (blocks[0], np.asarray(blocks[1])[order])
        lp_owner = rank[np.asarray(rows.owner, dtype=np.int64)]
        guess = getattr(problem, "local_guess", None)

        def make_engine(ws):
            eng = KSlackLP(rows.A, rows.b, lp_owner, n, k=kk, lb=lb, ub=ub, backend=backend, warm=warm,
                           threads=threads, solver_options=solver_options, working_set=ws, seed=seed,
                           blocks=blocks)
            eng.block_guess = None if guess is None else (lambda w, blk, alive_lp: guess(w, blk, alive_lp[rank]))
            return eng
    lp = make_engine(working_set)
    alive = np.ones(n, dtype=bool)
    rounds: list[KSlackRound] = []
    certified = False
    while True:
        if len(rounds) >= max_rounds:
            raise SolverError(f"kslack did not terminate within max_rounds={max_rounds} LPs")
        k_eff = min(kk, int(alive.sum()))
        if k_eff != lp.k:
            lp.set_k(k_eff)
        sol = lp.solve()
        opos = potential_outlier_set(sol.slack, k_eff, tol, tie_rtol)
        O = np.sort(order[sol.data[opos]])
        after, dependent = with_dependent_removals(problem, alive, O)
        chosen, tie_lps = O, 0
        if len(O) and not after.any():
            # (6) would leave no datum (every datum left ties, or has positive slack with fewer than
            # K of them): remove the one datum whose removal leaves the smallest optimum instead
            chosen, tie_lps = all_tie_choice(problem, alive, sol.data[opos], order, rank, kk, tol, make_engine)
            after, dependent = with_dependent_removals(problem, alive, chosen)
        alive = after
        removed = np.sort(np.r_[chosen, dependent]).astype(np.int64)
        rec = KSlackRound(index=len(rounds), n_data=len(sol.data), k=k_eff, objective=sol.objective,
                          potential_outliers=O.astype(np.int64), removed=removed,
                          dependent=np.sort(dependent), seconds=sol.seconds, iterations=sol.iterations,
                          backend=sol.backend, warm=sol.warm, update_seconds=sol.update_seconds,
                          w=sol.w.copy() if keep_w else None, n_inner=sol.n_inner,
                          n_start=sol.n_start, n_active=sol.n_active, tie_break_lps=tie_lps)
        rounds.append(rec)
        if progress is not None:
            progress(rec, alive.copy())
        if len(O) == 0:
            break
        lp.remove(rank[removed])
        if early_stop and float(lp.row_max(sol.w, rank[np.flatnonzero(alive)]).max()) <= tol:
            certified = True  # the next LP's optimum is 0 and sol.w attains it
            break
    w_final = lp.reported_w(sol.w)      # the block working set's central completion (else sol.w)
    model = problem.model_from_vector(w_final)
    res = np.asarray(problem.vector_residuals(w_final), dtype=np.float64)
    worst = float(res[alive].max()) if alive.any() else 0.0
    # squared cost: the run ends with f_i^2 <= eps^2 + tol for every datum left
    limit = (eps_used if cost == "linear" else math.sqrt(eps_used ** 2 + tol)) * (1.0 + verify_rtol)
    if verify != "off" and not worst <= limit:
        bad = np.flatnonzero(alive & ~(res <= limit))
        msg = (f"kslack: the final model does not fit {len(bad)} returned inlier(s) within eps={eps_used} "
               f"(worst residual {worst:.6g}, e.g. datum {int(bad[0])}); the LP solution is inaccurate")
        if verify == "raise":
            raise SolverError(msg)
        import warnings

        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    return KSlackResult(inliers=alive, model=model, w=w_final, rounds=rounds, n_lps=len(rounds), k=kk,
                        max_inlier_residual=worst, seconds=time.perf_counter() - t_start,
                        certified=certified)
