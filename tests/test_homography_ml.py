"""Maximum-likelihood homography refinement (geometry.homography_ml) against independent solvers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import least_squares

from fitmatch.errors import InputError
from fitmatch.geometry import homography_ml as hm
from fitmatch.geometry.homography import apply_homography, dlt_homography

H_TRUE = np.array([[1.05, 0.08, 12.0], [-0.04, 0.97, -7.0], [2e-4, -1e-4, 1.0]])


def noisy_pair(n=150, sigma=0.6, seed=0):
    rng = np.random.default_rng(seed)
    src = rng.uniform(0, 600, (n, 2))
    dst = apply_homography(H_TRUE, src)
    return src + rng.normal(0, sigma, src.shape), dst + rng.normal(0, sigma, dst.shape)


def grid_error(H, H_ref, size=600.0, n=12):
    g = np.stack(np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n)), -1).reshape(-1, 2)
    return float(np.linalg.norm(apply_homography(H, g) - apply_homography(H_ref, g), axis=1).mean())


def gold_standard_scipy(src, dst, H0):
    """The Gold Standard with point corrections (H&Z alg. 4.3): minimise over H (8 entries, h33 = 1)
    and the corrected points x_hat the 4-d distance sum ||x - x_hat||^2 + ||x' - H x_hat||^2."""
    n = len(src)

    def fun(z):
        H = np.append(z[:8], 1.0).reshape(3, 3)
        xh = z[8:].reshape(n, 2)
        return np.concatenate([(src - xh).ravel(), (dst - apply_homography(H, xh)).ravel()])

    z0 = np.concatenate([(H0 / H0[2, 2]).ravel()[:8], src.ravel()])
    sol = least_squares(fun, z0, method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    return np.append(sol.x[:8], 1.0).reshape(3, 3)


def test_sampson_distance_is_exact_for_an_affine_map():
    # x' = A x + t is linear in (x, y, x', y'): the Sampson distance is then the exact distance of
    # the 4-d point to the 2-d affine subspace {(p, A p + t)}, computed here by least squares
    rng = np.random.default_rng(1)
    A, t = np.array([[1.2, 0.1], [-0.3, 0.9]]), np.array([4.0, -2.0])
    H = np.block([[A, t[:, None]], [np.zeros((1, 2)), np.ones((1, 1))]])
    src, dst = rng.uniform(0, 100, (20, 2)), rng.uniform(0, 100, (20, 2))
    d = hm.sampson_distances(H, src, dst)
    B = np.vstack([np.eye(2), A])           # subspace basis: (p, A p)
    for i in range(len(src)):
        X = np.r_[src[i], dst[i] - t]
        p = np.linalg.lstsq(B, X, rcond=None)[0]
        assert d[i] == pytest.approx(np.linalg.norm(X - B @ p), rel=1e-9)


def test_sampson_fit_agrees_with_the_gold_standard_point_correction_solver():
    src, dst = noisy_pair(80, sigma=0.8, seed=2)
    H_s = hm.refine_homography(src, dst, cost="sampson")
    H_g = gold_standard_scipy(src, dst, dlt_homography(src, dst))
    # first-order approximation: far closer to the ML estimate than either is to the truth
    assert grid_error(H_s, H_g) < 0.02
    assert grid_error(H_g, H_TRUE) > 5 * grid_error(H_s, H_g)


def test_transfer_fit_matches_scipy_least_squares():
    src, dst = noisy_pair(60, sigma=0.5, seed=3)
    H = hm.refine_homography(src, dst, cost="transfer")

    def fun(z):
        return (apply_homography(np.append(z, 1.0).reshape(3, 3), src) - dst).ravel()

    ref = least_squares(fun, dlt_homography(src, dst).ravel()[:8], method="lm", xtol=1e-14, ftol=1e-14)
    Hr = np.append(ref.x, 1.0).reshape(3, 3)
    assert grid_error(H, Hr) < 1e-4
    assert np.sum(fun(H.ravel()[:8]) ** 2) <= np.sum(ref.fun ** 2) * (1 + 1e-8)


def test_sampson_fit_is_a_local_minimum_of_the_numpy_sampson_cost():
    src, dst = noisy_pair(50, sigma=1.0, seed=4)
    H = hm.refine_homography(src, dst)

    def cost(M):
        return float(np.sum(hm.sampson_distances(M, src, dst) ** 2))

    assert cost(H) < cost(dlt_homography(src, dst))
    rng = np.random.default_rng(0)
    for _ in range(20):
        P = H * (1 + rng.normal(scale=1e-6, size=(3, 3)))
        assert cost(P / P[2, 2]) >= cost(H) - 1e-9


def test_zero_weights_remove_correspondences():
    src, dst = noisy_pair(60, sigma=0.5, seed=5)
    dst = dst.copy()
    dst[:10] += 25.0                       # gross outliers
    w = np.ones(60)
    w[:10] = 0.0
    H_w = hm.refine_homography(src, dst, cost="sampson", weights=w)
    H_c = hm.refine_homography(src[10:], dst[10:], cost="sampson")
    assert grid_error(H_w, H_c) < 1e-4
    with pytest.raises(InputError, match="weights"):
        hm.refine_homography(src, dst, weights=-w)
    with pytest.raises(InputError, match="cost"):
        hm.refine_homography(src, dst, cost="l1")


def test_robust_sigma_recovers_the_noise_scale_with_outliers():
    rng = np.random.default_rng(6)
    src, dst = noisy_pair(600, sigma=0.7, seed=6)
    dst = dst.copy()
    dst[:150] = rng.uniform(0, 600, (150, 2))   # 25 % outliers
    d = hm.sampson_distances(H_TRUE, src, dst)
    # Sampson distance of a 4-d Gaussian residual (sigma per coordinate) has the scale sigma
    assert hm.robust_sigma(d[150:]) == pytest.approx(0.7, rel=0.1)
    assert hm.robust_sigma(d[90:]) == pytest.approx(0.7, rel=0.15)      # 10 % outliers: biased, bounded
    H, sigma, kept = hm.ml_homography(src, dst, H_TRUE, trim=np.sqrt(hm.CHI2_2_Q99))
    assert sigma == pytest.approx(0.7, rel=0.15)
    assert kept[:150].mean() < 0.05 and kept[150:].mean() > 0.95
    assert grid_error(H, H_TRUE) < 0.3


def test_magsac_weights_are_the_marginal_likelihood_over_sigma():
    # w(r) ~ int_{r/k}^{sigma_max} chi_4(r | sigma) d sigma, chi_n density ~ sigma^-n r^(n-1) exp(-r^2 / 2 sigma^2)
    smax, k, n = 1.3, hm.MAGSAC_K, hm.MAGSAC_DOF

    def marginal(r):
        return quad(lambda s: s ** -n * r ** (n - 1) * np.exp(-r * r / (2 * s * s)), r / k, smax)[0]

    rs = np.array([0.2, 0.7, 1.5, 3.0, 4.5])
    w = hm.magsac_weights(rs, smax)
    ref = np.array([marginal(r) for r in rs])
    assert np.allclose(w / w[0], ref / ref[0], rtol=1e-6)
    assert hm.magsac_weights([0.0], smax)[0] == 1.0
    assert hm.magsac_weights([k * smax + 1e-9], smax)[0] == 0.0
    assert np.all(np.diff(hm.magsac_weights(np.linspace(0, 6, 50), smax)) <= 0)


def test_sigma_consensus_ignores_gross_outliers():
    src, dst = noisy_pair(200, sigma=0.4, seed=7)
    dst = dst.copy()
    dst[:40] += np.array([30.0, -20.0])
    H = hm.sigma_consensus_homography(src, dst, H_TRUE * 1.0001, sigma_max=1.0)
    assert grid_error(H, hm.refine_homography(src[40:], dst[40:])) < 0.2


def test_consensus_search_lowers_the_msac_cost_of_its_starts_and_is_deterministic():
    rng = np.random.default_rng(8)
    src, dst = noisy_pair(300, sigma=0.5, seed=8)
    dst = dst.copy()
    dst[:120] = rng.uniform(0, 600, (120, 2))
    bad = H_TRUE.copy()
    bad[0, 2] += 6.0
    H1, c1, o1 = hm.consensus_search(src, dst, 2.0, starts=[bad], n_hypotheses=200, seed=3)
    H2, c2, o2 = hm.consensus_search(src, dst, 2.0, starts=[bad], n_hypotheses=200, seed=3)
    assert np.array_equal(H1, H2) and c1 == c2 and o1 == o2 == -1
    assert c1 == pytest.approx(hm.msac_score(H1, src, dst, 2.0))
    assert c1 < hm.msac_score(bad, src, dst, 2.0)
    assert grid_error(H1, H_TRUE) < 2.0
    # no samples: the best start is returned as it is
    H0, c0, o0 = hm.consensus_search(src, dst, 2.0, starts=[bad, H_TRUE], n_hypotheses=0)
    assert o0 == 1 and np.allclose(H0, H_TRUE)
    assert hm.consensus_search(src, dst, 2.0, n_hypotheses=0) == (None, float("inf"), -2)


def test_symmetric_fit_matches_the_scipy_symmetric_transfer_fit():
    from fitmatch.algorithms.robust_homography import lsq_homography

    src, dst = noisy_pair(70, sigma=0.7, seed=9)
    H = hm.refine_homography(src, dst, cost="symmetric")
    Hs = lsq_homography(src, dst)                     # scipy least_squares on the same cost

    def cost(M):
        return (np.sum((apply_homography(M, src) - dst) ** 2)
                + np.sum((apply_homography(np.linalg.inv(M), dst) - src) ** 2))

    assert grid_error(H, Hs) < 1e-3
    assert cost(H) <= cost(Hs) * (1 + 1e-7)


# --------------------------------------------------------------------------- compiled restoration, LO
def _python_readmit(src, dst, H, eps, rounds, cost, test):
    """The restoration loop written out with the numpy helpers (the reference for readmit_refit)."""
    from fitmatch.geometry.homography import is_degenerate_sample, max_abs_transfer_error, transfer_error

    def resid(H):
        if test == "reprojection":
            return transfer_error(H, src, dst)
        r = max_abs_transfer_error(H, src, dst)
        depth = src @ H[2, :2] + H[2, 2]
        ref = src.mean(axis=0) @ H[2, :2] + H[2, 2]
        r[~(depth * np.sign(ref) > 0)] = np.inf
        return r

    mask = resid(H) <= eps
    seen = []
    for _ in range(rounds):
        if mask.sum() < 4 or is_degenerate_sample(src[mask]) or is_degenerate_sample(dst[mask]):
            return H, mask, False
        seen.append(mask)
        H = hm.refine_homography(src[mask], dst[mask], H, cost=cost)
        mask = resid(H) <= eps
        if any(np.array_equal(mask, m) for m in seen):
            break
    return H, mask, True


@pytest.mark.parametrize("cost", ["sampson", "symmetric"])
@pytest.mark.parametrize("test", ["reprojection", "kslack"])
def test_readmit_refit_equals_the_python_restoration_loop(cost, test):
    rng = np.random.default_rng(5)
    src, dst = noisy_pair(200, sigma=0.8, seed=5)
    dst[:50] = rng.uniform(0, 600, (50, 2))                    # outliers
    H0 = H_TRUE + np.array([[0, 0, 1.5], [0, 0, -1.0], [0, 0, 0]])   # a start 1-2 px off
    H, mask, fits, ok = hm.readmit_refit(src, dst, H0, 2.0, rounds=5, cost=cost, inlier_test=test)
    Hp, maskp, okp = _python_readmit(src, dst, H0, 2.0, 5, cost, test)
    assert ok and okp and 1 <= fits <= 5
    assert np.array_equal(mask, maskp)
    assert grid_error(H, Hp) < 1e-6
    # every returned inlier is within eps of the returned H (the mask is that of H)
    r = np.linalg.norm(apply_homography(H, src) - dst, axis=1)
    assert np.all(r[mask] <= 2.0 * (np.sqrt(2) if test == "kslack" else 1.0))


def test_readmit_refit_stops_on_collinear_or_too_few_inliers():
    src = np.column_stack([np.arange(30.0), 2.0 * np.arange(30.0) + 1.0])   # all on a line
    src[:3] += [[0, 50], [20, -40], [-10, 30]]                               # 3 points off it
    dst = src + 5.0
    H0 = np.eye(3) + [[0, 0, 5.0], [0, 0, 5.0], [0, 0, 0]]
    H, mask, fits, ok = hm.readmit_refit(src[3:], dst[3:], H0, 1.0)
    assert not ok and fits == 0 and np.allclose(H, H0)
    H, mask, fits, ok = hm.readmit_refit(src, dst, H0, 1.0)
    assert ok and fits >= 1 and mask.all()


def test_local_optimisation_never_raises_the_search_cost():
    """LO only lowers the cost of the model it is applied to and every sample is still scored,
    so with the same seed the best cost with LO is <= the best cost without it."""
    rng = np.random.default_rng(11)
    for seed in range(6):
        src, dst = noisy_pair(160, sigma=0.7, seed=seed)
        dst[:60] = rng.uniform(0, 600, (60, 2))
        start = H_TRUE + np.array([[0, 0, 4.0], [0, 0, 0], [0, 0, 0]])
        H0, c0, _ = hm.consensus_search(src, dst, 1.0, starts=[start], n_hypotheses=60, sample_size=8, seed=seed)
        H1, c1, _ = hm.consensus_search(src, dst, 1.0, starts=[start], n_hypotheses=60, sample_size=8, seed=seed,
                                        lo_rounds=3, lo_threshold=2.0)
        assert c1 <= c0 + 1e-9
        assert abs(c1 - hm.msac_score(H1, src, dst, 1.0)) < 1e-6 * max(1.0, c1)
