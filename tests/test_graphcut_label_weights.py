"""Per-label Potts factors (``label_weights``): moves optimal against brute force, pruning exact,
all-ones factors identical to plain Potts, PEARL's ``outlier_smoothness`` energy recomputed."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fitmatch.algorithms.pearl import pearl
from fitmatch.engines.graphcut import alpha_expansion, energy_parts, expansion_move
from fitmatch.errors import InputError
from fitmatch.geometry.homography import symmetric_transfer_error


def instance(rng, N, L, p_edge=0.4):
    D = rng.uniform(0, 3, (N, L))
    h = rng.uniform(0, 3, L) * (rng.random(L) > 0.2)
    pairs = [(i, j) for i in range(N) for j in range(i + 1, N) if rng.random() < p_edge]
    e = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    w = rng.uniform(0, 2, len(e))
    c = rng.uniform(0.5, 1.0, L)
    return D, h, e, w, c


def reference_energy(D, h, e, w, c, f):
    """The energy written out term by term."""
    data = sum(D[p, f[p]] for p in range(len(f)))
    smooth = sum(w[k] * min(c[f[p]], c[f[q]]) for k, (p, q) in enumerate(e) if f[p] != f[q])
    return data + smooth + sum(h[lab] for lab in set(f.tolist()))


def test_energy_parts_matches_the_written_out_energy():
    rng = np.random.default_rng(0)
    for _ in range(20):
        D, h, e, w, c = instance(rng, 9, 4)
        f = rng.integers(0, 4, 9)
        assert sum(energy_parts(D, h, e, w, f, c)) == pytest.approx(reference_energy(D, h, e, w, c, f), abs=1e-12)


@pytest.mark.parametrize("backend", ["numba", "bk", "scipy"])
def test_move_with_label_weights_is_the_best_binary_move(backend):
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(40):
        N, L = int(rng.integers(2, 8)), int(rng.integers(2, 5))
        D, h, e, w, c = instance(rng, N, L)
        f = rng.integers(0, L, N)
        for alpha in range(L):
            new, cut_value, _ = expansion_move(D, h, e, w, f, alpha, backend, c)
            best = min(reference_energy(D, h, e, w, c, np.where(np.array(x), alpha, f))
                       for x in itertools.product([False, True], repeat=N))
            E_new = reference_energy(D, h, e, w, c, new)
            assert np.all((new == f) | (new == alpha))
            assert E_new == pytest.approx(best, abs=1e-7)
            assert cut_value == pytest.approx(E_new, abs=1e-7)
            checked += 1
    assert checked > 100


def test_pruning_stays_exact_and_ones_equal_plain_potts():
    rng = np.random.default_rng(5)
    for _ in range(10):
        D, h, e, w, c = instance(rng, 40, 7, p_edge=0.12)
        c[-1] = 0.5                       # an "outlier" label with the smallest factor
        init = np.full(40, 6, np.int64)
        a = alpha_expansion(D, h, e, w, init_labels=init, label_weights=c)
        b = alpha_expansion(D, h, e, w, init_labels=init, label_weights=c, prune=False)
        assert np.array_equal(a.labels, b.labels) and a.energy == b.energy
        assert a.energy == pytest.approx(reference_energy(D, h, e, w, c, a.labels), abs=1e-9)
        for alpha in range(7):             # converged: no expansion lowers the energy
            new, _, _ = expansion_move(D, h, e, w, a.labels, alpha, "numba", c)
            assert reference_energy(D, h, e, w, c, new) >= a.energy - 1e-9
        p = alpha_expansion(D, h, e, w, init_labels=init)
        q = alpha_expansion(D, h, e, w, init_labels=init, label_weights=np.ones(7))
        assert np.array_equal(p.labels, q.labels) and p.energy == q.energy


def test_label_weights_outside_the_metric_range_are_rejected():
    D, h, e, w, c = instance(np.random.default_rng(1), 5, 3)
    for bad in ([0.4, 1.0, 1.0], [1.0, 1.0, 1.1], [1.0, 1.0]):
        with pytest.raises(InputError, match="label_weights"):
            alpha_expansion(D, h, e, w, label_weights=bad)


def test_pearl_outlier_smoothness_energy_and_bounds():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(0, 100, (40, 2)), rng.uniform(200, 300, (40, 2))
    src = np.vstack([a, b, rng.uniform(0, 300, (15, 2))])
    dst = np.vstack([a + 10, b - 20, rng.uniform(0, 300, (15, 2))])
    kw = dict(threshold=4.0, label_cost=20.0, smoothness=1.0, n_proposals=30, seed=1)
    r1 = pearl(src, dst, **kw)
    r2 = pearl(src, dst, outlier_smoothness=1.0, **kw)
    assert np.array_equal(r1.labels, r2.labels) and r1.energy == r2.energy
    r = pearl(src, dst, outlier_smoothness=0.5, **kw)
    # energy recomputed from the returned models, labels and graph
    d = np.array([symmetric_transfer_error(r.models[l], src[i:i + 1], dst[i:i + 1])[0] if l >= 0 else 4.0
                  for i, l in enumerate(r.labels)])
    d = np.minimum(d, 40.0)
    la, lb = r.labels[r.edges[:, 0]], r.labels[r.edges[:, 1]]
    cut = la != lb
    smooth = np.where((la < 0) | (lb < 0), 0.5, 1.0)[cut].sum()
    assert r.energy == pytest.approx(d.sum() + smooth + 20.0 * len(r.models), rel=1e-6)
    assert np.all(np.diff(r.energy_trace.sum(axis=1)) <= 1e-9)
    for bad in (0.4, 1.5):
        with pytest.raises(InputError, match="outlier_smoothness"):
            pearl(src, dst, outlier_smoothness=bad, **kw)
