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
from fitmatch.engines.assignment import _F_ABORT, _H_SKIP, _run_ssp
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


@pytest.mark.parametrize("mode", ["greedy", "arr", "dense", "heap", "matrix"])
def test_cold_start_paths_equal_scipy(mode):
    """Each cold start (greedy + heap SSP, augmenting row reduction + heap SSP, augmenting
    row reduction + heap-free column Dijkstra) is exact: equal to scipy's dense LSA with
    dummies and its sparse LAPJVsp, dual certificate, and consistent sink heaps; recycling
    from the resulting state stays exact."""
    rng = np.random.default_rng({"greedy": 1, "arr": 2, "dense": 3, "heap": 4, "matrix": 6}[mode])
    for trial in range(60):
        nl, nr = int(rng.integers(1, 25)), int(rng.integers(1, 25))
        li, ri, c, T = random_instance(rng, nl, nr, rng.uniform(0.05, 1.0))
        if trial % 3 == 0:
            c = np.round(c * 2) / 2                     # many exact ties
        pairs = as_pairs(li, ri, c)
        a = SparseAssignment(nl, nr, li, ri, c, outlier_cost=T)
        a._cold_start = mode
        a._arr_pops = int(rng.integers(0, 6))           # ARR cut off anywhere
        a._arr_window = float(rng.choice([0.0, 0.05, 0.5, 4.0]))
        got = a.solve()
        assert got == pytest.approx(dense_balanced(nl, nr, pairs, T), abs=1e-8), (mode, trial)
        assert got == pytest.approx(sparse_mirror(nl, nr, pairs, T), abs=1e-8)
        assert a.dual_violation() <= 1e-9
        a._check_invariants()
        for _ in range(5):
            _random_update(rng, a, pairs, nl, nr, T)
            cost = a.solve(fallback=False)
            a._check_invariants()
            assert cost == pytest.approx(dense_balanced(nl, nr, pairs, T), abs=1e-8)


def test_dense_path_chosen_automatically_and_exact():
    """A dense instance (mean degree >= 64) takes the heap-free path by default; same
    optimum as scipy's linear_sum_assignment on the padded matrix."""
    rng = np.random.default_rng(5)
    n, m = 90, 110
    li, ri = np.divmod(np.arange(n * m), m)
    c = rng.uniform(0, 1, n * m)
    a = SparseAssignment(n, m, li, ri, c, outlier_cost=0.6)
    assert a._use_dense() and a._use_arr()
    M = np.full((m, m), 0.6)
    M[li, ri] = np.minimum(c, 0.6)
    r, cc = linear_sum_assignment(M)
    assert a.solve() == pytest.approx(M[r, cc].sum(), abs=1e-9)
    assert a.dual_violation() <= 1e-12
    a._check_invariants()
    new = rng.uniform(0, 1, m)
    a.update_left(3, np.arange(m), new)
    M[3, :m] = np.minimum(new, 0.6)
    r, cc = linear_sum_assignment(M)
    assert a.solve() == pytest.approx(M[r, cc].sum(), abs=1e-9)


def test_edge_storage_invariants_under_growth():
    """Both adjacencies stay mirror images of the candidate set, every list sits in its own
    region below the top, and the abandoned regions stay below the live capacity (why the
    storage is never compacted), through updates that grow and shrink lists on both sides."""
    rng = np.random.default_rng(7)
    n = 40
    li = np.repeat(np.arange(n), 2)
    ri = rng.integers(0, n, li.size)
    key = np.unique(li * n + ri)
    li, ri = key // n, key % n
    a = SparseAssignment(n, n, li, ri, rng.uniform(0, 0.7, li.size), outlier_cost=0.8)
    cand = {(int(p), int(q)) for p, q in zip(li, ri)}
    a.solve()
    for step in range(300):
        left = bool(rng.integers(0, 2))
        o = int(rng.integers(0, n))
        m = int(rng.integers(0, n if step % 3 else 4))
        idx = rng.choice(n, m, replace=False)
        c = rng.uniform(0, 0.7, m)                     # below T: every candidate is stored
        (a.update_left if left else a.update_right)(o, idx, c)
        cand = {e for e in cand if (e[0] if left else e[1]) != o}
        cand |= {(o, int(v)) if left else (int(v), o) for v in idx}
        if step % 10 == 0:
            a.solve()
        for start, ln, cap, arr, top in ((a._r_start, a._r_len, a._r_cap, a._r_col, a._r_top),
                                         (a._c_start, a._c_len, a._c_cap, a._c_row, a._c_top)):
            assert np.all(ln <= cap) and np.all(start + cap <= top[0]) and top[0] <= arr.shape[0]
            order = np.argsort(start)
            assert np.all(start[order][1:] >= (start + cap)[order][:-1])      # disjoint regions
            assert top[0] - cap.sum() < cap.sum()                              # garbage < live
        rows = {(p, int(q)) for p in range(n) for q in a._r_col[a._r_start[p]:a._r_start[p] + a._r_len[p]]}
        cols = {(int(p), q) for q in range(n) for p in a._c_row[a._c_start[q]:a._c_start[q] + a._c_len[q]]}
        assert rows == cand and cols == cand
    cl, cr, cc = a.candidates()
    assert a.solve() == pytest.approx(SparseAssignment(n, n, cl, cr, cc, outlier_cost=0.8).solve(), abs=1e-9)


def brute_force_balanced(nl, nr, pairs, T):
    """Every partial matching of the candidate pairs, enumerated: min of matched D + T * (n - m)."""
    n = max(nl, nr)
    best = T * n
    cand = [[(q, c) for (p2, q), c in pairs.items() if p2 == p and c < T] for p in range(nl)]

    def rec(p, used, cost, m):
        nonlocal best
        if p == nl:
            best = min(best, cost + T * (n - m))
            return
        rec(p + 1, used, cost, m)
        for q, c in cand[p]:
            if not used & (1 << q):
                rec(p + 1, used | (1 << q), cost + c, m + 1)

    rec(0, 0, 0.0, 0)
    return best


@pytest.mark.parametrize("mode", ["auto", "greedy", "arr", "dense", "heap", "matrix"])
def test_cold_paths_equal_brute_force_on_tiny_instances(mode):
    rng = np.random.default_rng({"auto": 10, "greedy": 11, "arr": 12, "dense": 13, "heap": 14, "matrix": 16}[mode])
    for trial in range(80):
        nl, nr = int(rng.integers(0, 6)), int(rng.integers(0, 6))
        li, ri, c, T = random_instance(rng, nl, nr, rng.uniform(0.2, 1.0))
        if trial % 2:
            c = np.round(c)                              # exact ties
        pairs = as_pairs(li, ri, c)
        a = SparseAssignment(nl, nr, li, ri, c, outlier_cost=T)
        a._cold_start = mode
        a._arr_window = float(rng.choice([0.05, 1.0, 4.0]))
        assert a.solve() == pytest.approx(brute_force_balanced(nl, nr, pairs, T), abs=1e-9)
        assert a.dual_violation() <= 1e-9


@pytest.mark.parametrize("k", [10, 20, 50])
def test_denser_random_graphs_equal_scipy(k):
    """k candidates below T per feature (the benchmark's denser families, smaller n): the default
    cold path, a recycled update and the dual certificate agree with scipy's LAPJVsp."""
    rng = np.random.default_rng(k)
    n = 400
    li = np.repeat(np.arange(n), k)
    ri = rng.integers(0, n, n * k)
    key = np.unique(li * n + ri)
    li, ri = key // n, key % n
    c = rng.uniform(0, 1, li.size)
    pairs = as_pairs(li, ri, c)
    a = SparseAssignment(n, n, li, ri, c, outlier_cost=1.0)
    assert a.solve() == pytest.approx(sparse_mirror(n, n, pairs, 1.0), abs=1e-8)
    assert a.dual_violation() <= 1e-9
    q = rng.choice(n, k, replace=False)
    cq = rng.uniform(0, 1, k)
    a.update_left(3, q, cq)
    for key2 in [kk for kk in pairs if kk[0] == 3]:
        del pairs[key2]
    pairs.update({(3, int(j)): float(v) for j, v in zip(q, cq)})
    assert a.solve() == pytest.approx(sparse_mirror(n, n, pairs, 1.0), abs=1e-8)


@pytest.mark.parametrize("mode", ["heap", "matrix", "dense"])
@pytest.mark.parametrize("shape", [(300, 260), (260, 300)])
def test_column_dijkstra_paths_with_outliers_and_dummies(mode, shape):
    """Each cold column Dijkstra on mid-size random graphs with the outlier model doing work
    (low T: many features are outliers; rectangular: dummies) and exact ties: the optimum of
    scipy's dense LSA with dummies, the certificate, the same cost from every path, and a
    matching whose cost is the reported optimum (every matched pair a candidate, each
    feature used once)."""
    nl, nr = shape
    rng = np.random.default_rng(nl * 7 + {"heap": 0, "matrix": 2, "dense": 3}[mode])
    for trial, (density, T) in enumerate([(0.05, 0.2), (0.3, 0.6), (0.8, 0.15), (0.02, 3.0)]):
        li, ri, c, _ = random_instance(rng, nl, nr, density)
        c = c / 3.0
        if trial % 2:
            c = np.round(c * 8) / 8                     # many exact ties
        pairs = as_pairs(li, ri, c)
        a = SparseAssignment(nl, nr, li, ri, c, outlier_cost=T)
        a._cold_start = mode
        got = a.solve()
        assert got == pytest.approx(dense_balanced(nl, nr, pairs, T), abs=1e-8), (mode, trial)
        assert a.dual_violation() <= 1e-9
        a._check_invariants()
        ml = a.match_left
        assert np.all(a.match_right[ml[ml >= 0]] == np.flatnonzero(ml >= 0))
        m = int((ml >= 0).sum())
        matched = sum(pairs[(p, int(q))] for p, q in enumerate(ml) if q >= 0)
        assert matched + T * (max(nl, nr) - m) == pytest.approx(got, abs=1e-9)
        a._cold_start = "auto"
        assert a.solve(cold=True) == pytest.approx(got, abs=1e-9)


def test_cold_path_choice(monkeypatch):
    """Sparse graphs take the heap, graphs that fill the matrix the dense-matrix pass, and long
    rows in a matrix too large (or too empty) for it the list of reached columns."""
    import fitmatch.engines.assignment as eng

    def full(nl, nr):
        li, ri = np.divmod(np.arange(nl * nr), nr)
        return SparseAssignment(nl, nr, li, ri, np.full(nl * nr, 0.1), outlier_cost=1.0)

    assert SparseAssignment(3, 3, [0, 1], [1, 2], [0.1, 0.1], outlier_cost=1.0)._cold_path() == "heap"
    assert full(70, 80)._cold_path() == "matrix"
    wide = SparseAssignment(70, 70 * eng._MATRIX_MIN_FILL * 2, np.repeat(np.arange(70), 70),
                            np.tile(np.arange(70), 70), np.full(70 * 70, 0.1), outlier_cost=1.0)
    assert wide._cold_path() == "dense"                 # long rows, matrix mostly empty
    monkeypatch.setattr(eng, "_MATRIX_MAX_ENTRIES", 70 * 80 - 1)
    assert full(70, 80)._cold_path() == "dense"         # matrix too large


def test_absurd_sizes_refused_before_allocation():
    from fitmatch.engines.assignment import MAX_FEATURES

    with pytest.raises(InputError, match="n_left"):
        SparseAssignment(10**12, 3, [], [], [], outlier_cost=1.0)
    with pytest.raises(InputError, match="n_right"):
        SparseAssignment(3, MAX_FEATURES + 1, [], [], [], outlier_cost=1.0)


def test_pair_order_equals_lexsort_and_finds_the_same_duplicate():
    from fitmatch.engines.assignment import _counting_order, _pair_order

    rng = np.random.default_rng(21)
    for _ in range(50):
        nl, nr = int(rng.integers(1, 30)), int(rng.integers(1, 30))
        m = int(rng.integers(0, 60))
        li, ri = rng.integers(0, nl, m), rng.integers(0, nr, m)
        order, dup = _pair_order(li, ri, nl, nr)
        assert np.array_equal(order, np.lexsort((ri, li)))
        assert np.array_equal(_counting_order(ri, nr), np.argsort(ri, kind="stable"))
        key = li * nr + ri
        o = np.argsort(key, kind="stable")
        d = np.flatnonzero(key[o][1:] == key[o][:-1])
        assert (dup < 0) == (d.size == 0)
        if d.size:
            assert order[dup] == o[d[0] + 1]


def _fresh_cost(a):
    li, ri, c = a.candidates()
    return SparseAssignment(a.n_left, a.n_right, li, ri, c, outlier_cost=a.outlier_cost).solve()


def test_eager_update_completes_in_one_call_and_solve_returns_its_cost():
    """An eager update on a solved instance repairs the flow in one compiled call; solve()
    then only returns the cost (no re-augmentation), and it equals a fresh cold solve.  Lists
    that outgrow their capacity (the storage grows inside the update loop) are covered."""
    rng = np.random.default_rng(11)
    n, T = 60, 0.6
    li = np.repeat(np.arange(n), 3)
    ri = rng.integers(0, n, 3 * n)
    key = np.unique(li * n + ri)
    a = SparseAssignment(n, n, key // n, key % n, rng.uniform(0, 1, key.size), outlier_cost=T)
    a.solve()
    for step in range(40):
        m = int(rng.integers(n // 2, n)) if step % 5 == 0 else int(rng.integers(0, 6))
        if step % 2:
            a.update_left(int(rng.integers(n)), rng.choice(n, m, replace=False), rng.uniform(0, 1, m))
        else:
            a.update_right(int(rng.integers(n)), rng.choice(n, m, replace=False), rng.uniform(0, 1, m))
        got = a.solve()
        if not a.last_stats["cold"]:
            assert a.last_stats["sources"] == 0
        assert got == pytest.approx(_fresh_cost(a), abs=1e-9)
        assert a.dual_violation() <= 1e-9
        a._check_invariants()


def test_bad_update_leaves_state_unchanged():
    a = SparseAssignment(3, 3, [0, 1, 2], [0, 1, 2], [0.1, 0.2, 0.3], outlier_cost=1.0)
    cost = a.solve()
    for args, match in (((0, [0, 5], [0.1, 0.1]), "outside"), ((0, [0, 1], [0.1, np.nan]), "NaN"),
                        ((0, [0, 1], [0.1, -1.0]), ">= 0"), ((0, [1, 1], [0.1, 0.2]), "duplicate")):
        with pytest.raises(InputError, match=match):
            a.update_left(*args)
        with pytest.raises(InputError, match=match):
            a.update_right(*args)
    assert a.solve() == cost and a.last_stats["augmentations"] == 0
    assert a.match_left.tolist() == [0, 1, 2]


def _random_k(rng, n, k, T):
    """Solved instance with k uniformly random candidates per left feature (repeats
    dropped), costs U(0, 1), outlier cost T: an expander-like graph."""
    li = np.repeat(np.arange(n), k)
    ri = rng.integers(0, n, k * n)
    key = np.unique(li * n + ri)
    a = SparseAssignment(n, n, key // n, key % n, rng.uniform(0, 1, key.size), outlier_cost=T)
    a.solve()
    return a


def test_predicted_slow_repair_falls_back_to_cold_solve():
    """When the running mean of the nodes scanned per repaired feature predicts more work
    than a cold solve, an eager update only records the change and solve() starts over:
    exact either way, and decided by counts (the same on every run)."""
    rng = np.random.default_rng(5)
    n = 80
    a = _random_k(rng, n, 4, 0.5)
    a.update_left(7, [8], [0.02])
    a.solve()
    assert a._avg_rec_scan is not None                  # measured on the eager repair
    a._I[_H_SKIP] = 0                                   # no back-off left from that repair
    slow = 10.0 * a._repair_budget()
    a._avg_rec_scan = slow                              # as if each repair scanned the graph
    a.update_left(3, [1, 2], [0.05, 0.1])
    got = a.solve()
    assert a.last_stats["cold"] and a.last_stats["fallback"]
    assert got == pytest.approx(_fresh_cost(a), abs=1e-9)
    assert a._avg_rec_scan < slow                       # forgotten slowly
    a._avg_rec_scan = 0.0                               # cheap repairs: recycle again
    p = int(np.flatnonzero(a.match_left >= 0)[0])       # p keeps its partner, at a lower cost
    li, ri, c = a.candidates()
    k = np.flatnonzero((li == p) & (ri == a.match_left[p]))[0]
    a.update_left(p, [ri[k]], [c[k] / 2])
    got = a.solve()
    assert not a.last_stats["cold"]
    assert got == pytest.approx(_fresh_cost(a), abs=1e-9)


def test_fallback_decisions_repeat_exactly():
    """The same update sequence on two copies of an instance takes the same route (eager,
    skipped, budget fallback) at every step: the decisions use scan counts, not timings."""
    rng = np.random.default_rng(21)
    n = 300
    li = np.repeat(np.arange(n), 12)
    ri = rng.integers(0, n, 12 * n)
    key = np.unique(li * n + ri)
    c = rng.uniform(0, 1, key.size)
    runs = []
    for _ in range(2):
        a = SparseAssignment(n, n, key // n, key % n, c, outlier_cost=0.25)
        a.solve()
        r = np.random.default_rng(3)
        trace = []
        for step in range(30):
            m = [1, 10, 60][step % 3]
            rows = r.choice(n, m, replace=False)
            ptr = np.arange(m + 1) * 12
            cols = np.concatenate([r.choice(n, 12, replace=False) for _ in rows])
            a.update_left_many(rows, ptr, cols, r.uniform(0, 1, 12 * m))
            cost = a.solve()
            trace.append((a.last_stats["cold"], a.last_stats["fallback"], cost))
            assert cost == pytest.approx(_fresh_cost(a), abs=1e-9)
        runs.append(trace)
    assert runs[0] == runs[1]
    assert any(t[0] for t in runs[0]) and not all(t[0] for t in runs[0])


def test_eager_cost_from_block_sums_tracks_every_changed_row():
    """After each complete eager repair the cost comes from per-block partial sums in which
    only the blocks of changed rows are summed again.  Summing every block afresh from the
    final state must give the same bits (no changed row missed: the cost is a function of
    the state alone), and the cost must equal the plain sum over the matching and scipy's
    sparse solver."""
    from fitmatch.engines.assignment import _H_VALID, _block_cost
    rng = np.random.default_rng(31)
    n, T, k = 700, 0.45, 8                      # 11 blocks of 64 rows
    li = np.repeat(np.arange(n), k)             # banded graph: local repairs, as in images
    ri = (li + rng.integers(-12, 13, k * n)) % n
    key = np.unique(li * n + ri)
    a = SparseAssignment(n, n, key // n, key % n, rng.uniform(0, 1, key.size), outlier_cost=T)
    a.solve()
    eager_steps = 0
    for step in range(90):
        o = int(rng.integers(n))
        m = int(rng.integers(0, 12))
        band = (o + rng.choice(np.arange(-12, 13), m, replace=False)) % n
        if step % 3 == 2:
            a.update_right(o, band, rng.uniform(0, 1, m))
        else:
            a.update_left(o, band, rng.uniform(0, 1, m))
        if not a._I[_H_VALID]:
            a.solve()
            continue
        eager_steps += 1
        got = a.solve()
        nb = a._dirty.shape[0]
        fresh = _block_cost(n, n, T, a._row_to, a._match_cost, a._pi.copy(), np.inf,
                            np.ones(nb, np.int64), np.zeros(nb, np.int64), np.zeros(nb))
        assert got == fresh
        match = a.match_left
        used = a._match_cost[match >= 0].sum()
        assert got == pytest.approx(used + T * (n - (match >= 0).sum()), abs=1e-9)
        li2, ri2, c2 = a.candidates()
        assert got == pytest.approx(sparse_mirror(n, n, as_pairs(li2, ri2, c2), T), abs=1e-8)
    assert eager_steps >= 12                       # the eager path was exercised


def _state_copy(a):
    return [x.copy() for x in (a._row_to, a._match_cost, a._col_from, a._col_sat, a._pi,
                               a._t_bal, a._hsz, a._dcnt, a._dist, a._state, a._pos)]


def test_search_abandoned_at_the_budget_changes_nothing():
    """A recycling search that would pass its node budget stops where it is and leaves the
    flow, the potentials and the search work arrays exactly as before; solve() then reaches
    the same optimum as scipy."""
    rng = np.random.default_rng(8)
    n = 200
    a = _random_k(rng, n, 10, 0.5)
    a.eager = False
    for p in rng.choice(n, 5, replace=False):
        a.update_left(int(p), rng.choice(n, 10, replace=False), rng.uniform(0, 1, 10))
    sources = np.flatnonzero(a._row_to == -2)
    assert sources.size
    before = _state_copy(a)
    n_aug, scanned = _run_ssp(sources, a.n_left, a.n_right, a.outlier_cost, a._r_start, a._r_len,
                              a._r_col, a._r_cost, *a._state_args(), a._dist, a._pred,
                              a._pred_cost, a._state, a._heap, a._pos, a._touched, a._akey,
                              a._aref, 3, a._dirty)
    assert n_aug == -2 and scanned > 3
    for x, y in zip(before, _state_copy(a)):
        np.testing.assert_array_equal(x, y)
    got = a.solve()
    li2, ri2, c2 = a.candidates()
    assert got == pytest.approx(sparse_mirror(n, n, as_pairs(li2, ri2, c2), 0.5), abs=1e-9)
    assert a.dual_violation() <= 1e-9


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), nl=st.integers(1, 30), nr=st.integers(1, 30),
       degree=st.integers(1, 8), cap=st.sampled_from([0, 1, 5, 40]))
def test_abandoned_eager_repairs_stay_optimal(seed, nl, nr, degree, cap):
    """Eager updates whose repair is abandoned at a tiny budget (cold-solve work forced to
    ``cap``, every attempt allowed) fall back to a cold solve: the cost equals the dense
    assignment with dummies after every update, left or right, and the state is optimal."""
    rng = np.random.default_rng(seed)
    pairs = {}
    for p in range(nl):
        for q in rng.choice(nr, min(degree, nr), replace=False):
            pairs[(p, int(q))] = float(rng.choice([rng.uniform(0, 2), 1.0]))
    T = float(rng.uniform(0.5, 2.0))
    a = SparseAssignment(nl, nr, [k[0] for k in pairs], [k[1] for k in pairs],
                         list(pairs.values()), outlier_cost=T)
    a.solve()
    for step in range(6):
        a._cold_scanned = cap
        a._avg_rec_scan = 0.0
        a._F[_F_ABORT] = 0.0          # no abandoned repair remembered: always attempt
        if step % 2 == 0:
            p = int(rng.integers(nl))
            new = rng.choice(nr, min(degree, nr), replace=False)
            c = rng.uniform(0, 2, new.size)
            pairs = {k: v for k, v in pairs.items() if k[0] != p}
            pairs.update({(p, int(q)): float(v) for q, v in zip(new, c)})
            a.update_left(p, new, c)
        else:
            q = int(rng.integers(nr))
            new = rng.choice(nl, min(degree, nl), replace=False)
            c = rng.uniform(0, 2, new.size)
            pairs = {k: v for k, v in pairs.items() if k[1] != q}
            pairs.update({(int(p), q): float(v) for p, v in zip(new, c)})
            a.update_right(q, new, c)
        got = a.solve()
        assert got == pytest.approx(dense_balanced(nl, nr, pairs, T), abs=1e-9)
        assert a.dual_violation() <= 1e-9
        a._check_invariants()


def test_abandoned_repairs_back_off_exponentially():
    """After the j-th eager repair in a row abandoned at the budget, the next 2**j - 1
    updates go straight to a cold solve (no attempt); a completed repair resets j.  Every
    result stays optimal."""
    rng = np.random.default_rng(4)
    n = 120
    a = _random_k(rng, n, 8, 0.6)
    j = skip = 0                      # the rule, replayed from the observed outcomes
    longest = 0
    for step in range(60):
        a._cold_scanned = 0           # tiny budget: most attempts are abandoned
        a._avg_rec_scan = 0.0
        a._F[_F_ABORT] = 0.0
        a.update_left(int(rng.integers(n)), rng.choice(n, 8, replace=False), rng.uniform(0, 1, 8))
        got = a.solve()
        if skip:
            assert a.last_stats["cold"]
            skip -= 1
        elif a.last_stats["cold"]:   # attempted and abandoned
            j = min(j + 1, 6)
            skip = 2 ** j - 1
        else:                         # attempted and completed
            j = 0
        assert int(a._I[_H_SKIP]) == skip
        longest = max(longest, j)
        assert got == pytest.approx(_fresh_cost(a), abs=1e-9)
    assert longest >= 3
