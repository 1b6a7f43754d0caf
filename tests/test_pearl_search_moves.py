"""PEARL-F search options: split samples in the restarts' proposals."""

import numpy as np
import pytest

import fitmatch
from fitmatch.datasets.synthetic import planted_motions
from fitmatch.errors import InputError
from fitmatch.geometry.graph import delaunay_edges, neighbour_lists
from fitmatch.models import FundamentalModel
from fitmatch.models.base import label_proposals
from fitmatch.models.fundamental import eight_point, sampson_distance


def test_split_samples_propose_each_of_two_motions_absorbed_by_one_model():
    src, dst, lab, Fs = planted_motions(seed=2, n_motions=2, per_motion=60, n_outliers=0, noise=0.0)
    labels = np.zeros(len(src), np.int64)                     # both motions under one label
    merged = eight_point(src, dst)
    nbrs = neighbour_lists(len(src), delaunay_edges(src), 1)
    M = FundamentalModel()

    def cover(F, k):
        return np.mean(sampson_distance([F], src[lab == k], dst[lab == k])[:, 0] < 1.0)

    assert max(cover(merged, 1), cover(merged, 2)) < 0.9
    kw = dict(n_member=0, n_union=0, n_outlier=0, iterations=2)
    none = label_proposals(M, src, dst, labels, [merged], np.random.default_rng(0), 1.0, 1.0, nbrs, **kw)
    assert len(none) == 0                                     # n_split defaults to 0
    props = label_proposals(M, src, dst, labels, [merged], np.random.default_rng(0), 1.0, 1.0, nbrs,
                            n_split=20, **kw)
    assert 0 < len(props)
    assert max(cover(F, 1) for F in props) > 0.95 and max(cover(F, 2) for F in props) > 0.95
    # the samples stay inside the label: with motion 2 labelled outlier, a split proposal is
    # motion 1's matrix and none is motion 2's (the other roots of a 7-point sample fit neither)
    only1 = np.where(lab == 1, 0, -1)
    props1 = label_proposals(M, src, dst, only1, [merged], np.random.default_rng(1), 1.0, 1.0, nbrs,
                             n_split=10, **kw)
    assert max(cover(F, 1) for F in props1) > 0.95 and max(cover(F, 2) for F in props1) < 0.5


def test_pearl_split_proposals_only_enter_the_restarts():
    src, dst, lab, _ = planted_motions(seed=4, n_motions=3, per_motion=60, n_outliers=40, noise=0.5)
    kw = dict(model="fundamental", n_proposals=100, seed=4)
    r0 = fitmatch.pearl(src, dst, restarts=1, split_proposals=0, **kw)
    r1 = fitmatch.pearl(src, dst, restarts=1, split_proposals=10, **kw)
    k = r0.steps.index("restart")
    np.testing.assert_array_equal(r0.energy_trace[:k], r1.energy_trace[:k])   # the same first run
    assert r1.n_proposals > r0.n_proposals
    e = r1.energy_trace.sum(axis=1)
    assert np.all(np.diff(e) <= 1e-9 * max(1.0, abs(e[0])))
    with pytest.raises(InputError, match="split_proposals"):
        fitmatch.pearl(src, dst, split_proposals=-1, **kw)
    # the fundamental default draws 10 per model; the homography class does not restart
    default = fitmatch.pearl(src, dst, restarts=1, **kw)
    np.testing.assert_array_equal(default.energy_trace, r1.energy_trace)
