"""ROC attributes and GQ (Isack & Boykov, section 5) against their definitions."""

import numpy as np
import pytest

from fitmatch.errors import InputError
from fitmatch.evaluation.roc import gq, gq_per_model, roc_attributes, ste_total, summarize
from fitmatch.geometry.homography import apply_homography, symmetric_transfer_error
from fitmatch.geometry.ste_refine import refine_homography_ste


def _brute(m, g, nl, nr):
    ms = {tuple(r) for r in m}
    gs = {tuple(r) for r in g}
    P = len(gs)
    N = nl * nr - P
    TP = len(ms & gs)
    FP = len(ms - gs)
    return P, N, TP, FP, TP / P, FP / N


@pytest.mark.parametrize("seed", range(20))
def test_roc_matches_definition(seed):
    rng = np.random.default_rng(seed)
    nl, nr = rng.integers(5, 40, 2)
    g = np.stack([rng.permutation(nl)[: min(nl, nr) // 2], rng.permutation(nr)[: min(nl, nr) // 2]], 1)
    m = np.vstack([g[rng.random(len(g)) < 0.6], np.stack([rng.integers(0, nl, 7), rng.integers(0, nr, 7)], 1)])
    r = roc_attributes(m, g, nl, nr)
    assert (r.P, r.N, r.TP, r.FP) == _brute(m, g, nl, nr)[:4]
    assert r.TPR == pytest.approx(r.TP / r.P) and r.FPR == pytest.approx(r.FP / r.N)
    assert r.P + r.N == nl * nr


def test_roc_perfect_and_empty():
    g = np.array([[0, 1], [1, 0], [2, 2]])
    r = roc_attributes(g, g, 3, 3)
    assert (r.TP, r.FP, r.TPR, r.FPR) == (3, 0, 1.0, 0.0)
    r = roc_attributes(np.zeros((0, 2), int), g, 3, 3)
    assert (r.TP, r.FP, r.TPR) == (0, 0, 0.0)
    # duplicates are counted once
    r = roc_attributes(np.vstack([g, g]), g, 3, 3)
    assert (r.TP, r.FP) == (3, 0)


def test_roc_bad_input():
    with pytest.raises(InputError):
        roc_attributes(np.array([[0, 5]]), np.array([[0, 0]]), 3, 3)
    with pytest.raises(InputError):
        roc_attributes(np.array([0, 1, 2]), np.array([[0, 0]]), 3, 3)


def _scene(seed=0, n=80):
    rng = np.random.default_rng(seed)
    H = np.array([[1.05, 0.1, 20.0], [-0.03, 0.97, 5.0], [2e-4, 1e-4, 1.0]])
    p = rng.uniform(0, 400, (n, 2))
    q = apply_homography(H, p) + rng.normal(0, 0.5, (n, 2))
    return H, p, q


def test_gq_is_one_for_the_reference_and_above_for_worse_models():
    H, p, q = _scene()
    Hgt = refine_homography_ste(H, p, q)  # the STE-optimal model on the GT matches
    assert gq(Hgt, Hgt, p, q) == 1.0
    for k in range(8):
        Hk = Hgt.copy()
        Hk[k // 3, k % 3] *= 1.01
        assert gq(Hk, Hgt, p, q) > 1.0
    assert ste_total(Hgt, p, q) == pytest.approx(np.sum(symmetric_transfer_error(Hgt, p, q)))


def test_gq_per_model_picks_the_best_estimate():
    H, p, q = _scene(1)
    Hgt = refine_homography_ste(H, p, q)
    bad = Hgt + np.diag([0.05, 0.0, 0.0])
    xy1, xy2 = p, q
    gt = np.stack([np.arange(len(p)), np.arange(len(p))], 1)
    g = gq_per_model([bad, Hgt], [Hgt], xy1, xy2, gt, np.zeros(len(p), int))
    assert g[0] == pytest.approx(1.0)
    assert np.isinf(gq_per_model([], [Hgt], xy1, xy2, gt, np.zeros(len(p), int))[0])


def test_summarize():
    s = summarize([1.0, 2.0, 4.0])
    assert s == {"median": 2.0, "mean": pytest.approx(7 / 3), "variance": pytest.approx(np.var([1, 2, 4]))}
