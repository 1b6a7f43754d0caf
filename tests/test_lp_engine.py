"""The LP engine of (10): warm == cold, backends agree, tight slacks, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

import fitmatch
from fitmatch.algorithms.kslack import potential_outlier_set
from fitmatch.engines.lp import BACKENDS, KSlackLP, choose_backend
from fitmatch.errors import InputError, SolverError

from _kslack_helpers import homography_data, line_data


def _scipy_kslack_value(A, b, owner, n, k):
    """(10) itself via scipy linprog (independent build): vars [w, s, beta, alpha free]."""
    A = sp.csr_matrix(A)
    R, d = A.shape
    E = sp.csr_matrix((-np.ones(R), (np.arange(R), owner)), shape=(R, n))
    top = sp.hstack([A, E, sp.csr_matrix((R, n)), sp.csr_matrix((R, 1))])
    link = sp.hstack([sp.csr_matrix((n, d)), sp.identity(n), -sp.identity(n), -np.ones((n, 1))])
    G = sp.vstack([top, link], format="csr")
    c = np.r_[np.zeros(d + n), np.ones(n), k]
    bounds = [(None, None)] * d + [(0, None)] * (2 * n) + [(None, None)]
    r = linprog(c, A_ub=G, b_ub=np.r_[b, np.zeros(n)], bounds=bounds, method="highs-ipm")
    assert r.status == 0
    return r.fun


def _run(lp, k, rounds=20):
    out = []
    for _ in range(rounds):
        sol = lp.solve()
        out.append(sol)
        O = potential_outlier_set(sol.slack, min(k, len(sol.data)), 1e-7, 1e-6)
        if len(O) == 0:
            break
        lp.remove(sol.data[O])
    return out


@pytest.mark.parametrize("seed", range(3))
def test_objective_matches_independent_formulation(seed):
    src, dst, _ = homography_data(40, 0.25, 2.0, seed)
    rows = fitmatch.Homography(src, dst, 2.0).rows()
    for k in (1, 5, 40):
        lp = KSlackLP(rows.A, rows.b, rows.owner, 40, k=k, backend="highs-simplex")
        sol = lp.solve()
        ref = _scipy_kslack_value(rows.A, rows.b, rows.owner, 40, k)
        assert sol.objective == pytest.approx(ref, rel=1e-6, abs=1e-9)
        assert sol.topk_objective == pytest.approx(ref, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("seed", range(3))
def test_warm_resolve_equals_cold(seed):
    src, dst, _ = homography_data(150, 0.2, 2.0, seed)
    rows = fitmatch.Homography(src, dst, 2.0).rows()
    warm = _run(KSlackLP(rows.A, rows.b, rows.owner, 150, k=15, backend="highs-simplex", warm=True), 15)
    cold = _run(KSlackLP(rows.A, rows.b, rows.owner, 150, k=15, backend="highs-simplex", warm=False), 15)
    assert len(warm) == len(cold) >= 2
    assert any(s.warm for s in warm[1:]) and not any(s.warm for s in cold)
    for a, c in zip(warm, cold):
        assert a.objective == pytest.approx(c.objective, rel=1e-7, abs=1e-9)
        assert np.array_equal(a.data, c.data)


@pytest.mark.parametrize("seed", range(2))
def test_all_backends_agree(seed):
    """Every backend reaches the same optimum of the same LPs (the reference run's rounds
    replayed; the optimal w need not be unique, so O may differ between backends)."""
    x, y, _ = line_data(60, 0.3, 0.05, seed)
    src, dst, _ = homography_data(60, 0.2, 2.0, seed)
    for p in (fitmatch.LineFit(x, y, 0.05), fitmatch.Homography(src, dst, 2.0)):
        ref = fitmatch.kslack(p, k=6, backend="highs-simplex")
        assert ref.n_lps >= 2
        rows = p.rows()
        for be in BACKENDS:
            lp = KSlackLP(rows.A, rows.b, rows.owner, p.n_data, k=6, backend=be)
            for rec in ref.rounds:
                sol = lp.solve()
                assert sol.backend == be
                assert sol.objective == pytest.approx(rec.objective, rel=1e-6, abs=1e-7), (be, rec.index)
                assert sol.topk_objective == pytest.approx(rec.objective, rel=1e-5, abs=1e-6), (be, rec.index)
                lp.remove(rec.removed)
        auto = fitmatch.kslack(p, k=6, backend="auto")
        assert auto.rounds[0].objective == pytest.approx(ref.rounds[0].objective, rel=1e-6)


def test_tight_slacks_and_bounds():
    # two data, one row each: w <= 1 + s0, -w <= -3 + s1; bounds 0 <= w <= 2
    A = sp.csr_matrix(np.array([[1.0], [-1.0]]))
    lp = KSlackLP(A, np.array([1.0, -3.0]), np.array([0, 1]), 2, k=2, lb=np.array([0.0]), ub=np.array([2.0]))
    sol = lp.solve()
    assert sol.objective == pytest.approx(2.0)
    assert sol.slack.sum() == pytest.approx(2.0) and np.all(sol.slack >= 0)
    assert 1.0 - 1e-9 <= sol.w[0] <= 2.0 + 1e-9
    # K larger than the data left is the L1 problem (alpha >= 0 keeps it bounded)
    lp.remove([0])
    lp.set_k(2)
    sol = lp.solve()
    assert sol.objective == pytest.approx(1.0) and sol.w[0] == pytest.approx(2.0)


def test_choose_backend_and_auto_records():
    assert choose_backend(10) == "highs-simplex"
    assert choose_backend(10 ** 7) == "clarabel"


def test_engine_bad_input():
    A = sp.csr_matrix(np.ones((2, 1)))
    with pytest.raises(InputError, match="rows"):
        KSlackLP(A, np.ones(3), np.array([0, 1]), 2, k=1)
    with pytest.raises(InputError, match="owner"):
        KSlackLP(A, np.ones(2), np.array([0, 5]), 2, k=1)
    with pytest.raises(InputError, match="datum 1 has none"):
        KSlackLP(A, np.ones(2), np.array([0, 0]), 2, k=1)
    with pytest.raises(InputError, match="finite"):
        KSlackLP(A, np.array([1.0, np.inf]), np.array([0, 1]), 2, k=1)
    with pytest.raises(InputError, match="k must"):
        KSlackLP(A, np.ones(2), np.array([0, 1]), 2, k=0)
    with pytest.raises(InputError, match="backend"):
        KSlackLP(A, np.ones(2), np.array([0, 1]), 2, k=1, backend="gurobi")
    lp = KSlackLP(A, np.ones(2), np.array([0, 1]), 2, k=1)
    lp.remove([0])
    with pytest.raises(InputError, match="already removed"):
        lp.remove([0])
    with pytest.raises(InputError, match="0..1"):
        lp.remove([7])


def test_solver_failure_raises():
    x, y, _ = line_data(100, 0.3, 0.05, 1)
    rows = fitmatch.LineFit(x, y, 0.05).rows()
    lp = KSlackLP(rows.A, rows.b, rows.owner, 100, k=10, backend="highs-simplex",
                  solver_options={"simplex_iteration_limit": 1})
    with pytest.raises(SolverError, match="status"):
        lp.solve()
    lp = KSlackLP(rows.A, rows.b, rows.owner, 100, k=10, backend="clarabel", solver_options={"max_iter": 1})
    with pytest.raises(SolverError, match="Clarabel"):
        lp.solve()


@pytest.mark.parametrize("be", ["highs-simplex", "clarabel"])
def test_working_set_is_exact(be):
    src, dst, _ = homography_data(400, 0.2, 2.0, 3)
    rows = fitmatch.Homography(src, dst, 2.0).rows()
    full = _run(KSlackLP(rows.A, rows.b, rows.owner, 400, k=40, backend=be), 40)
    ws = _run(KSlackLP(rows.A, rows.b, rows.owner, 400, k=40, backend=be, working_set=True), 40)
    assert len(full) == len(ws) >= 2
    assert any(s.n_active < len(s.data) for s in ws) and any(s.n_inner > 1 for s in ws)
    for a, c in zip(full, ws):
        assert c.objective == pytest.approx(a.objective, rel=1e-6, abs=1e-7)
        assert c.topk_objective == pytest.approx(a.objective, rel=1e-6, abs=1e-7)
        assert np.array_equal(a.data, c.data)


@pytest.mark.parametrize("be", ["highs-simplex", "clarabel"])
@pytest.mark.parametrize("keep", [None, 0.0])
def test_working_set_trimmed_between_rounds_is_exact(be, keep):
    """Later rounds start from the previous working set's most active data (ws_keep x K, at
    least 200), filled up with the data the previous optimum violates most when removing O
    left fewer; None carries the whole set over. Every round's optimum is the full LP's."""
    src, dst, _ = homography_data(600, 0.25, 2.0, 5)
    rows = fitmatch.Homography(src, dst, 2.0).rows()
    full = _run(KSlackLP(rows.A, rows.b, rows.owner, 600, k=30, backend=be), 30)
    lp = KSlackLP(rows.A, rows.b, rows.owner, 600, k=30, backend=be, working_set=True)
    lp.ws_keep = keep
    ws = _run(lp, 30)
    assert len(full) == len(ws) >= 3
    for a, c in zip(full, ws):
        assert c.objective == pytest.approx(a.objective, rel=1e-6, abs=1e-7)
        assert c.topk_objective == pytest.approx(a.objective, rel=1e-6, abs=1e-7)
        assert np.array_equal(a.data, c.data)
    starts = [c.n_start for c in ws[1:]]
    lo = [prev.n_active - (len(prev.data) - len(c.data)) for prev, c in zip(ws, ws[1:])]  # removed all in W
    hi = [prev.n_active for prev in ws[:-1]]
    if keep is None:                    # nothing trimmed: the previous set minus the removed data
        assert all(a <= st <= b for a, st, b in zip(lo, starts, hi))
    else:                               # trimmed to, or filled up to, exactly the keep size
        assert starts == [min(max(int(np.ceil(keep * 30)), 200), len(c.data)) for c in ws[1:]]
        assert any(st < a for st, a in zip(starts, lo))


def test_live_model_add_delete_matches_rebuild():
    """Adding and deleting data in the live HiGHS model gives the LP a fresh build gives."""
    x, y, _ = line_data(80, 0.3, 0.05, 4)
    rows = fitmatch.LineFit(x, y, 0.05).rows()
    lp = KSlackLP(rows.A, rows.b, rows.owner, 80, k=8, backend="highs-simplex")
    rng = np.random.default_rng(0)
    sets = [np.sort(rng.choice(80, m, replace=False)) for m in (30, 50, 20, 70, 80)]
    for data in sets:
        w, alpha, obj, *_ = lp._solve_highs(data, "simplex")
        fresh = KSlackLP(rows.A, rows.b, rows.owner, 80, k=8, backend="highs-simplex")
        w2, a2, obj2, *_ = fresh._solve_highs(data, "simplex")
        assert obj == pytest.approx(obj2, rel=1e-9, abs=1e-10)
        assert lp._h.getNumRow() == 3 * len(data) and lp._h.getNumCol() == 2 + 2 * len(data) + 1


@pytest.mark.parametrize("be", BACKENDS)
def test_variables_without_rows(be):
    """A variable in no row (an SfM point whose observations all left) stays solvable."""
    A = sp.csr_matrix(np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]]))
    lp = KSlackLP(A, np.array([1.0, -3.0, 1.0, 1.0]), np.array([0, 1, 2, 2]), 3, k=3, backend=be)
    sol = lp.solve()
    assert sol.objective == pytest.approx(2.0, abs=1e-7)
    assert np.all(np.isfinite(sol.w))
