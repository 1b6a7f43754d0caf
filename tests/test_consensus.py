"""Agreement between labellings and the medoid (fitmatch.engines.consensus)."""

import itertools

import numpy as np
import pytest

from fitmatch.engines.consensus import agreement, agreement_matrix, matched_count, medoid, vote
from fitmatch.errors import InputError
from fitmatch.evaluation.misclassification import misclassification


def brute_matched(a, b):
    """Best one-to-one label matching by enumerating every injection of the smaller label set."""
    ua, ub = list(np.unique(a)), list(np.unique(b))
    swap = len(ua) > len(ub)
    if swap:
        a, b, ua, ub = b, a, ub, ua
    best = 0
    for perm in itertools.permutations(ub, len(ua)):
        best = max(best, sum(int(np.sum((a == x) & (b == y))) for x, y in zip(ua, perm)))
    return best


@pytest.mark.parametrize("seed", range(40))
def test_matched_count_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 14))
    a = rng.integers(-1, int(rng.integers(1, 5)), n)
    b = rng.integers(-1, int(rng.integers(1, 5)), n)
    assert matched_count(a, b) == brute_matched(a, b)
    assert matched_count(a, b) == matched_count(b, a)


@pytest.mark.parametrize("seed", range(10))
def test_agreement_invariant_to_label_renaming(seed):
    rng = np.random.default_rng(seed)
    a = rng.integers(-1, 4, 50)
    b = np.where(rng.random(50) < 0.7, a, rng.integers(-1, 4, 50))
    ren_a = dict(zip(range(-1, 4), rng.permutation(np.arange(10, 15))))
    ren_b = dict(zip(range(-1, 4), rng.permutation(np.arange(-3, 2))))
    a2 = np.array([ren_a[x] for x in a])
    b2 = np.array([ren_b[x] for x in b])
    assert agreement(a2, b2) == agreement(a, b)
    assert agreement(a, a2) == 1.0
    assert agreement(a, b) == pytest.approx(1.0 - misclassification(a, b))


def test_agreement_matrix_symmetric_unit_diagonal():
    rng = np.random.default_rng(3)
    L = [rng.integers(-1, 3, 30) for _ in range(4)]
    A = agreement_matrix(L)
    assert np.allclose(A, A.T) and np.all(np.diag(A) == 1.0)
    assert A[1, 2] == agreement(L[1], L[2])


def test_medoid_of_identical_labellings_is_lowest_energy_or_first():
    lab = np.array([0, 0, 1, 1, -1, 2])
    renamed = np.array([5, 5, 3, 3, 0, 9])  # the same labelling, other names
    assert medoid([lab, renamed, lab]) == 0
    assert medoid([lab, renamed, lab], energies=[3.0, 1.0, 2.0]) == 1


def test_medoid_is_the_labelling_nearest_the_others():
    rng = np.random.default_rng(5)
    truth = rng.integers(-1, 3, 60)
    L = []
    for flips in (3, 12, 20, 1, 8):  # labellings at various distances from one centre
        x = truth.copy()
        idx = rng.choice(60, flips, replace=False)
        x[idx] = (x[idx] + 2) % 4 - 1
        L.append(x)
    score = agreement_matrix(L).sum(axis=1)
    want = int(np.argmax(score))
    assert np.sum(score == score.max()) == 1
    assert medoid(L) == want
    # the energies decide nothing when the agreement has one maximum
    assert medoid(L, energies=-np.arange(5.0)) == want
    assert medoid(L, energies=np.arange(5.0)) == want


def test_medoid_of_two_follows_energy():
    a, b = [0, 0, 1, 1], [0, 1, 1, 1]
    assert medoid([a, b], energies=[2.0, 1.0]) == 1
    assert medoid([a, b], energies=[1.0, 2.0]) == 0


def test_bad_input():
    with pytest.raises(InputError, match="equal length"):
        agreement([0, 1], [0, 1, 2])
    with pytest.raises(InputError, match="integers"):
        agreement([0.5, 1.0], [0, 1])
    with pytest.raises(InputError, match="energies"):
        medoid([[0, 1], [1, 0]], energies=[1.0])
    with pytest.raises(InputError, match="empty"):
        medoid([])


def test_vote_of_identical_labellings_is_the_reference():
    rng = np.random.default_rng(8)
    ref = rng.integers(-1, 4, 40)
    renamed = np.array([{-1: 7, 0: 3, 1: -1, 2: 0, 3: 9}[x] for x in ref])
    out = vote([ref, renamed, ref], reference=0)
    assert np.array_equal(out, ref)
    # named by the reference: the renamed copy as reference gives its names, its 1 = "-1" as outlier
    out1 = vote([ref, renamed, ref], reference=1)
    assert agreement(out1, renamed) == 1.0


@pytest.mark.parametrize("seed", range(10))
def test_vote_invariant_to_renaming_the_other_labellings(seed):
    rng = np.random.default_rng(seed)
    base = rng.integers(-1, 3, 30)
    L = [np.where(rng.random(30) < 0.75, base, rng.integers(-1, 3, 30)) for _ in range(4)]
    perm = dict(zip(range(-1, 3), rng.permutation(np.arange(20, 24))))
    L2 = [L[0]] + [np.array([perm[x] for x in y]) for y in L[1:]]
    assert np.array_equal(vote(L, 0), vote(L2, 0))


def test_vote_majority_by_hand():
    # the reference and a second labelling agree except on point 2; the third sides with the second
    a = np.array([0, 0, 0, 1, 1, -1])
    b = np.array([5, 5, 6, 6, 6, 8])
    c = np.array([1, 1, 2, 2, 2, 0])
    assert vote([a, b, c], 0).tolist() == [0, 0, 1, 1, 1, -1]
    # two labellings: ties go to the reference
    assert vote([a, b], 0).tolist() == a.tolist()
    # e (= f) matched to d: 3->0 (2 points), 1->1, 4->2; e's 0 has no partner left and votes
    # for the outlier label, which wins point 0 two to 1.5; point 4 goes to class 2
    d = np.array([0, 0, 0, 1, 1, 2])
    e = np.array([0, 3, 3, 1, 4, 4])
    assert vote([d, e, e.copy()], 0).tolist() == [-1, 0, 0, 1, 2, 2]
