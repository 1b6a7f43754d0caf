"""Per-model label costs from each model's support (engines.graphcut.support_label_costs,
pearl(label_cost_support=)): against a direct count, and PEARL's energy recomputed from its output."""

import numpy as np
import pytest

from fitmatch.algorithms.pearl import pearl
from fitmatch.engines.graphcut import support_label_costs
from fitmatch.errors import InputError
from fitmatch.geometry.homography import symmetric_transfer_error


def test_support_label_costs_against_a_direct_count():
    rng = np.random.default_rng(0)
    D = rng.uniform(0, 10, (50, 7))
    phi = rng.uniform(2, 8, 50)
    for s in (1.0, 7.5, 30.0, 200.0):
        h = support_label_costs(D, phi, 40.0, s)
        for k in range(D.shape[1]):
            n = sum(1 for p in range(50) if D[p, k] < phi[p])
            assert h[k] == pytest.approx(40.0 * min(1.0, n / s))
    assert np.all(support_label_costs(D, 5.0, 40.0, None) == 40.0)
    assert np.all(support_label_costs(D, 5.0, 40.0, 1e-9) == 40.0)   # any support pays β
    assert np.all(support_label_costs(D, -1.0, 40.0, 10.0) == 0.0)   # nothing explained: free
    assert np.all(support_label_costs(D, -1.0, 40.0, 10.0, floor=15.0) == 15.0)
    assert np.all(support_label_costs(D, -1.0, 40.0, 10.0, floor=99.0) == 40.0)  # the floor is capped at β


def test_pearl_label_cost_support_energy():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(0, 100, (40, 2)), rng.uniform(200, 300, (12, 2))
    src = np.vstack([a, b, rng.uniform(0, 300, (15, 2))])
    dst = np.vstack([a + 10, b - 20, rng.uniform(0, 300, (15, 2))])
    kw = dict(threshold=4.0, label_cost=20.0, smoothness=1.0, n_proposals=30, seed=1)
    r1 = pearl(src, dst, **kw)
    r2 = pearl(src, dst, label_cost_support=None, **kw)
    assert np.array_equal(r1.labels, r2.labels) and r1.energy == r2.energy
    for s, floor in ((10.0, None), (60.0, None), (60.0, 0.0), (60.0, 5.0)):
        r = pearl(src, dst, label_cost_support=s, label_cost_floor=floor, **kw)
        least = 4 * 4.0 if floor is None else floor   # default: the minimal sample (4 matches) times T
        # energy recomputed from the returned models, labels and graph
        E = np.array([symmetric_transfer_error(H, src, dst) for H in r.models]).T.reshape(len(src), -1)
        d = np.array([min(E[i, l], 40.0) if l >= 0 else 4.0 for i, l in enumerate(r.labels)])
        smooth = float((r.labels[r.edges[:, 0]] != r.labels[r.edges[:, 1]]).sum())
        label = sum(max(least, 20.0 * min(1.0, np.sum(np.minimum(E[:, k], 40.0) < 4.0) / s))
                    for k in range(len(r.models)))
        assert r.label == pytest.approx(label, rel=1e-9)
        assert r.energy == pytest.approx(d.sum() + smooth + label, rel=1e-6)
        assert np.all(np.diff(r.energy_trace.sum(axis=1)) <= 1e-9 * max(1.0, r.energy_trace[0].sum()))
    with pytest.raises(InputError, match="label_cost_support"):
        pearl(src, dst, label_cost_support=0.0, **kw)
