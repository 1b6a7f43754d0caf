"""GAP family: Lemma 3.1 (LAP reduction == min-cost flow on G*), integrality of the GAP LP
(Appendix B), brute force over label subsets, local optimality of LS-GAP / H-GAP, LC-GAP."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment, linprog
from scipy.sparse import coo_matrix

from fitmatch.algorithms.gap import _GapOracle, _Triplets
from fitmatch.assignment import gap, h_gap, lc_gap, ls_gap
from fitmatch.errors import InputError


def random_triplets(rng, nl, nr, K, density=0.4, T=1.0):
    li, ri, hi, c = [], [], [], []
    for p in range(nl):
        for q in range(nr):
            for h in range(K):
                if rng.random() < density:
                    li.append(p); ri.append(q); hi.append(h); c.append(rng.uniform(0, 1.5 * T))
    return (np.array(li, dtype=int), np.array(ri, dtype=int), np.array(hi, dtype=int),
            np.array(c, dtype=float))


def dense_gap(nl, nr, li, ri, hi, c, T, models=None):
    """Independent: best model per pair (incl. phi = T), square dummy padding, scipy LSA."""
    n = max(nl, nr)
    if n == 0:
        return 0.0
    M = np.full((n, n), T)
    for p, q, h, v in zip(li, ri, hi, c):
        if models is None or h in models:
            M[p, q] = min(M[p, q], v)
    r, cc = linear_sum_assignment(M)
    return float(M[r, cc].sum())


def gap_lp(nl, nr, li, ri, hi, c, T):
    """The paper's LP relaxation (15)-(16), literally: square n with dummies, every real
    triplet plus the outlier model phi on every (p, q) pair (dummies included), x >= 0."""
    n = max(nl, nr)
    cols_p, cols_q, cost = list(li), list(ri), list(c)
    for p in range(n):
        for q in range(n):
            cols_p.append(p); cols_q.append(q); cost.append(T)
    m = len(cost)
    rows = np.concatenate([cols_q, n + np.array(cols_p)])
    A = coo_matrix((np.ones(2 * m), (rows, np.concatenate([np.arange(m)] * 2))), shape=(2 * n, m))
    res = linprog(cost, A_eq=A.tocsr(), b_eq=np.ones(2 * n), bounds=(0, None), method="highs-ds")
    assert res.status == 0
    return res.fun, res.x


def energy_of(nl, nr, li, ri, hi, c, T, beta, subset):
    r = gap(nl, nr, li, ri, hi, c, T, n_models=max(int(hi.max()) + 1 if hi.size else 0, 1),
            models=list(subset))
    return r.matching_cost + beta * r.models_used.size


def check_result(r, nl, nr, li, ri, hi, c, T, beta=0.0):
    """The result is a valid matching whose reported terms are what its matches cost."""
    tab = {(int(p), int(q), int(h)): float(v) for p, q, h, v in zip(li, ri, hi, c)}
    m = r.match_left >= 0
    assert np.all(r.match_right[r.match_left[m]] == np.flatnonzero(m))
    assert (r.match_right >= 0).sum() == m.sum()
    total = sum(tab[(p, int(r.match_left[p]), int(r.match_model[p]))] for p in np.flatnonzero(m))
    assert r.matching_cost == pytest.approx(total + T * (max(nl, nr) - m.sum()), abs=1e-9)
    assert np.all(r.match_model[~m] == -1)
    assert set(r.models_used.tolist()) == set(r.match_model[m].tolist())
    assert set(r.models_used.tolist()) <= set(r.labels.tolist())
    assert r.label_cost == pytest.approx(beta * r.models_used.size)
    assert r.energy == pytest.approx(r.matching_cost + r.label_cost)


def test_lemma_3_1_lap_reduction_equals_gstar_flow():
    rng = np.random.default_rng(0)
    for _ in range(40):
        nl, nr, K = int(rng.integers(0, 5)), int(rng.integers(0, 5)), int(rng.integers(1, 4))
        T = float(rng.uniform(0.5, 2))
        li, ri, hi, c = random_triplets(rng, nl, nr, K, rng.uniform(0.1, 0.7), T)
        a = gap(nl, nr, li, ri, hi, c, T, n_models=K)
        b = gap(nl, nr, li, ri, hi, c, T, n_models=K, method="gstar")
        assert a.matching_cost == pytest.approx(b.matching_cost, abs=1e-9)
        assert a.matching_cost == pytest.approx(dense_gap(nl, nr, li, ri, hi, c, T), abs=1e-9)
        check_result(a, nl, nr, li, ri, hi, c, T)
        check_result(b, nl, nr, li, ri, hi, c, T)


def test_each_match_takes_its_cheapest_model():
    rng = np.random.default_rng(1)
    li, ri, hi, c = random_triplets(rng, 8, 7, 4, 0.5)
    r = gap(8, 7, li, ri, hi, c, 1.0)
    for p in np.flatnonzero(r.match_left >= 0):
        q = r.match_left[p]
        sel = (li == p) & (ri == q)
        assert c[sel & (hi == r.match_model[p])][0] == pytest.approx(c[sel].min())


def test_gap_lp_relaxation_is_integral_and_equals_gap():
    """Appendix B: the LP of (15)-(16) is integral; its optimum is the GAP optimum."""
    rng = np.random.default_rng(2)
    for _ in range(15):
        nl, nr, K = int(rng.integers(1, 6)), int(rng.integers(1, 6)), int(rng.integers(1, 4))
        T = 1.0
        li, ri, hi, c = random_triplets(rng, nl, nr, K, 0.5, T)
        fun, x = gap_lp(nl, nr, li, ri, hi, c, T)
        assert np.all(np.minimum(np.abs(x), np.abs(x - 1)) < 1e-7)      # vertex is 0/1
        assert gap(nl, nr, li, ri, hi, c, T, n_models=K).matching_cost == pytest.approx(fun, abs=1e-8)


def test_gap_restricted_to_subset_matches_brute_force():
    rng = np.random.default_rng(3)
    li, ri, hi, c = random_triplets(rng, 6, 6, 4, 0.4)
    for k in range(5):
        for subset in itertools.combinations(range(4), k):
            r = gap(6, 6, li, ri, hi, c, 1.0, n_models=4, models=list(subset))
            assert r.matching_cost == pytest.approx(dense_gap(6, 6, li, ri, hi, c, 1.0, set(subset)))
            assert set(r.labels.tolist()) == set(subset)


def test_recycled_oracle_equals_cold_gap_on_random_subset_walks():
    rng = np.random.default_rng(4)
    for _ in range(10):
        nl, nr, K = 20, 18, 8
        li, ri, hi, c = random_triplets(rng, nl, nr, K, 0.05)
        trip = _Triplets(nl, nr, li, ri, hi, c, 1.0, K)
        oracle = _GapOracle(trip, 0.3, np.zeros(K, bool))
        for _ in range(40):
            mask = rng.random(K) < 0.4
            e, cost, used = oracle.energy(mask)
            cold = gap(nl, nr, li, ri, hi, c, 1.0, n_models=K, models=np.flatnonzero(mask))
            assert cost == pytest.approx(cold.matching_cost, abs=1e-9)
        assert oracle.rows_updated < 40 * nl     # only affected rows were touched


def neighbours(subset, K):
    s = set(subset)
    out = [s | {h} for h in range(K) if h not in s] + [s - {h} for h in s]
    out += [(s - {h}) | {g} for h in s for g in range(K) if g not in s]
    return out


@pytest.mark.parametrize("seed", range(6))
def test_ls_gap_local_optimum_bounded_by_brute_force(seed):
    rng = np.random.default_rng(10 + seed)
    nl, nr, K, T = 7, 6, 4, 1.0
    li, ri, hi, c = random_triplets(rng, nl, nr, K, 0.35, T)
    beta = float(rng.uniform(0.05, 0.8))
    brute = {S: energy_of(nl, nr, li, ri, hi, c, T, beta, S)
             for k in range(K + 1) for S in itertools.combinations(range(K), k)}
    initial = [0, 2] if seed % 2 else None
    r = ls_gap(nl, nr, li, ri, hi, c, T, beta, n_models=K, initial=initial)
    check_result(r, nl, nr, li, ri, hi, c, T, beta)
    e0 = brute[tuple(sorted(initial or []))]
    assert r.energy <= e0 + 1e-9                                   # never worse than the start
    assert r.energy >= min(brute.values()) - 1e-9                  # brute force is a lower bound
    assert r.energy == pytest.approx(brute[tuple(r.labels.tolist())], abs=1e-9)
    for S in neighbours(r.labels.tolist(), K):                      # local optimality in N*
        assert brute[tuple(sorted(S))] >= r.energy - 1e-9
    energies = [e0] + [m.energy for m in r.history]
    assert all(b < a for a, b in zip(energies, energies[1:]))       # strictly decreasing


def test_ls_gap_reaches_brute_force_on_planted_models():
    """Three planted models each explain a disjoint block of features well; three decoys
    explain a few pairs slightly better.  The move set reaches the global optimum."""
    rng = np.random.default_rng(7)
    nl = nr = 12
    li, ri, hi, c = [], [], [], []
    for h in range(3):
        for p in range(4 * h, 4 * h + 4):
            li.append(p); ri.append(p); hi.append(h); c.append(rng.uniform(0.0, 0.1))
            q = (p + 1) % nr
            li.append(p); ri.append(q); hi.append(h); c.append(rng.uniform(0.6, 0.9))
    for h in range(3, 6):
        p = int(rng.integers(nl))
        li.append(p); ri.append(p); hi.append(h); c.append(0.0)
    li, ri, hi, c = map(np.array, (li, ri, hi, c))
    T, beta = 1.0, 0.3
    brute = min(energy_of(nl, nr, li, ri, hi, c, T, beta, S)
                for k in range(7) for S in itertools.combinations(range(6), k))
    for seed in (None, 1, 2):
        r = ls_gap(nl, nr, li, ri, hi, c, T, beta, n_models=6, seed=seed)
        assert r.energy == pytest.approx(brute, abs=1e-9)
        assert r.labels.tolist() == [0, 1, 2]
    rh = h_gap(nl, nr, li, ri, hi, c, T, beta, n_models=6)
    assert rh.energy == pytest.approx(brute, abs=1e-9)


def test_ls_gap_single_model_equals_brute_force():
    rng = np.random.default_rng(8)
    for _ in range(10):
        li, ri, hi, c = random_triplets(rng, 5, 5, 1, 0.5)
        beta = float(rng.uniform(0, 2))
        brute = min(energy_of(5, 5, li, ri, hi, c, 1.0, beta, S) for S in [(), (0,)])
        assert ls_gap(5, 5, li, ri, hi, c, 1.0, beta, n_models=1).energy == pytest.approx(brute)


@pytest.mark.parametrize("seed", range(4))
def test_h_gap_greedy_properties(seed):
    rng = np.random.default_rng(20 + seed)
    nl, nr, K, T = 7, 7, 5, 1.0
    li, ri, hi, c = random_triplets(rng, nl, nr, K, 0.3, T)
    beta = float(rng.uniform(0.05, 0.6))
    r = h_gap(nl, nr, li, ri, hi, c, T, beta, n_models=K)
    check_result(r, nl, nr, li, ri, hi, c, T, beta)
    e_empty = T * max(nl, nr)
    assert r.energy <= e_empty + 1e-9
    assert all(m.kind == "add" for m in r.history)
    assert len(r.history) == r.labels.size
    energies = [e_empty] + [m.energy for m in r.history]
    assert all(b < a for a, b in zip(energies, energies[1:]))
    for h in set(range(K)) - set(r.labels.tolist()):                # no single add improves
        assert energy_of(nl, nr, li, ri, hi, c, T, beta, set(r.labels.tolist()) | {h}) >= r.energy - 1e-9
    assert r.n_evaluations <= 1 + K * (K + 1) // 2 + 1


def test_max_evaluations_caps_local_search():
    rng = np.random.default_rng(9)
    li, ri, hi, c = random_triplets(rng, 8, 8, 6, 0.3)
    r = ls_gap(8, 8, li, ri, hi, c, 1.0, 0.1, n_models=6, max_evaluations=5)
    assert r.n_evaluations <= 7


def test_lc_gap_equals_dense_lsa_under_fixed_labels():
    rng = np.random.default_rng(11)
    for _ in range(20):
        nl, nr, K, T = int(rng.integers(1, 8)), int(rng.integers(1, 8)), 3, 1.0
        li, ri, hi, c = random_triplets(rng, nl, nr, K, 0.5, T)
        labels = rng.integers(-1, K, nl)
        r = lc_gap(nl, nr, li, ri, hi, c, T, labels, n_models=K)
        sel = hi == labels[li]
        assert r.energy == pytest.approx(dense_gap(nl, nr, li[sel], ri[sel], hi[sel], c[sel], T))
        m = r.match_left >= 0
        assert np.all(r.match_model[m] == labels[m])
        check_result(r, nl, nr, li, ri, hi, c, T)
        # never better than unconstrained GAP
        assert r.energy >= gap(nl, nr, li, ri, hi, c, T, n_models=K).matching_cost - 1e-9


def test_no_candidates_everything_outlier():
    r = gap(3, 5, [], [], [], [], 2.0, n_models=2)
    assert r.matching_cost == 10.0 and r.match_left.tolist() == [-1, -1, -1]
    r = ls_gap(3, 5, [], [], [], [], 2.0, 1.0, n_models=2)
    assert r.energy == 10.0 and r.labels.size == 0


@pytest.mark.parametrize("call, match", [
    (lambda: gap(2, 2, [0, 0], [1, 1], [0, 0], [0.1, 0.2], 1.0), "duplicate triplet"),
    (lambda: gap(2, 2, [0], [1], [3], [0.1], 1.0, n_models=2), "model_idx has index 3"),
    (lambda: gap(2, 2, [0], [1], [-1], [0.1], 1.0), "model_idx"),
    (lambda: gap(2, 2, [0], [1], [0], [np.nan], 1.0), "NaN"),
    (lambda: gap(2, 2, [0], [1], [0], [-0.5], 1.0), ">= 0"),
    (lambda: gap(2, 2, [0], [2], [0], [0.5], 1.0), "right_idx has index 2"),
    (lambda: gap(2, 2, [0], [1], [0], [0.5], 0.0), "outlier_cost"),
    (lambda: gap(2, 2, [0], [1], [0], [0.5], 1.0, method="simplex"), "method"),
    (lambda: gap(2, 2, [0], [1], [0], [0.5], 1.0, models=[4]), "models has index 4"),
    (lambda: ls_gap(2, 2, [0], [1], [0], [0.5], 1.0, beta=-1.0), "beta"),
    (lambda: h_gap(2, 2, [0], [1], [0], [0.5], 1.0, beta=np.nan), "beta"),
    (lambda: lc_gap(2, 2, [0], [1], [0], [0.5], 1.0, labels=[0]), "labels must have shape"),
    (lambda: lc_gap(2, 2, [0], [1], [0], [0.5], 1.0, labels=[0, 5]), "labels must be integers"),
])
def test_bad_input(call, match):
    with pytest.raises(InputError, match=match):
        call()
