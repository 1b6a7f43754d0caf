"""pearl(..., consensus_runs=R): R independent runs, the medoid labelling returned."""

import itertools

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


@pytest.mark.parametrize("R", [2, 4])
def test_result_is_the_vote_of_the_runs_made_by_hand(motions, R):
    src, dst, _ = motions
    runs = [pearl(src, dst, seed=g, consensus_runs=1, **small()) for g in run_seeds(5, R)]
    res = pearl(src, dst, seed=5, consensus_runs=R, **small())
    A = np.array([[agreement(a.labels, b.labels) for b in runs] for a in runs])
    score = A.sum(axis=1)
    best = np.flatnonzero(np.isclose(score, score.max()))
    k = best[np.argmin([runs[i].energy for i in best])]
    # by hand: each match's label in run k's names, by majority over the runs (ties: run k's)
    ref = runs[k].labels
    names = np.unique(ref)
    votes = np.zeros((len(ref), len(names) + 1))
    for r in runs:
        C = np.array([[np.sum((r.labels == x) & (ref == y)) for y in names] for x in np.unique(r.labels)])
        best_total, best_map = -1, None
        for perm in itertools.permutations(range(max(len(C), len(names)))):   # brute-force matching
            pairs = [(i, j) for i, j in enumerate(perm[:len(C)]) if j < len(names)]
            total = sum(C[i, j] for i, j in pairs)
            if total > best_total:
                best_total, best_map = total, dict(pairs)
        for p, x in enumerate(np.searchsorted(np.unique(r.labels), r.labels)):
            j = best_map.get(x, len(names))
            votes[p, len(names) if j < len(names) and names[j] == -1 else j] += 1
    own = np.searchsorted(names, ref)
    votes[np.arange(len(ref)), np.where(names[own] == -1, len(names), own)] += 0.5
    v = votes.argmax(axis=1)
    want = np.where(v < len(names), names[np.minimum(v, len(names) - 1)], -1)
    assert agreement(res.labels, want) == 1.0 and np.array_equal(res.labels < 0, want < 0)
    assert res.steps[-1] == "consensus" and res.energy == pytest.approx(res.energy_trace[-1].sum())
    # every model is its class's model refitted (or kept) on the voted matches
    assert len(res.models) == len(np.unique(res.labels[res.labels >= 0]))
    for i, F in enumerate(res.models):
        assert np.linalg.matrix_rank(F, tol=1e-9 * np.abs(F).max()) == 2


def test_energy_is_the_energy_of_the_returned_labelling(motions):
    src, dst, _ = motions
    res = pearl(src, dst, seed=1, consensus_runs=3, **small())
    # the same models as initial models, 0 proposals: the first trace row is all outliers; the
    # energy of the returned labelling computed the engine's way
    from fitmatch.engines.graphcut import energy_parts
    from fitmatch.models import get_model
    M = get_model("fundamental")
    D = np.c_[np.minimum(M.costs(res.models, src, dst, cap=10 * M.threshold), 10 * M.threshold),
              np.full(len(src), M.threshold)]
    h = np.r_[np.full(len(res.models), M.label_cost), 0.0]
    lab = np.where(res.labels < 0, len(res.models), res.labels)
    parts = energy_parts(D, h, res.edges, np.full(len(res.edges), M.smoothness), lab)
    assert sum(parts) == pytest.approx(res.energy, rel=1e-6)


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


def test_fundamental_default_is_five_runs_homography_one(motions):
    src, dst, _ = motions
    runs = [pearl(src, dst, seed=g, consensus_runs=1, model="fundamental", n_proposals=30)
            for g in run_seeds(0, 5)]
    res = pearl(src, dst, seed=0, model="fundamental", n_proposals=30)
    assert res.steps[-1] == "consensus" and res.n_proposals == sum(r.n_proposals for r in runs)
    h = pearl(*planted_planes(seed=1)[:2], seed=0, n_proposals=30)
    assert "consensus" not in h.steps


@pytest.mark.parametrize("kw", [dict(), dict(restarts=1, n_refresh=3), dict(local_sampling=False)])
def test_each_run_is_the_plain_call_on_its_stream(motions, kw):
    # the runs share the graph and the neighbour lists built once: each is still exactly the
    # single-run call on its random stream (the medoid's trace and steps; the consensus counts
    # the sum of the runs' proposals and rounds), with restarts and refreshes too
    src, dst, _ = motions
    opts = {**small(), **kw}
    runs = [pearl(src, dst, seed=g, consensus_runs=1, **opts) for g in run_seeds(7, 3)]
    res = pearl(src, dst, seed=7, consensus_runs=3, **opts)
    match = [k for k, r in enumerate(runs) if r.steps == res.steps[:-1]
             and np.array_equal(r.energy_trace, res.energy_trace[:-1])]
    assert match, "the consensus result's run trace is none of the plain runs' traces"
    assert res.n_proposals == sum(r.n_proposals for r in runs)
    assert res.n_iterations == sum(r.n_iterations for r in runs)
