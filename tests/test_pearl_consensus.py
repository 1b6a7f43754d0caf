"""pearl(..., consensus_runs=R): R independent runs, the medoid labelling returned."""

import numpy as np
import pytest

from fitmatch import pearl
from fitmatch.algorithms.pearl_consensus import run_seeds
from fitmatch.datasets.synthetic import planted_motions, planted_planes
from fitmatch.engines.consensus import agreement
from fitmatch.errors import InputError
from fitmatch.evaluation.misclassification import misclassification


@pytest.fixture(scope="module")
def motions():
    src, dst, truth, _ = planted_motions(seed=3, n_motions=3, per_motion=40, n_outliers=30, noise=0.5)
    return src, dst, truth


def small(**kw):
    return dict(model="fundamental", n_proposals=60, restarts=0, **kw)


def test_result_is_the_medoid_of_the_runs_made_by_hand(motions):
    src, dst, _ = motions
    R = 4
    runs = [pearl(src, dst, seed=g, **small()) for g in run_seeds(5, R)]
    res = pearl(src, dst, seed=5, consensus_runs=R, **small())
    A = np.array([[agreement(a.labels, b.labels) for b in runs] for a in runs])
    score = A.sum(axis=1)
    best = np.flatnonzero(np.isclose(score, score.max()))
    k = best[np.argmin([runs[i].energy for i in best])]
    assert np.array_equal(res.labels, runs[k].labels)
    assert res.energy == runs[k].energy
    assert all(np.array_equal(a, b) for a, b in zip(res.models, runs[k].models))


def test_run_seeds_prefix_and_determinism():
    a = [g.integers(0, 2**32, 3) for g in run_seeds(7, 5)]
    b = [g.integers(0, 2**32, 3) for g in run_seeds(7, 3)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], a[1])
    g1, g2 = np.random.default_rng(1), np.random.default_rng(1)
    c = [g.integers(0, 2**32, 3) for g in run_seeds(g1, 2)]
    d = [g.integers(0, 2**32, 3) for g in run_seeds(g2, 2)]
    assert all(np.array_equal(x, y) for x, y in zip(c, d))


def test_deterministic_per_seed_and_finds_the_motions():
    src, dst, truth, _ = planted_motions(seed=0, n_motions=2, per_motion=40, n_outliers=10)
    r1 = pearl(src, dst, seed=2, consensus_runs=3, model="fundamental", n_proposals=100)
    r2 = pearl(src, dst, seed=2, consensus_runs=3, model="fundamental", n_proposals=100)
    assert np.array_equal(r1.labels, r2.labels) and r1.energy == r2.energy
    assert len(r1.models) == 2 and misclassification(r1.labels, truth) <= 0.05
    assert r1.seconds > 0


def test_one_run_is_the_plain_run():
    src, dst, truth, _ = planted_planes(seed=1)
    a = pearl(src, dst, seed=4, n_proposals=40)
    b = pearl(src, dst, seed=4, n_proposals=40, consensus_runs=1)
    assert np.array_equal(a.labels, b.labels) and a.energy == b.energy
    assert np.array_equal(a.energy_trace, b.energy_trace)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_bad_consensus_runs(bad, motions):
    src, dst, _ = motions
    with pytest.raises(InputError, match="consensus_runs"):
        pearl(src, dst, seed=0, consensus_runs=bad, **small())
