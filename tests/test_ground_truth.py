"""Section-4 ground truth on synthetic pairs with a known homography, planted outliers and
occlusions."""

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from fitmatch.algorithms.efm import synthetic_pair
from fitmatch.algorithms.efm_candidates import model_candidates
from fitmatch.errors import InputError
from fitmatch.evaluation.ground_truth import ground_truth
from fitmatch.features import Features


def _dense_objective(H, f1, f2, T):
    """The balanced AP (14) with dummies and the occlusion model, dense, by scipy."""
    n = max(len(f1), len(f2))
    C = np.full((n, n), T)
    l, r, c = model_candidates(H, f1.xy, f2.xy, f1.descriptors, f2.descriptors, T)
    C[l, r] = c
    i, j = linear_sum_assignment(C)
    return C[i, j].sum()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_planted_matches(seed):
    f1, f2, H, gt_true = synthetic_pair(n=150, seed=seed, noise=0.2, occluded=15)
    H0 = H.copy()
    H0[0, 2] += 0.3  # a start a fraction of a pixel off
    gt = ground_truth(f1, f2, [H0], threshold=2.0, n_restarts=3, seed=seed)
    got = {tuple(m) for m in gt.matches}
    want = {tuple(m) for m in gt_true}
    # every planted match within the threshold is found and nothing else
    assert len(got & want) >= 0.97 * len(want)
    assert len(got - want) <= 2
    # the objective kept is the optimum of (14) for the final model (independent dense solver)
    assert gt.objective[0] == pytest.approx(_dense_objective(gt.models[0], f1, f2, 2.0), rel=1e-9)
    # restarts: the lowest is kept, and it is no worse than one assignment at the start model
    assert gt.objective[0] == pytest.approx(min(gt.restart_objectives[0]))
    assert gt.objective[0] <= _dense_objective(H0, f1, f2, 2.0) + 1e-9


def test_two_regions():
    fa, fb, Ha, ga = synthetic_pair(n=80, seed=3, n_outliers_left=0, n_outliers_right=0, occluded=5, size=300)
    Hb = np.array([[1.0, 0.0, 40.0], [0.0, 1.0, -20.0], [0.0, 0.0, 1.0]])
    fc, fd, _, gb = synthetic_pair(n=80, seed=4, H=Hb, n_outliers_left=0, n_outliers_right=0, occluded=5, size=300)
    shift = np.array([400.0, 0.0])
    f1 = Features(np.vstack([fa.xy, fc.xy + shift]), np.vstack([fa.descriptors, fc.descriptors]))
    T2 = np.array([[1, 0, 400.0], [0, 1, 0], [0, 0, 1]])
    Hb_shift = T2 @ Hb @ np.linalg.inv(T2)
    f2 = Features(np.vstack([fb.xy, fd.xy + shift]), np.vstack([fb.descriptors, fd.descriptors]))
    m1 = np.r_[np.ones(len(fa), bool), np.zeros(len(fc), bool)]
    m2 = np.r_[np.ones(len(fb), bool), np.zeros(len(fd), bool)]
    gt = ground_truth(f1, f2, [Ha, Hb_shift], threshold=2.0, regions=[(m1, m2), (~m1, ~m2)], n_restarts=2)
    want = {tuple(m) for m in ga} | {(a + len(fa), b + len(fb)) for a, b in gb}
    got = {tuple(m) for m in gt.matches}
    assert len(got & want) >= 0.97 * len(want) and len(got - want) <= 2
    assert set(np.unique(gt.labels).tolist()) == {0, 1}


def test_bad_input():
    f1, f2, H, _ = synthetic_pair(n=30, seed=0)
    with pytest.raises(InputError, match="threshold"):
        ground_truth(f1, f2, [H], threshold=0.0)
    with pytest.raises(InputError, match="descriptor"):
        ground_truth(f1, Features(f2.xy, f2.descriptors[:, :10]), [H])
    with pytest.raises(InputError):
        ground_truth(f1, f2, [H, H])
    with pytest.raises(InputError):
        ground_truth(f1, f2, [np.full((3, 3), np.nan)])


def test_start_sigma_sequence_widens_restarts_and_keeps_the_lowest():
    f1, f2, H, _ = synthetic_pair(n=120, seed=7, noise=0.2, occluded=10)
    H0 = H.copy()
    H0[0, 2] += 0.3
    one = ground_truth(f1, f2, [H0], threshold=2.0, n_restarts=5, seed=1, start_sigma=1.0)
    cyc = ground_truth(f1, f2, [H0], threshold=2.0, n_restarts=5, seed=1, start_sigma=[1.0, 4.0])
    # restart 0 starts from H0 in both; restart 1 draws the same perturbation (sigma 1, same seed)
    assert cyc.restart_objectives[0][:2] == pytest.approx(one.restart_objectives[0][:2])
    assert cyc.objective[0] == pytest.approx(min(cyc.restart_objectives[0]))
    assert cyc.objective[0] == pytest.approx(_dense_objective(cyc.models[0], f1, f2, 2.0), rel=1e-9)
    with pytest.raises(InputError, match="start_sigma"):
        ground_truth(f1, f2, [H0], start_sigma=[])
    with pytest.raises(InputError, match="start_sigma"):
        ground_truth(f1, f2, [H0], start_sigma=[1.0, -2.0])
