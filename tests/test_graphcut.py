"""α-expansion engine: optimal moves (brute force), monotone energy, backends agree, GCO reference."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fitmatch.engines.graphcut import alpha_expansion, energy_parts, expansion_move, min_cut
from fitmatch.errors import InputError


def random_instance(rng, N, L, p_edge=0.4, zero_cost_frac=0.2):
    D = rng.uniform(0, 3, (N, L))
    h = rng.uniform(0, 3, L) * (rng.random(L) > zero_cost_frac)
    pairs = [(i, j) for i in range(N) for j in range(i + 1, N) if rng.random() < p_edge]
    e = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    w = rng.uniform(0, 2, len(e))
    return D, h, e, w


def brute_force_move(D, h, e, w, f, alpha):
    N = len(f)
    best = np.inf
    for x in itertools.product([False, True], repeat=N):
        g = np.where(np.array(x), alpha, f)
        best = min(best, sum(energy_parts(D, h, e, w, g)))
    return best


@pytest.mark.parametrize("backend", ["numba", "bk", "ortools", "scipy"])
def test_expansion_move_equals_best_binary_move(backend):
    rng = np.random.default_rng(123)
    checked = 0
    for _ in range(60):
        N, L = int(rng.integers(2, 8)), int(rng.integers(2, 5))
        D, h, e, w = random_instance(rng, N, L)
        f = rng.integers(0, L, N)
        for alpha in range(L):
            new, cut_value, tol = expansion_move(D, h, e, w, f, alpha, backend)
            E_new = sum(energy_parts(D, h, e, w, new))
            assert np.all((new == f) | (new == alpha))
            assert E_new == pytest.approx(brute_force_move(D, h, e, w, f, alpha), abs=1e-7)
            assert cut_value == pytest.approx(E_new, abs=1e-7)
            checked += 1
    assert checked > 150


def test_label_cost_paid_unless_all_sites_leave():
    # two sites on label 0 (cost 10); expanding 1 is worth it only if both switch
    D = np.array([[1.0, 0.0], [1.0, 0.0]])
    h = np.array([10.0, 0.0])
    new, _, _ = expansion_move(D, h, np.zeros((0, 2), np.int64), np.zeros(0), np.array([0, 0]), 1)
    assert new.tolist() == [1, 1]
    # a third site that strongly prefers 0 keeps label 0 alive: then nobody gains from 10
    D3 = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 50.0]])
    new, _, _ = expansion_move(D3, h, np.zeros((0, 2), np.int64), np.zeros(0), np.array([0, 0, 0]), 1)
    assert new.tolist() == [1, 1, 0]
    assert sum(energy_parts(D3, h, np.zeros((0, 2), np.int64), np.zeros(0), new)) == pytest.approx(10.0)


def test_alpha_label_cost_blocks_small_gain():
    D = np.array([[2.0, 0.0], [2.0, 0.0]])
    f = np.array([0, 0])
    none = np.zeros((0, 2), np.int64)
    new, _, _ = expansion_move(D, np.array([0.0, 4.5]), none, np.zeros(0), f, 1)
    assert new.tolist() == [0, 0]  # gain 4 < cost 4.5
    new, _, _ = expansion_move(D, np.array([0.0, 3.5]), none, np.zeros(0), f, 1)
    assert new.tolist() == [1, 1]


@pytest.mark.parametrize("backend", ["numba", "bk", "ortools", "scipy"])
def test_energy_monotone_and_local_optimum(backend):
    rng = np.random.default_rng(7)
    for _ in range(10):
        D, h, e, w = random_instance(rng, 30, 6, p_edge=0.15)
        res = alpha_expansion(D, h, e, w, init_labels=rng.integers(0, 6, 30), backend=backend)
        totals = res.trace.sum(axis=1)
        assert np.all(np.diff(totals) < 0)
        assert res.converged
        assert res.energy == pytest.approx(sum(energy_parts(D, h, e, w, res.labels)))
        # converged: no expansion move improves
        for alpha in range(6):
            new, _, _ = expansion_move(D, h, e, w, res.labels, alpha, backend)
            assert sum(energy_parts(D, h, e, w, new)) >= res.energy - 1e-9


def test_backends_agree_on_energy():
    rng = np.random.default_rng(3)
    for _ in range(5):
        D, h, e, w = random_instance(rng, 40, 5, p_edge=0.1)
        init = np.zeros(40, dtype=np.int64)
        a = alpha_expansion(D, h, e, w, init_labels=init, backend="ortools")
        b = alpha_expansion(D, h, e, w, init_labels=init, backend="scipy")
        c = alpha_expansion(D, h, e, w, init_labels=init, backend="numba")
        assert a.energy == pytest.approx(b.energy, rel=1e-9, abs=1e-7)
        assert c.energy == pytest.approx(b.energy, rel=1e-9, abs=1e-7)


def test_min_cut_matches_brute_force():
    rng = np.random.default_rng(11)
    for _ in range(30):
        n = int(rng.integers(1, 7))
        arcs = [(i, j) for i in range(n) for j in range(n) if i != j and rng.random() < 0.4]
        tails = np.array([a for a, _ in arcs], dtype=np.int64)
        heads = np.array([b for _, b in arcs], dtype=np.int64)
        caps = rng.uniform(0, 2, len(arcs))
        sc, tc = rng.uniform(0, 2, n) * (rng.random(n) < 0.6), rng.uniform(0, 2, n) * (rng.random(n) < 0.6)
        best = np.inf
        for side in itertools.product([False, True], repeat=n):
            side = np.array(side)
            v = sc[side].sum() + tc[~side].sum() + caps[(~side[tails]) & side[heads]].sum() if len(arcs) else \
                sc[side].sum() + tc[~side].sum()
            best = min(best, v)
        for backend in ("numba", "bk", "ortools", "scipy"):
            _, value, tol = min_cut(n, tails, heads, caps, sc, tc, backend)
            assert value == pytest.approx(best, abs=1e-7 + 2 * tol)


def test_outlier_column_and_potts_pull():
    # chain of 5 sites: the middle one alone would pick label 1 but smoothness keeps it on 0
    D = np.array([[0, 5, 2], [0, 5, 2], [1.0, 0.5, 2], [0, 5, 2], [0, 5, 2]], dtype=float)
    e = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    res = alpha_expansion(D, [0.0, 0.0, 0.0], e, 1.0)
    assert res.labels.tolist() == [0, 0, 0, 0, 0]
    res = alpha_expansion(D, [0.0, 0.0, 0.0], e, 0.1)
    assert res.labels.tolist() == [0, 0, 1, 0, 0]


def test_inputs_not_modified_and_bad_input():
    rng = np.random.default_rng(0)
    D, h, e, w = random_instance(rng, 6, 3)
    copies = [x.copy() for x in (D, h, e, w)]
    init = np.zeros(6, dtype=np.int64)
    alpha_expansion(D, h, e, w, init_labels=init)
    for a, b in zip(copies, (D, h, e, w)):
        assert np.array_equal(a, b)
    assert init.tolist() == [0] * 6
    with pytest.raises(InputError, match="label_cost"):
        alpha_expansion(D, -h - 1, e, w)
    with pytest.raises(InputError, match="data_cost"):
        alpha_expansion(np.full((3, 2), np.nan), [0, 0])
    with pytest.raises(InputError, match="edges"):
        alpha_expansion(D, h, [[0, 9]], [1.0])
    with pytest.raises(InputError, match="edge_weights"):
        alpha_expansion(D, h, e, -w - 1)
    with pytest.raises(InputError, match="init_labels"):
        alpha_expansion(D, h, e, w, init_labels=np.full(6, 7))
    with pytest.raises(InputError, match="backend"):
        alpha_expansion(D, h, e, w, backend="pymaxflow")


def _gco_energy(D, h, e, w, init, iters=30):
    gco = pytest.importorskip("gco", reason="gco (GCO v3 bindings, research licence) not installed")
    N, L = D.shape
    g = gco.GCOGeneralGraph(N, L)
    g.set_data_cost(np.ascontiguousarray(D, dtype=np.float64))
    for (p, q), wt in zip(e, w):
        g.set_neighbors(int(p), int(q), float(wt))
    g.set_smooth_cost(np.ascontiguousarray(1.0 - np.eye(L)))
    g.set_label_cost(np.ascontiguousarray(h, dtype=np.float64))
    for p in range(N):
        g.set_label(p, int(init[p]))
    g.expansion(iters)  # expansion(-1) never returns: explicit iteration count
    labels = np.array([g.get_label(p) for p in range(N)])
    return sum(energy_parts(D, h, e, w, labels)), float(g.energy)


def test_converged_energy_not_worse_than_gco():
    rng = np.random.default_rng(2024)
    ours_better_or_equal = 0
    for _ in range(15):
        N, L = int(rng.integers(10, 60)), int(rng.integers(3, 9))
        D, h, e, w = random_instance(rng, N, L, p_edge=min(1.0, 4.0 / N))
        h = h * 3
        init = np.full(N, L - 1)
        e_gco, e_gco_reported = _gco_energy(D, h, e, w, init)
        assert e_gco == pytest.approx(e_gco_reported, rel=1e-6, abs=1e-6)
        res = alpha_expansion(D, h, e, w, init_labels=init, max_sweeps=30)
        assert res.energy <= e_gco + 1e-6 * max(1.0, abs(e_gco))
        ours_better_or_equal += 1
    assert ours_better_or_equal == 15


def test_pruning_is_exact():
    rng = np.random.default_rng(99)
    for _ in range(20):
        N, L = int(rng.integers(5, 40)), int(rng.integers(3, 12))
        D, h, e, w = random_instance(rng, N, L, p_edge=min(1.0, 5.0 / N))
        init = rng.integers(0, L, N)
        a = alpha_expansion(D, h * 2, e, w, init_labels=init, prune=True)
        b = alpha_expansion(D, h * 2, e, w, init_labels=init, prune=False)
        assert np.array_equal(a.labels, b.labels)
        assert np.array_equal(a.trace, b.trace)


def test_gain_bound_is_a_lower_bound():
    from fitmatch.engines.graphcut import _cut_weight, move_gain_bound

    rng = np.random.default_rng(5)
    for _ in range(40):
        N, L = int(rng.integers(2, 8)), int(rng.integers(3, 5))
        D, h, e, w = random_instance(rng, N, L)
        f = rng.integers(0, L - 1, N)  # label L-1 unused
        E0 = sum(energy_parts(D, h, e, w, f))
        bound = move_gain_bound(D, h, f, L - 1, _cut_weight(N, e, w, f))
        # every non-empty switched set changes the energy by at least the bound
        for x in itertools.product([False, True], repeat=N):
            if any(x):
                g = np.where(np.array(x), L - 1, f)
                assert sum(energy_parts(D, h, e, w, g)) - E0 >= bound - 1e-9


def test_vectorised_bounds_equal_scalar_bound():
    from fitmatch.engines.graphcut import _cut_weight, _gain_bounds, move_gain_bound

    rng = np.random.default_rng(8)
    D, h, e, w = random_instance(rng, 50, 12, p_edge=0.1)
    f = rng.integers(0, 6, 50)
    c = _cut_weight(50, e, w, f)
    d_now = D[np.arange(50), f]
    alphas = np.arange(6, 12)
    vec = _gain_bounds(D, h, f, alphas, c, d_now)
    np.testing.assert_allclose(vec, [move_gain_bound(D, h, f, a, c) for a in alphas], rtol=1e-12, atol=1e-12)


def test_compiled_kernels_equal_numpy_construction(monkeypatch):
    """The numba backend's compiled move graph / cut / bounds reproduce the numpy path exactly."""
    from fitmatch.engines import graphcut as G

    rng = np.random.default_rng(7)
    n_checked = 0
    for _ in range(60):
        N, L = int(rng.integers(2, 30)), int(rng.integers(2, 7))
        D = rng.uniform(0, 5, (N, L))
        h = rng.uniform(0, 3, L) * (rng.random(L) < 0.8)
        e = rng.integers(0, N, (int(rng.integers(0, 3 * N)), 2))
        e = e[e[:, 0] != e[:, 1]]
        w = rng.uniform(0, 2, len(e))
        f = rng.integers(0, max(1, L - 2), N)  # leaves some labels unused
        for a in range(L):
            monkeypatch.setattr(G, "_COMPILED", True)
            new1, v1, _ = G.expansion_move(D, h, e, w, f, a)
            monkeypatch.setattr(G, "_COMPILED", False)
            new2, v2, _ = G.expansion_move(D, h, e, w, f, a)
            assert np.array_equal(new1, new2) and v1 == pytest.approx(v2, abs=1e-9)
            n_checked += 1
        free = np.setdiff1d(np.arange(L), f)
        if len(free):
            cw, dn = G._cut_weight(N, e, w, f), D[np.arange(N), f]
            monkeypatch.setattr(G, "_COMPILED", True)
            b1 = G._gain_bounds(D, h, f, free, cw, dn)
            b2 = G._gain_bounds_numpy(D, h, f, free, cw, dn)
            np.testing.assert_allclose(b1, b2, atol=1e-9)
        for flag in (True, False):
            monkeypatch.setattr(G, "_COMPILED", flag)
            r = alpha_expansion(D, h, e, w, init_labels=f)
            if flag:
                ref = r
        # the compiled path sums the energy parts in site order, numpy pairwise: equal to rounding
        assert np.array_equal(ref.labels, r.labels)
        np.testing.assert_allclose(ref.trace, r.trace, rtol=1e-12, atol=1e-12)
    assert n_checked > 150


def test_pushed_gain_bound_is_a_lower_bound_and_tighter():
    """The edge-pushed bound lies between move_gain_bound and the best move (brute force over all moves)."""
    from fitmatch.engines.graphcut import _cut_weight, _pushed_gain_bounds, move_gain_bound

    rng = np.random.default_rng(15)
    tighter = 0
    for _ in range(60):
        N, L = int(rng.integers(2, 9)), int(rng.integers(3, 5))
        D, h, e, w = random_instance(rng, N, L, p_edge=0.5)
        w = w * 2
        f = rng.integers(0, L - 1, N)  # label L-1 unused
        E0 = sum(energy_parts(D, h, e, w, f))
        c = _cut_weight(N, e, w, f)
        simple = move_gain_bound(D, h, f, L - 1, c)
        pushed = _pushed_gain_bounds(np.ascontiguousarray(D.T), h, e, w, f, np.array([L - 1]),
                                     D[np.arange(N), f] + 0.5 * c)[0]
        best = min(sum(energy_parts(D, h, e, w, np.where(np.array(x), L - 1, f))) - E0
                   for x in itertools.product([False, True], repeat=N) if any(x))
        assert simple - 1e-9 <= pushed <= best + 1e-9
        tighter += pushed > simple + 1e-6
    assert tighter >= 10  # the push does tighten the bound, not only reproduce it


def test_pushed_pruning_is_exact_and_skips_cuts(monkeypatch):
    """On PEARL-like problems (an outlier column, a chain of neighbours, many labels fitting few sites)
    the pushed bound skips most cuts and changes nothing: same labels and trace as without pruning."""
    from fitmatch.engines import graphcut as G

    rng = np.random.default_rng(3)
    N, L = 120, 150
    D = np.full((N, L + 1), 5.0)
    D[:, :L] = 50.0
    for lab in range(L):  # each label fits a few scattered sites; one in ten also a run of the chain
        D[rng.choice(N, 6, replace=False), lab] = rng.uniform(0, 3, 6)
        if lab % 10 == 0:
            start = int(rng.integers(0, N - 20))
            D[start:start + 20, lab] = rng.uniform(0, 3)
    h = np.r_[np.full(L, 8.0), 0.0]
    e = np.c_[np.arange(N - 1), np.arange(1, N)]
    w = np.full(N - 1, 2.5)
    init = np.full(N, L)
    cuts = []
    orig = G._expansion_move_compiled

    def counted(*a, **k):
        cuts[-1] += 1
        return orig(*a, **k)

    monkeypatch.setattr(G, "_expansion_move_compiled", counted)
    runs = []
    for prune, push in ((False, True), (True, False), (True, True)):
        if not push:
            monkeypatch.setattr(G, "_pushed_gain_bounds", lambda *a: np.full(len(a[5]), -np.inf))
        else:
            monkeypatch.undo()
            monkeypatch.setattr(G, "_expansion_move_compiled", counted)
        cuts.append(0)
        runs.append(alpha_expansion(D, h, e, w, init_labels=init, prune=prune, backend="bk"))
    for r in runs[1:]:
        assert np.array_equal(r.labels, runs[0].labels) and np.array_equal(r.trace, runs[0].trace)
    assert runs[0].n_moves >= 3
    assert cuts[2] < 0.5 * cuts[1] and cuts[1] < cuts[0]
