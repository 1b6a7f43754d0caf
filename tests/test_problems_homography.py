"""Homography (eqs. 13-16): rows reproduce the pixel residual and cheirality exactly."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import fitmatch
from fitmatch.engines.lp import KSlackLP
from fitmatch.errors import InputError
from fitmatch.geometry.homography import apply_homography

from _kslack_helpers import H_TRUE, homography_data


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10 ** 6))
def test_zero_slack_iff_within_eps_and_in_front(seed):
    rng = np.random.default_rng(seed)
    n = 30
    src = rng.uniform(0, 500, (n, 2))
    dst = rng.uniform(0, 500, (n, 2))
    prob = fitmatch.Homography(src, dst, 3.0)
    rows = prob.rows()
    lp = KSlackLP(rows.A, rows.b, rows.owner, n, k=1)
    # a random H near ones mapping src roughly onto dst, and its normalised vector
    Hn = np.eye(3) + rng.normal(scale=0.3, size=(3, 3)); Hn[2, 2] = 1.0
    w = Hn.ravel()[:8]
    H = prob.model_from_vector(w)
    assert H[2, 2] == 1.0
    slack = lp.tight_slacks(w, np.arange(n))
    r = prob.residuals(H)
    depth = (np.c_[prob.src_n, np.ones(n)] @ Hn[2])
    ok = (r <= 3.0) & (depth > 0)
    assert np.array_equal(slack <= 1e-12, ok | ((depth > 0) & np.isclose(r, 3.0)))
    # where cheirality holds, the slack is exactly the scaled excess (15)
    front = depth > 0
    excess = np.maximum(r - 3.0, 0) * prob.T2[0, 0] * depth
    np.testing.assert_allclose(slack[front], excess[front], rtol=1e-9, atol=1e-12)


def test_exact_data_give_true_h():
    src, dst, _ = homography_data(50, 0.0, 2.0, 1, noise=0.0)
    prob = fitmatch.Homography(src, dst, 2.0)
    res = fitmatch.kslack(prob, k=5)
    assert res.inliers.all() and res.n_lps == 1
    assert np.all(prob.residuals(H_TRUE) < 1e-9)
    assert np.all(prob.residuals(res.model) <= 2.0 * (1 + 1e-6))


def test_residual_in_pixels_and_cheirality_inf():
    src = np.array([[0., 0.], [100., 0.], [0., 100.], [100., 100.], [300., 50.]])
    H = np.array([[1., 0., 0.], [0., 1., 0.], [-1 / 200., 0., 1.]])  # vanishing line x = 200
    dst = apply_homography(H, src[:4])
    dst = np.r_[dst, [[0., 0.]]]
    prob = fitmatch.Homography(src, dst, 1.0)
    r = prob.residuals(H)
    assert np.allclose(r[:4], 0) and r[4] == np.inf
    assert np.all(np.isinf(prob.residuals(-H))[4:]) and np.allclose(prob.residuals(-H)[:4], 0)


def test_inputs_not_modified():
    src, dst, _ = homography_data(30, 0.2, 2.0, 4)
    s0, d0 = src.copy(), dst.copy()
    fitmatch.kslack(fitmatch.Homography(src, dst, 2.0), k=3)
    assert np.array_equal(src, s0) and np.array_equal(dst, d0)


@pytest.mark.parametrize("src,dst,eps,match", [
    (np.zeros((3, 2)), np.zeros((3, 2)), 2.0, "too few"),
    (np.c_[np.arange(6.), 2 * np.arange(6.)], np.random.default_rng(0).uniform(size=(6, 2)), 2.0, "src is degenerate"),
    (np.random.default_rng(0).uniform(size=(6, 2)), np.ones((6, 2)), 2.0, "dst is degenerate"),
    (np.random.default_rng(0).uniform(size=(6, 2)), np.random.default_rng(1).uniform(size=(5, 2)), 2.0, "same length"),
    (np.random.default_rng(0).uniform(size=(6, 3)), np.random.default_rng(1).uniform(size=(6, 2)), 2.0, "shape"),
    (np.r_[np.random.default_rng(0).uniform(size=(5, 2)), [[np.nan, 1]]], np.random.default_rng(1).uniform(size=(6, 2)), 2.0, "non-finite"),
    (np.random.default_rng(0).uniform(size=(6, 2)), np.random.default_rng(1).uniform(size=(6, 2)), 0.0, "eps"),
    (np.random.default_rng(0).uniform(size=(6, 2)), np.random.default_rng(1).uniform(size=(6, 2)), float("inf"), "eps"),
])
def test_bad_input(src, dst, eps, match):
    with pytest.raises(InputError, match=match):
        fitmatch.Homography(src, dst, eps)
