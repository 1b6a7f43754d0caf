"""SparseAssignment: optimality against scipy's dense and sparse assignment solvers, flow
recycling against cold solves, and bad input."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import min_weight_full_bipartite_matching

from fitmatch.assignment import SparseAssignment
from fitmatch.errors import InputError


def dense_balanced(nl, nr, pairs, T):
    """Paper's balanced problem, built literally: square matrix padded with dummies,
    entries min(D, T) for candidates (outlier model) and T elsewhere."""
    n = max(nl, nr)
    if n == 0:
        return 0.0
    M = np.full((n, n), T, dtype=float)
    for (p, q), c in pairs.items():
        M[p, q] = min(c, T)
    r, c = linear_sum_assignment(M)
    return float(M[r, c].sum())


def sparse_mirror(nl, nr, pairs, T):
    """Independent sparse formulation solved by scipy's LAPJVsp: rows L + R', columns R + L';
    p-q (D - a shift), p-p' and q'-q at T/2, mirror q'-p' at 0 for every candidate pair."""
    rows, cols, vals = [], [], []
    shift = 1.0  # min_weight_full_bipartite_matching treats 0 as an explicit edge only if stored
    for (p, q), c in pairs.items():
        if c < T:
            rows += [p, nl + q]
            cols += [q, nr + p]
            vals += [c + shift, shift]
    for p in range(nl):
        rows.append(p); cols.append(nr + p); vals.append(T / 2 + shift)
    for q in range(nr):
        rows.append(nl + q); cols.append(q); vals.append(T / 2 + shift)
    n = nl + nr
    if n == 0:
        return 0.0
    A = csr_matrix((vals, (rows, cols)), shape=(n, n))
    r, c = min_weight_full_bipartite_matching(A)
    total = float(np.asarray(A[r, c]).sum()) - shift * n
    # sum D + T/2 (nl + nr - 2m)  ->  balanced  sum D + T (max - m)
    return total - T / 2 * (nl + nr) + T * max(nl, nr)


def random_instance(rng, nl, nr, density, T=None):
    T = float(rng.uniform(0.5, 3.0)) if T is None else T
    mask = rng.random((nl, nr)) < density
    li, ri = np.nonzero(mask)
    c = rng.uniform(0.0, 3.0, li.size)
    # some integer-valued ties
    ties = rng.random(li.size) < 0.3
    c[ties] = np.round(c[ties])
    return li, ri, c, T


def as_pairs(li, ri, c):
    return {(int(p), int(q)): float(v) for p, q, v in zip(li, ri, c)}


def test_first_call_compile_time_reported(capsys):
    t0 = time.perf_counter()
    a = SparseAssignment(3, 3, [0, 1, 2], [0, 1, 2], [0.1, 0.2, 0.3], outlier_cost=1.0)
    a.solve()
    a.update_left(0, [1], [0.0])
    a.update_right(1, [0, 2], [0.5, 0.1])
    a.solve()
    with capsys.disabled():
        print(f"\n[assignment] first call incl. numba compile/cache load: "
              f"{time.perf_counter() - t0:.2f} s")


@settings(max_examples=150, deadline=None)
@given(nl=st.integers(0, 9), nr=st.integers(0, 9), density=st.floats(0.0, 1.0),
       seed=st.integers(0, 2**31 - 1))
def test_cold_equals_dense_lsa_with_dummies(nl, nr, density, seed):
    rng = np.random.default_rng(seed)
    li, ri, c, T = random_instance(rng, nl, nr, density)
    a = SparseAssignment(nl, nr, li, ri, c, outlier_cost=T)
    cost = a.solve()
    pairs = as_pairs(li, ri, c)
    assert cost == pytest.approx(dense_balanced(nl, nr, pairs, T), abs=1e-9)
    assert a.dual_violation() <= 1e-9
    # the reported matching realises the reported cost and is one-to-one on candidates
    ml, mr = a.match_left, a.match_right
    m = ml >= 0
    assert np.all(mr[ml[m]] == np.flatnonzero(m))
    assert (mr >= 0).sum() == m.sum()
    used = sum(pairs[(p, int(ml[p]))] for p in np.flatnonzero(m))
    assert cost == pytest.approx(used + T * (max(nl, nr) - m.sum()), abs=1e-9)
    assert all(pairs[(p, int(ml[p]))] < T for p in np.flatnonzero(m))


@pytest.mark.parametrize("shape", [(30, 30), (40, 25), (15, 50), (60, 60)])
def test_cold_equals_scipy_sparse_and_dense(shape):
    rng = np.random.default_rng(sum(shape))
    nl, nr = shape
    for _ in range(10):
        li, ri, c, T = random_instance(rng, nl, nr, rng.uniform(0.02, 0.3))
        pairs = as_pairs(li, ri, c)
        cost = SparseAssignment(nl, nr, li, ri, c, outlier_cost=T).solve()
        assert cost == pytest.approx(dense_balanced(nl, nr, pairs, T), abs=1e-8)
        assert cost == pytest.approx(sparse_mirror(nl, nr, pairs, T), abs=1e-8)


def test_empty_and_no_candidates():
    assert SparseAssignment(0, 0, [], [], [], outlier_cost=1.0).solve() == 0.0
    a = SparseAssignment(4, 7, [], [], [], outlier_cost=2.5)
    assert a.solve() == pytest.approx(2.5 * 7)
    assert a.match_left.tolist() == [-1] * 4 and a.match_right.tolist() == [-1] * 7
    b = SparseAssignment(5, 0, [], [], [], outlier_cost=1.0)
    assert b.solve() == 5.0 and b.match_left.tolist() == [-1] * 5
    # every candidate at or above T is dropped: same as none
    c = SparseAssignment(2, 2, [0, 1], [0, 1], [1.0, np.inf], outlier_cost=1.0)
    assert c.solve() == 2.0 and c.n_edges == 0


def test_inputs_not_modified():
    li = np.array([0, 1]); ri = np.array([1, 0]); c = np.array([0.5, 0.25])
    a = SparseAssignment(2, 2, li, ri, c, outlier_cost=1.0)
    a.solve()
    a.update_left(0, ri, c)
    a.solve()
    assert li.tolist() == [0, 1] and ri.tolist() == [1, 0] and c.tolist() == [0.5, 0.25]


def _random_update(rng, a, pairs, nl, nr, T):
    if nl and (rng.random() < 0.5 or not nr):
        p = int(rng.integers(nl))
        qs = np.flatnonzero(rng.random(nr) < rng.uniform(0, 0.5))
        cs = rng.uniform(0, 3.0, qs.size)
        a.update_left(p, qs, cs)
        for key in [k for k in pairs if k[0] == p]:
            del pairs[key]
        pairs.update({(p, int(q)): float(v) for q, v in zip(qs, cs)})
    elif nr:
        q = int(rng.integers(nr))
        ps = np.flatnonzero(rng.random(nl) < rng.uniform(0, 0.5))
        cs = rng.uniform(0, 3.0, ps.size)
        a.update_right(q, ps, cs)
        for key in [k for k in pairs if k[1] == q]:
            del pairs[key]
        pairs.update({(int(p), q): float(v) for p, v in zip(ps, cs)})


def test_recycling_sequences_match_cold_solves():
    """Thousands of random left/right updates; after each (or each batch) solve, the
    recycled cost equals scipy on the instance tracked independently of the engine."""
    rng = np.random.default_rng(12345)
    n_checks = 0
    for trial in range(60):
        nl, nr = int(rng.integers(1, 12)), int(rng.integers(1, 12))
        li, ri, c, T = random_instance(rng, nl, nr, rng.uniform(0, 0.6))
        pairs = as_pairs(li, ri, c)
        a = SparseAssignment(nl, nr, li, ri, c, outlier_cost=T)
        a.eager = bool(trial % 2)      # re-augment inside each update, or all at solve()
        a.solve()
        for step in range(50):
            for _ in range(int(rng.integers(1, 4))):   # 1-3 updates between solves
                _random_update(rng, a, pairs, nl, nr, T)
            cost = a.solve(fallback=False)          # pure recycling, never a cold restart
            assert not a.last_stats["cold"]
            assert a.dual_violation() <= 1e-9
            a._check_invariants()
            assert cost == pytest.approx(dense_balanced(nl, nr, pairs, T), abs=1e-8), (trial, step)
            n_checks += 1
        cold = SparseAssignment(nl, nr, *map(np.array, zip(*pairs.keys())) if pairs else ([], []),
                                list(pairs.values()), outlier_cost=T).solve()
        assert cost == pytest.approx(cold, abs=1e-8)
    assert n_checks == 3000


def test_recycling_larger_instance_matches_cold():
    rng = np.random.default_rng(7)
    nl, nr, T = 300, 280, 1.0
    li, ri, c, _ = random_instance(rng, nl, nr, 0.05, T=T)
    a = SparseAssignment(nl, nr, li, ri, c, outlier_cost=T)
    a.solve()
    pairs = as_pairs(li, ri, c)
    for step in range(40):
        a.eager = step % 4 < 2
        rows = rng.choice(nl, size=int(rng.integers(1, 30)), replace=False)
        for p in rows:
            qs = rng.choice(nr, size=int(rng.integers(0, 25)), replace=False)
            cs = rng.uniform(0, 1.5, qs.size)
            a.update_left(int(p), qs, cs)
            for key in [k for k in pairs if k[0] == p]:
                del pairs[key]
            pairs.update({(int(p), int(q)): float(v) for q, v in zip(qs, cs)})
        got = a.solve(fallback=bool(step % 2))
        assert a.last_stats["cold"] == a.last_stats["fallback"]
        a._check_invariants()
        keys = np.array(list(pairs.keys()))
        cold = SparseAssignment(nl, nr, keys[:, 0], keys[:, 1], list(pairs.values()), outlier_cost=T)
        assert got == pytest.approx(cold.solve(), abs=1e-8)
        assert a.last_stats["sources"] <= len(rows) or a.last_stats["fallback"]


def test_update_many_equals_sequential_updates():
    rng = np.random.default_rng(3)
    li, ri, c, T = random_instance(rng, 40, 40, 0.2)
    a = SparseAssignment(40, 40, li, ri, c, outlier_cost=T)
    b = SparseAssignment(40, 40, li, ri, c, outlier_cost=T)
    a.solve(); b.solve()
    rows = [3, 17, 8]
    ptr = [0, 2, 2, 5]
    cols = [1, 5, 7, 9, 11]
    cs = [0.1, 0.2, 0.3, 0.4, 0.5]
    a.update_left_many(rows, ptr, cols, cs)
    for i, p in enumerate(rows):
        b.update_left(p, cols[ptr[i]:ptr[i + 1]], cs[ptr[i]:ptr[i + 1]])
    assert a.solve() == pytest.approx(b.solve(), abs=1e-12)
    a.update_right_many([0, 4], [0, 1, 3], [2, 5, 6], [0.0, 0.1, 0.2])
    b.update_right(0, [2], [0.0]); b.update_right(4, [5, 6], [0.1, 0.2])
    assert a.solve() == pytest.approx(b.solve(), abs=1e-12)


def test_updates_before_first_solve_and_cold_flag():
    a = SparseAssignment(3, 3, [0, 1], [0, 1], [0.1, 0.2], outlier_cost=1.0)
    a.update_left(2, [2], [0.3])
    a.update_right(0, [], [])
    assert a.solve() == pytest.approx(0.2 + 0.3 + 1.0)
    assert a.solve(cold=True) == pytest.approx(0.2 + 0.3 + 1.0)
    assert a.match_left.tolist() == [-1, 1, 2]


@pytest.mark.parametrize("kwargs, match", [
    (dict(cost=[-1.0, 0.5]), "cost must be >= 0"),
    (dict(cost=[np.nan, 0.5]), "NaN"),
    (dict(left_idx=[0, 5]), "left_idx has index 5"),
    (dict(right_idx=[0, -1]), "right_idx has index -1"),
    (dict(left_idx=[1, 1], right_idx=[0, 0]), "duplicate candidate pair \\(1, 0\\)"),
    (dict(outlier_cost=0.0), "outlier_cost"),
    (dict(outlier_cost=-2.0), "outlier_cost"),
    (dict(outlier_cost=np.nan), "outlier_cost"),
    (dict(cost=[0.5]), "cost must have shape"),
    (dict(left_idx=[0.5, 1]), "left_idx must contain integers"),
    (dict(n_left=-1), "n_left"),
])
def test_bad_input(kwargs, match):
    args = dict(n_left=2, n_right=2, left_idx=[0, 1], right_idx=[0, 1], cost=[0.2, 0.5],
                outlier_cost=1.0)
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        SparseAssignment(**args)


def test_bad_updates():
    a = SparseAssignment(2, 3, [0, 1], [0, 1], [0.2, 0.5], outlier_cost=1.0)
    a.solve()
    with pytest.raises(InputError, match="p=2 is not a feature"):
        a.update_left(2, [0], [0.1])
    with pytest.raises(InputError, match="q=-1 is not a feature"):
        a.update_right(-1, [0], [0.1])
    with pytest.raises(InputError, match="right_idx has index 3"):
        a.update_left(0, [3], [0.1])
    with pytest.raises(InputError, match="duplicate right_idx 1 for feature 0"):
        a.update_left(0, [1, 1], [0.1, 0.2])
    with pytest.raises(InputError, match="NaN"):
        a.update_right(0, [1], [np.nan])
    with pytest.raises(InputError, match=">= 0"):
        a.update_right(0, [1], [-0.1])
    # failed updates left the instance untouched
    assert a.solve() == pytest.approx(0.7 + 1.0)
    with pytest.raises(InputError, match="only available after solve"):
        SparseAssignment(1, 1, [], [], [], outlier_cost=1.0).match_left
