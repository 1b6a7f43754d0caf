"""Compiled max-flows (Boykov–Kolmogorov, Dinic) against scipy, OR-tools, brute force and each other."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fitmatch.engines import graphcut as G
from fitmatch.engines.maxflow import bk_source_side, dinic_source_side


def random_graph(rng, n, arcs_per_node=4.0, cap_max=20, special=True):
    """Random multigraph; with ``special`` also self-loops, parallel arcs, arcs into s / out of t
    and s -> t arcs (none of which may break a max-flow)."""
    m = int(rng.integers(0, int(arcs_per_node * n) + 1))
    tails, heads = rng.integers(0, n, m), rng.integers(0, n, m)
    if not special:
        keep = tails != heads
        tails, heads = tails[keep], heads[keep]
    caps = rng.integers(0, cap_max, len(tails)) * (rng.random(len(tails)) < 0.9)
    return tails.astype(np.int64), heads.astype(np.int64), caps.astype(np.int64)


def cut_value(side, tails, heads, caps):
    return int(caps[side[tails] & ~side[heads]].sum())


def test_bk_equals_dinic_exactly_on_random_graphs():
    rng = np.random.default_rng(0)
    for _ in range(600):
        n = int(rng.integers(2, 50))
        tails, heads, caps = random_graph(rng, n, float(rng.uniform(0.5, 8)))
        s, t = (0, n - 1) if rng.random() < 0.5 else tuple(rng.choice(n, 2, replace=False))
        f1, side1 = dinic_source_side(n, tails, heads, caps, s, t)
        f2, side2 = bk_source_side(n, tails, heads, caps, s, t)
        assert f1 == f2
        # both return the nodes reachable from s in the residual graph: the smallest source side
        assert np.array_equal(side1, side2)
        assert side2[s] and not side2[t]
        assert cut_value(side2, tails, heads, caps) == f2


def test_bk_matches_brute_force_min_cut():
    rng = np.random.default_rng(1)
    for _ in range(150):
        n = int(rng.integers(2, 9))
        tails, heads, caps = random_graph(rng, n, 3.0, cap_max=9)
        s, t = 0, n - 1
        inner = [v for v in range(n) if v not in (s, t)]
        best = None
        for bits in itertools.product([False, True], repeat=len(inner)):
            side = np.zeros(n, bool)
            side[s] = True
            side[inner] = bits
            v = cut_value(side, tails, heads, caps)
            best = v if best is None else min(best, v)
        flow, side = bk_source_side(n, tails, heads, caps, s, t)
        assert flow == best == cut_value(side, tails, heads, caps)


@pytest.mark.parametrize("maxflow", [dinic_source_side, bk_source_side], ids=["dinic", "bk"])
def test_flow_value_matches_scipy_and_ortools(maxflow):
    import scipy.sparse as sp
    from ortools.graph.python import max_flow
    from scipy.sparse.csgraph import maximum_flow

    rng = np.random.default_rng(2)
    for _ in range(40):
        n = int(rng.integers(3, 200))
        tails, heads, caps = random_graph(rng, n, float(rng.uniform(1, 6)), cap_max=1000, special=False)
        if len(tails) == 0:
            continue
        s, t = 0, n - 1
        flow, side = maxflow(n, tails, heads, caps, s, t)
        assert side[s] and not side[t] and cut_value(side, tails, heads, caps) == flow
        C = sp.csr_array((caps.astype(np.int32), (tails, heads)), shape=(n, n))
        C.sum_duplicates()
        assert flow == maximum_flow(C, s, t).flow_value
        smf = max_flow.SimpleMaxFlow()
        smf.add_arcs_with_capacity(tails, heads, caps)
        smf.add_arc_with_capacity(t, s, 0)
        smf.solve(s, t)
        assert flow == smf.optimal_flow()


def test_bk_on_grid_graphs_with_large_capacities():
    """Vision-like graphs: 4-connected grid, every pixel tied to a terminal, capacities ~2^40."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        H, W = 20, 25
        n = H * W + 2
        s, t = n - 2, n - 1
        idx = np.arange(H * W).reshape(H, W)
        pairs = np.r_[np.c_[idx[:, :-1].ravel(), idx[:, 1:].ravel()], np.c_[idx[:-1].ravel(), idx[1:].ravel()]]
        u = rng.normal(0, 1, H * W)
        tails = np.r_[pairs[:, 0], pairs[:, 1], np.full(H * W, s), idx.ravel()]
        heads = np.r_[pairs[:, 1], pairs[:, 0], idx.ravel(), np.full(H * W, t)]
        scale = 2.0 ** 40
        caps = np.r_[np.full(2 * len(pairs), 0.3), np.maximum(u, 0), np.maximum(-u, 0)] * scale
        caps = np.rint(caps).astype(np.int64)
        f1, s1 = dinic_source_side(n, tails, heads, caps, s, t)
        f2, s2 = bk_source_side(n, tails, heads, caps, s, t)
        assert f1 == f2 and np.array_equal(s1, s2)


def test_expansion_graphs_same_cut_for_every_backend():
    """On α-expansion graphs (label costs, Potts edges) every backend gives a cut of the same energy
    and the two compiled max-flows the same labelling."""
    rng = np.random.default_rng(4)
    for _ in range(25):
        N, L = int(rng.integers(5, 60)), int(rng.integers(2, 8))
        D = rng.uniform(0, 5, (N, L))
        h = rng.uniform(0, 4, L) * (rng.random(L) < 0.8)
        e = rng.integers(0, N, (int(rng.integers(0, 3 * N)), 2))
        e = np.unique(np.sort(e[e[:, 0] != e[:, 1]], axis=1), axis=0)
        w = rng.uniform(0, 2, len(e))
        f = rng.integers(0, max(1, L - 2), N)
        for alpha in range(L):
            out = {b: G.expansion_move(D, h, e, w, f, alpha, b) for b in ("numba", "bk", "ortools", "scipy")}
            assert np.array_equal(out["numba"][0], out["bk"][0])
            ref = out["scipy"][1]
            for b, (_, value, tol) in out.items():
                assert value == pytest.approx(ref, abs=1e-7 + 4 * tol)


def test_alpha_expansion_bk_identical_to_dinic():
    rng = np.random.default_rng(5)
    for _ in range(6):
        N, L = 80, 10
        D = rng.uniform(0, 5, (N, L))
        h = rng.uniform(0, 6, L)
        e = rng.integers(0, N, (200, 2))
        e = np.unique(np.sort(e[e[:, 0] != e[:, 1]], axis=1), axis=0)
        w = rng.uniform(0, 1, len(e))
        a = G.alpha_expansion(D, h, e, w, backend="dinic")
        b = G.alpha_expansion(D, h, e, w, backend="bk")
        assert np.array_equal(a.labels, b.labels) and np.array_equal(a.trace, b.trace)
