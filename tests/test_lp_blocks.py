"""The engine's block working set (local variable blocks, e.g. SfM points): exact per round
against an independent full LP, minimal completions, Theorem A.1, reproducibility, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

import fitmatch
from fitmatch.algorithms.kslack import potential_outlier_set, resolve_k
from fitmatch.datasets.sfm import synthetic_scene
from fitmatch.engines.lp import KSlackLP
from fitmatch.errors import InputError
from fitmatch.problems.sfm import KnownRotationSfM

EPS = 1.0


def _sfm(seed, C=6, P=60, frac=0.15, views=(3, 6)):
    scene, out = synthetic_scene(C, P, noise=0.3, outlier_fraction=frac, skew=2.0, seed=seed, views=views)
    return scene, out, KnownRotationSfM(scene.obs, scene.K, scene.R, EPS, (0.1, 100.0))


def _full_value(rows, data, k):
    """(10) on ``data`` only, built independently and solved by scipy's HiGHS IPM."""
    sel = np.isin(rows.owner, data)
    A = rows.A[sel]
    b = rows.b[sel]
    owner = np.searchsorted(data, rows.owner[sel])
    cols = np.flatnonzero(np.asarray(abs(A).sum(axis=0)).ravel() > 0)
    A = A[:, cols]
    n, (R, d) = len(data), A.shape
    E = sp.csr_matrix((-np.ones(R), (np.arange(R), owner)), shape=(R, n))
    top = sp.hstack([A, E, sp.csr_matrix((R, n + 1))])
    link = sp.hstack([sp.csr_matrix((n, d)), sp.identity(n), -sp.identity(n), -np.ones((n, 1))])
    c = np.r_[np.zeros(d + n), np.ones(n), k]
    bounds = [(None, None)] * d + [(0, None)] * (2 * n) + [(None, None)]
    r = linprog(c, A_ub=sp.vstack([top, link], format="csr"), b_ub=np.r_[b, np.zeros(n)], bounds=bounds,
                method="highs-ipm")
    assert r.status == 0
    return r.fun


def _engine(prob, k, **attrs):
    rows = prob.rows()
    lp = KSlackLP(rows.A, rows.b, rows.owner, prob.n_data, k=k, backend="clarabel", working_set=True,
                  blocks=prob.local_blocks())
    lp.block_guess = prob.local_guess
    for name, value in attrs.items():
        setattr(lp, name, value)
    return lp


def _rounds(lp, prob, k, max_rounds=40):
    """Algorithm 1 driven on the engine (with the SfM dependent removals)."""
    out = []
    alive = np.ones(prob.n_data, bool)
    for _ in range(max_rounds):
        kk = min(k, int(alive.sum()))
        lp.set_k(kk)
        lp.pass_log = []
        sol = lp.solve()
        out.append((sol, list(lp.pass_log)))
        O = sol.data[potential_outlier_set(sol.slack, kk, 1e-7, 1e-6)]
        if len(O) == 0:
            break
        alive[O] = False
        dep = prob.dependent_removals(alive)
        alive[dep] = False
        lp.remove(np.r_[O, dep].astype(np.int64))
    return out


@pytest.mark.parametrize("seed,k", [(0, 1), (1, 0.1), (2, 0.1), (0, "all"), (3, 1)])
def test_every_round_equals_the_full_lp(seed, k):
    _, _, prob = _sfm(seed)
    kk = resolve_k(k, prob.n_data)
    lp = _engine(prob, kk, ws_init_fraction=0.1, ws_min_blocks=8, ws_add_blocks=8)
    rounds = _rounds(lp, prob, kk)
    rows = prob.rows()
    assert any(sol.n_active < len(sol.data) for sol, _ in rounds)   # the working set was used
    assert any(sol.n_inner > 1 for sol, _ in rounds)
    for sol, log in rounds:
        ref = _full_value(rows, sol.data, min(kk, len(sol.data)))
        assert sol.objective == pytest.approx(ref, rel=1e-6, abs=1e-6)
        # the completed w attains it on ALL alive data (the value of (10) at w)
        assert _value_at(sol, kk) == pytest.approx(ref, rel=1e-6, abs=1e-6)
        assert len(log) == sol.n_inner
        # exactness certificate: every datum outside the last W is within alpha
        assert log[-1].get("violating_blocks", 0) == 0


def _value_at(sol, k):
    """min over alpha of K alpha + sum (s_i - alpha)_+ at the tight slacks: (10)'s value at w."""
    s = np.sort(sol.slack)[::-1]
    kk = min(k, len(s))
    return float(s[:kk].sum())


@pytest.mark.parametrize("backend,drop", [("clarabel", True), ("highs", False)])
def test_completion_variants_are_exact(backend, drop):
    _, _, prob = _sfm(4, P=50)
    kk = resolve_k(0.1, prob.n_data)
    lp = _engine(prob, kk, ws_complete_backend=backend, ws_drop=drop, ws_init_fraction=0.1, ws_min_blocks=8)
    lp.block_guess = None     # every completion by the LP
    rows = prob.rows()
    for sol, _ in _rounds(lp, prob, kk):
        assert sol.objective == pytest.approx(_full_value(rows, sol.data, min(kk, len(sol.data))), rel=1e-6, abs=1e-6)


def test_complete_blocks_minimises_each_blocks_largest_row():
    """Per block, the completion attains min over its 3 coordinates of its largest row (or <= 0),
    checked against one scipy linprog per block."""
    scene, _, prob = _sfm(5, P=20)
    rows = prob.rows()
    lp = _engine(prob, 5)
    rng = np.random.default_rng(0)
    w = rng.normal(size=prob.n_vars)
    w[prob.cam_col[prob.cam_col >= 0][:, None] + np.arange(3)] = 0.0
    from fitmatch.problems.sfm import to_gauge
    X, T = to_gauge(scene.points, scene.t, scene.R)
    w[prob.n_vars - 3 * (prob.n_cameras - 1):] = prob.vector_from(X, T)[prob.n_vars - 3 * (prob.n_cameras - 1):]
    blocks = np.arange(prob.n_points)
    data = np.arange(prob.n_data)
    for be in ("minmax", "highs", "clarabel"):
        lp.ws_complete_backend = be
        lp.ws_complete_chunk = 7
        wc = lp.complete_blocks(w, blocks, data)
        g = rows.A @ wc - rows.b
        for p in range(prob.n_points):
            r = np.isin(rows.owner, np.flatnonzero(prob.point == p))
            cols = prob.point_col[p] + np.arange(3)
            Ap = rows.A[r][:, cols].toarray()
            rhs = rows.b[r] - rows.A[r] @ np.where(np.isin(np.arange(prob.n_vars), cols), 0.0, w)
            ref = linprog([0, 0, 0, 1.0], A_ub=np.c_[Ap, -np.ones(len(Ap))], b_ub=rhs,
                          bounds=[(None, None)] * 4, method="highs")
            assert ref.status == 0
            got = g[r].max()
            assert got <= max(ref.fun, 0.0) + 1e-6 * max(1.0, abs(ref.fun))
            if be != "clarabel":      # z free: the deepest point
                assert got == pytest.approx(ref.fun, rel=1e-6, abs=1e-6)
        # the other variables are untouched
        others = np.setdiff1d(np.arange(prob.n_vars), np.concatenate([prob.point_col[:, None] + np.arange(3)]).ravel())
        np.testing.assert_array_equal(wc[others], w[others])


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("k", [2, 0.1])
def test_kslack_with_blocks_theorem_a1_and_contract(seed, k):
    scene, out, prob = _sfm(seed, C=5, P=40, views=(3, 5))
    res = fitmatch.kslack(prob, k=k, working_set=True, backend="clarabel")
    ref = fitmatch.kslack(prob, k=k, working_set=False, backend="clarabel")
    assert res.rounds[0].objective == pytest.approx(ref.rounds[0].objective, rel=1e-6, abs=1e-6)
    m = res.model
    assert np.all(m.errors[res.inliers] <= EPS * (1 + 1e-6))
    assert np.all((m.depths[res.inliers] >= 0.1 * (1 - 1e-6)) & (m.depths[res.inliers] <= 100 * (1 + 1e-6)))
    checked = 0
    rows = prob.rows()
    for r in res.rounds:
        if len(r.potential_outliers) >= r.k:
            checked += 1
            # Theorem A.1: O alone cannot be fitted within eps (positive L-inf optimum)
            sel = np.isin(rows.owner, r.potential_outliers)
            A = rows.A[sel].toarray()
            A = A[:, np.abs(A).sum(axis=0) > 0]
            lpr = linprog(np.r_[np.zeros(A.shape[1]), 1.0], A_ub=np.c_[A, -np.ones(len(A))], b_ub=rows.b[sel],
                          bounds=[(None, None)] * A.shape[1] + [(0, None)], method="highs")
            assert lpr.status == 0 and lpr.fun > 1e-7
    assert checked >= 1
    gross = out & (scene.reprojection_errors() >= 10.0)
    counts = np.bincount(prob.point[res.inliers], minlength=prob.n_points)
    assert np.all(counts[prob.point[res.inliers & gross]] == 2)  # only 2-view points can hide one


def test_block_working_set_reproducible():
    _, _, prob = _sfm(6)
    a = fitmatch.kslack(prob, k=0.1, working_set=True, backend="clarabel", seed=3)
    b = fitmatch.kslack(prob, k=0.1, working_set=True, backend="clarabel", seed=3)
    np.testing.assert_array_equal(a.inliers, b.inliers)
    np.testing.assert_array_equal(a.w, b.w)
    assert [r.objective for r in a.rounds] == [r.objective for r in b.rounds]


def test_local_blocks_contract_and_bad_input():
    _, _, prob = _sfm(0, P=10)
    vb, db = prob.local_blocks()
    rows = prob.rows()
    A = rows.A.tocoo()
    assert np.all((vb[A.col] == -1) | (vb[A.col] == db[rows.owner[A.row]]))
    assert fitmatch.LineFit(np.arange(5.0), np.arange(5.0), 0.1).local_blocks() is None
    with pytest.raises(InputError, match="blocks must be"):
        KSlackLP(rows.A, rows.b, rows.owner, prob.n_data, k=2, blocks=(vb[:-1], db))
    with pytest.raises(InputError, match="integer"):
        KSlackLP(rows.A, rows.b, rows.owner, prob.n_data, k=2, blocks=(vb.astype(float), db))
    bad = db.copy()
    bad[0] = (bad[0] + 1) % prob.n_points          # datum 0's rows touch another block's point
    with pytest.raises(InputError, match="datum 0"):
        KSlackLP(rows.A, rows.b, rows.owner, prob.n_data, k=2, blocks=(vb, bad))
    with pytest.raises(InputError, match=">= -1"):
        KSlackLP(rows.A, rows.b, rows.owner, prob.n_data, k=2, blocks=(vb, np.full_like(db, -2)))


def test_lp_arrays_row_max_and_completion_match_scipy_slicing():
    """The LP matrix, row maxima and completion right-hand sides are assembled from the CSR
    arrays directly; they must equal the same objects built by scipy slicing."""
    rng = np.random.default_rng(5)
    _, _, prob = _sfm(5, P=30)
    rows = prob.rows()
    lp = _engine(prob, 3)
    data = np.sort(rng.choice(prob.n_data, prob.n_data // 3, replace=False))
    M, row_ub, *_ = lp._lp_arrays(data)
    A, b, loc = lp.submatrix(data)
    R, n, d = A.shape[0], len(data), lp.n_vars
    E = sp.csr_matrix((-np.ones(R), (np.arange(R), loc)), shape=(R, n))
    ref = sp.vstack([sp.hstack([A, E, sp.csr_matrix((R, n + 1))]),
                     sp.hstack([sp.csr_matrix((n, d)), sp.identity(n), -sp.identity(n), -np.ones((n, 1))])])
    assert abs(M - ref).max() == 0 and M.shape == ref.shape
    assert np.array_equal(row_ub, np.r_[b, np.zeros(n)])
    w = rng.normal(size=d)
    for sub in (data, data[:3]):          # both row_max paths (full product / slicing)
        g = A @ w - b if sub is data else lp.submatrix(sub)[0] @ w - lp.submatrix(sub)[1]
        st = np.r_[0, np.cumsum(lp._counts[sub])[:-1]]
        assert np.allclose(lp.row_max(w, sub), np.maximum.reduceat(g, st))
    assert rows.A.shape[0] == lp._A.shape[0]


@pytest.mark.parametrize("seed,k", [(0, 1), (2, 0.1)])
def test_deferred_central_completion_reported_w(seed, k):
    """ws_defer_central postpones the central completion of blocks far below alpha to
    reported_w: same LP, same O, and reported_w(w) is the non-deferred w."""
    _, _, prob = _sfm(seed, P=80)
    kk = resolve_k(k, prob.n_data)
    sols = {}
    for defer in (False, True):
        lp = _engine(prob, kk, ws_init_fraction=0.1, ws_min_blocks=8, ws_add_blocks=8, ws_defer_central=defer)
        sols[defer] = (lp.solve(), lp)
    (sa, lpa), (sb, lpb) = sols[False], sols[True]
    assert lpb.n_deferred_central > 0 and lpa.n_deferred_central == 0
    assert sa.objective == sb.objective
    oa = sa.data[potential_outlier_set(sa.slack, kk, 1e-7, 1e-6)]
    ob = sb.data[potential_outlier_set(sb.slack, kk, 1e-7, 1e-6)]
    np.testing.assert_array_equal(oa, ob)
    assert not np.array_equal(sa.w, sb.w)                       # something was deferred
    np.testing.assert_allclose(lpb.reported_w(sb.w), sa.w, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(lpa.reported_w(sa.w), sa.w)   # nothing pending: unchanged


def test_minmax_completion_fallbacks_generic_blocks():
    """Generic blocks (no SfM): the compiled completion equals a scipy per-block min-max LP where
    it certifies; unbounded blocks and blocks with bounded variables go to HiGHS (counted)."""
    rng = np.random.default_rng(3)
    nb, nvb, ng = 12, 3, 2                       # 12 blocks of 3 variables, 2 global variables
    d = nb * nvb + ng
    vb = np.r_[np.repeat(np.arange(nb), nvb), [-1] * ng]
    rows, owner, dblock = [], [], []
    for b in range(nb):
        for _ in range(1 if b in (0, 1) else 3):   # blocks 0, 1: one datum with one row -> unbounded
            i = len(dblock)
            dblock.append(b)
            for _ in range(1 if b in (0, 1) else int(rng.integers(1, 3))):
                a = np.zeros(d)
                a[b * nvb:(b + 1) * nvb] = rng.normal(size=nvb)
                a[nb * nvb:] = rng.normal(size=ng)
                pair = [a] if b in (0, 1) else [a, -a + 0.1 * rng.normal(size=d) * (a != 0)]
                for row in pair:                    # +- pairs (like |.| rows): bounded below
                    rows.append(row)
                    owner.append(i)
    A = sp.csr_matrix(np.array(rows))
    bvec = rng.normal(size=len(rows))
    lb = np.full(d, -np.inf)
    lb[2 * nvb] = -0.5                          # block 2 has a bounded variable
    lp = KSlackLP(A, bvec, np.array(owner), len(dblock), k=1, lb=lb, backend="clarabel", working_set=True,
                  blocks=(vb, np.array(dblock)))
    w = rng.normal(size=d)
    wc = lp.complete_blocks(w, np.arange(nb), np.arange(len(dblock)))
    assert lp.n_minmax_fallback == 3 and lp.n_minmax == nb - 3
    g = A @ wc - bvec
    owner = np.array(owner)
    for b in range(nb):
        r = np.isin(owner, np.flatnonzero(np.array(dblock) == b))
        cols = np.arange(b * nvb, (b + 1) * nvb)
        Ab = A[r][:, cols].toarray()
        rhs = bvec[r] - A[r][:, nb * nvb:] @ w[nb * nvb:]
        bounds = [(lb[c] if np.isfinite(lb[c]) else None, None) for c in cols] + [(None, None)]
        ref = linprog(np.r_[np.zeros(nvb), 1.0], A_ub=np.c_[Ab, -np.ones(len(Ab))], b_ub=rhs, bounds=bounds,
                      method="highs")
        if b in (0, 1):
            assert ref.status == 3                 # unbounded below: HiGHS retried with z >= 0
            assert g[r].max() <= 1e-7
        else:
            assert ref.status == 0
            assert g[r].max() == pytest.approx(ref.fun, rel=1e-9, abs=1e-9)
    np.testing.assert_array_equal(wc[nb * nvb:], w[nb * nvb:])
