"""EFMResult.model_matches / model_index_for: choosing the returned model that covers given points."""

import numpy as np
import pytest

from fitmatch.algorithms.efm.result import EFMResult
from fitmatch.errors import InputError
from fitmatch.features import Features


def _result(n_models, matches, labels):
    return EFMResult(models=[np.eye(3) * (k + 1) for k in range(n_models)], matches=np.asarray(matches, np.int64),
                     labels=np.asarray(labels, np.int64), energy=0.0, energy_trace=[], variant="efm1",
                     initial_matches=np.zeros((0, 2), np.int64),
                     refined_models=[np.eye(3) * (k + 1) for k in range(n_models)])


def _brute(points, xy1, matches, labels, n_models):
    """The documented rule, written out: nearest matched left feature per point, by a double loop."""
    votes = [0] * n_models
    for p in points:
        best, lab = np.inf, None
        for (i, _), h in zip(matches, labels):
            d = float(np.hypot(*(xy1[i] - p)))
            if d < best:
                best, lab = d, h
        votes[lab] += 1
    counts = [int(np.sum(np.asarray(labels) == k)) for k in range(n_models)]
    return max(range(n_models), key=lambda k: (votes[k], counts[k], -k))


@pytest.mark.parametrize("seed", range(30))
def test_model_index_for_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    n1, n_models = int(rng.integers(5, 60)), int(rng.integers(1, 5))
    xy1 = rng.uniform(0, 500, (n1, 2))
    k = int(rng.integers(1, n1 + 1))
    left = rng.choice(n1, k, replace=False)
    matches = np.c_[left, rng.integers(0, 100, k)]
    labels = rng.integers(0, n_models, k)
    pts = rng.uniform(0, 500, (int(rng.integers(1, 8)), 2))
    res = _result(n_models, matches, labels)
    assert res.model_index_for(pts, xy1) == _brute(pts, xy1, matches, labels, n_models)
    # the Features of image 1 and their coordinates give the same answer; so does any order of the matches
    f1 = Features(xy1, np.ones((n1, 4), np.float32), (500, 500))
    perm = rng.permutation(k)
    assert res.model_index_for(pts, f1) == _result(n_models, matches[perm], labels[perm]).model_index_for(pts, xy1)
    assert res.model_matches.tolist() == np.bincount(labels, minlength=n_models).tolist()


def test_model_index_for_regions_and_ties():
    # model 0: 5 matches on the left, model 1: 3 matches on the right
    xy1 = np.array([[10, 10], [12, 30], [15, 50], [20, 20], [25, 40], [400, 10], [410, 30], [420, 50.0]])
    res = _result(2, np.c_[np.arange(8), np.arange(8)], [0, 0, 0, 0, 0, 1, 1, 1])
    assert res.model_index_for([[405, 20]], xy1) == 1                  # a point among model 1's matches
    assert res.model_index_for([[0, 0], [30, 60]], xy1) == 0
    assert res.model_index_for([[0, 0], [430, 60]], xy1) == 0          # one vote each: more matches wins
    assert res.model_index_for([[0, 0], [430, 60], [400, 0]], xy1) == 1
    assert res.main_model is res.refined_models[0]


def test_model_index_for_input_checks():
    xy1 = np.zeros((3, 2))
    res = _result(1, [[0, 0], [2, 1]], [0, 0])
    with pytest.raises(InputError):
        res.model_index_for(np.zeros((0, 2)), xy1)
    with pytest.raises(InputError):
        res.model_index_for([[1.0, np.nan]], xy1)
    with pytest.raises(InputError):
        res.model_index_for([[1.0, 2.0]], np.zeros((2, 2)))             # match 2 indexes no feature
    empty = _result(0, np.zeros((0, 2)), [])
    assert empty.model_index_for([[1.0, 2.0]], xy1) is None
    assert empty.model_matches.tolist() == []


def test_image_pair_result_delegates_with_its_f1():
    from fitmatch.algorithms.efm.images import ImagePairResult

    xy1 = np.array([[10, 10], [12, 30], [400, 10], [410, 30.0]])
    f1 = Features(xy1, np.ones((4, 4), np.float32), (500, 500))
    res = _result(2, np.c_[np.arange(4), np.arange(4)], [0, 0, 1, 1])
    r = ImagePairResult(result=res, f1=f1, f2=f1, policy="plain")
    assert r.model_index_for([[405, 20]]) == 1 and r.model_index_for([[0, 0]]) == 0
