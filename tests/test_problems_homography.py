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
    delta = prob.min_depth
    # the depth ratio to the centroid, computed in pixels from H alone, is the normalised depth
    lam = (np.c_[src, np.ones(n)] @ H[2]) / (np.r_[src.mean(axis=0), 1.0] @ H[2])
    np.testing.assert_allclose(lam, depth, rtol=1e-9, atol=1e-12)
    # zero slack <=> within eps and at least the depth margin in front
    ok = (r <= 3.0) & (depth >= delta)
    assert np.array_equal(slack <= 1e-12, ok | ((depth >= delta) & np.isclose(r, 3.0)))
    # zero slack always means a finite residual within eps (what kslack's final check needs)
    assert np.all(r[slack <= 1e-12] <= 3.0 * (1 + 1e-9))
    # beyond the margin, the slack is exactly the scaled excess (15); behind it, (16) counts too
    front = depth >= delta
    excess = np.maximum(r - 3.0, 0) * prob.T2[0, 0] * depth
    np.testing.assert_allclose(slack[front], excess[front], rtol=1e-9, atol=1e-12)
    assert np.all(slack[~front] >= delta - depth[~front] - 1e-12)


def test_singular_h_through_a_datum_has_positive_slack():
    """At depth 0 rows (15) allow H u_i = 0 (a singular H whose kernel is datum i); the
    paper's (16) ``-h3.u <= s`` gave that datum zero slack although it is mapped nowhere."""
    rng = np.random.default_rng(3)
    src = rng.uniform(0, 500, (8, 2))
    dst = rng.uniform(0, 500, (8, 2))
    prob = fitmatch.Homography(src, dst, 2.0)
    u0 = np.r_[prob.src_n[0], 1.0]
    # rows of the normalised H orthogonal to u0, with h33 = 1: h3 = (a, b, 1), a x0 + b y0 = -1
    h3 = np.r_[-u0[:2] / (u0[:2] @ u0[:2]), 1.0]
    P = np.eye(3) - np.outer(u0, u0) / (u0 @ u0)
    Hn = np.vstack([P @ rng.normal(size=3), P @ rng.normal(size=3), h3])
    assert np.allclose(Hn @ u0, 0)
    rows = prob.rows()
    lp = KSlackLP(rows.A, rows.b, rows.owner, 8, k=1)
    slack = lp.tight_slacks(Hn.ravel()[:8], np.arange(8))
    # mapped nowhere: inf, or (rounding leaves a depth of ~1e-17) a huge finite residual
    assert not prob.residuals(prob.model_from_vector(Hn.ravel()[:8]))[0] <= 2.0
    np.testing.assert_allclose(slack[0], prob.min_depth, rtol=1e-9)
    # a smaller margin moves the slack with it
    prob2 = fitmatch.Homography(src, dst, 2.0, min_depth=1e-6)
    rows2 = prob2.rows()
    slack2 = KSlackLP(rows2.A, rows2.b, rows2.owner, 8, k=1).tight_slacks(Hn.ravel()[:8], np.arange(8))
    np.testing.assert_allclose(slack2[0], 1e-6, rtol=1e-6)


# Random matches (no model): before the depth margin kslack ended on these with an inlier at
# depth 0 ("final model does not fit 1 returned inlier (residual inf)") or a tiny positive
# depth (finite but huge residual: seed 2). Same failure as SIFT LePoint3 / graf1-5.
@pytest.mark.parametrize("seed", [2, 4, 14, 21])
def test_kslack_on_random_matches_passes_its_final_check(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(6, 16))
    src = rng.uniform(0, 640, (n, 2))
    dst = rng.uniform(0, 480, (n, 2))
    prob = fitmatch.Homography(src, dst, 2.0)
    res = fitmatch.kslack(prob, k=0.1)          # raised SolverError before the margin
    assert res.inliers.any()
    assert res.max_inlier_residual <= 2.0 * (1 + 1e-4)
    H = res.model
    lam = (np.c_[src, np.ones(n)] @ H[2]) / (np.r_[src.mean(axis=0), 1.0] @ H[2])
    assert np.all(lam[res.inliers] >= prob.min_depth * (1 - 1e-6))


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


@pytest.mark.parametrize("min_depth", [0.0, -1e-3, 1.0, 2.0, float("nan"), "1e-3"])
def test_bad_min_depth(min_depth):
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match="min_depth"):
        fitmatch.Homography(rng.uniform(size=(6, 2)), rng.uniform(size=(6, 2)), 2.0, min_depth=min_depth)
