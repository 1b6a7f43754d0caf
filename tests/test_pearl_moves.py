"""Restart proposals that improve a labelling's models (fitmatch.algorithms.pearl_moves)."""

import itertools

import numpy as np
import pytest

from fitmatch.algorithms.pearl import pearl
from fitmatch.algorithms.pearl_moves import cluster_proposals, two_means
from fitmatch.datasets.synthetic import planted_motions
from fitmatch.errors import InputError
from fitmatch.evaluation.misclassification import misclassification
from fitmatch.models import get_model

M = get_model("fundamental")
T = 5.0


def n_inliers(F, src, dst, mask):
    return int((M.costs([F], src[mask], dst[mask])[:, 0] < T).sum())


def test_two_means_is_a_lloyd_fixpoint_and_the_best_split_of_separated_groups():
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = np.r_[rng.normal(0, 1, (6, 2)), rng.normal(0, 1, (5, 2)) + rng.uniform(8, 12, 2)]
        side = two_means(p)
        a, b = p[~side].mean(axis=0), p[side].mean(axis=0)
        closer_b = ((p - b) ** 2).sum(axis=1) < ((p - a) ** 2).sum(axis=1)
        assert np.array_equal(closer_b, side)               # every point is with its nearer centroid
        # brute force over all two-way partitions: the separated groups are the best one
        best, best_sse = None, np.inf
        for r in range(1, len(p)):
            for c in itertools.combinations(range(len(p)), r):
                m = np.zeros(len(p), bool)
                m[list(c)] = True
                sse = ((p[m] - p[m].mean(0)) ** 2).sum() + ((p[~m] - p[~m].mean(0)) ** 2).sum()
                if sse < best_sse - 1e-12:
                    best, best_sse = m, sse
        assert np.array_equal(side, best) or np.array_equal(side, ~best)


def test_cluster_proposals_split_a_model_that_holds_two_motions():
    src, dst, truth, Fs = planted_motions(seed=2, n_motions=2, per_motion=40, n_outliers=15)
    labels = np.where(truth > 0, 0, -1)                 # one model for both motions
    props = cluster_proposals(M, src, dst, labels, [Fs[0]], T)
    for k in (1, 2):
        assert max(n_inliers(P, src, dst, truth == k) for P in props) >= 38
    # a model with too few matches to split gives nothing
    small = np.where(np.arange(len(src)) < 20, 0, -1)
    assert cluster_proposals(M, src, dst, small, [Fs[0]], T) == []


def test_pearl_cluster_splits_change_only_the_restarts_and_never_raise_the_energy():
    src, dst, lab, _ = planted_motions(seed=4, n_motions=3, per_motion=60, n_outliers=40, noise=0.5)
    kw = dict(model="fundamental", n_proposals=100, seed=4, restarts=1)
    r0 = pearl(src, dst, **kw)
    r1 = pearl(src, dst, cluster_splits=True, **kw)
    k = r0.steps.index("restart")
    np.testing.assert_array_equal(r0.energy_trace[:k], r1.energy_trace[:k])   # the same first run
    e = r1.energy_trace.sum(axis=1)
    assert np.all(np.diff(e) <= 1e-9 * max(1.0, abs(e[0])))
    assert r1.n_proposals > r0.n_proposals
    assert len(r1.models) == 3 and misclassification(r1.labels, lab) <= 0.05
    # off by default
    np.testing.assert_array_equal(pearl(src, dst, cluster_splits=False, **kw).energy_trace, r0.energy_trace)
    with pytest.raises(InputError, match="cluster_splits"):
        pearl(src, dst, cluster_splits=2, **kw)
