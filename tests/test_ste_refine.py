"""The STE refit (fitmatch.geometry.ste_refine): analytic Jacobian against finite differences,
and the minimiser against the finite-difference LM on the same residuals (the earlier refit)."""

import numpy as np
import pytest
from scipy.optimize import least_squares

from fitmatch.geometry.homography import apply_homography, normalize_scale, normalizing_transform
from fitmatch.geometry.ste_refine import refine_homography_ste, ste_residuals, ste_sum


def _problem(rng, n):
    H = np.array([[1.0, 0.1, 20], [-0.05, 0.9, 5], [2e-4, -1e-4, 1.0]])
    H = H + rng.normal(0, 0.02, (3, 3)) * [[1, 1, 100], [1, 1, 100], [1e-3, 1e-3, 0]]
    p = rng.uniform(0, 800, (n, 2))
    q = apply_homography(H, p) + rng.normal(0, 0.5, (n, 2))
    out = rng.random(n) < 0.2
    q[out] += rng.normal(0, 1.5, (out.sum(), 2))
    H0 = H.copy()
    H0[0, 2] += rng.normal(0, 2)
    H0[2, 0] += rng.normal(0, 2e-5)
    return H0, p, q


def _fd_refit(H, src, dst, max_nfev):
    """The finite-difference LM on the same residuals (the refit before the analytic Jacobian)."""
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    a = src @ T1[:2, :2].T + T1[:2, 2]
    b = dst @ T2[:2, :2].T + T2[:2, 2]
    Hn = T2 @ normalize_scale(H) @ np.linalg.inv(T1)
    sol = least_squares(lambda x: ste_residuals(x, a, b, T1[0, 0], T2[0, 0]), (Hn / np.linalg.norm(Hn)).ravel(),
                        method="lm", max_nfev=9 * max_nfev)
    Hr = normalize_scale(np.linalg.inv(T2) @ sol.x.reshape(3, 3) @ T1)
    return Hr if ste_sum(Hr, src, dst) < ste_sum(H, src, dst) else H


@pytest.mark.parametrize("seed", range(4))
def test_jacobian_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(25, 2))
    x = (np.eye(3) + rng.normal(0, 0.1, (3, 3))).ravel()
    x /= np.linalg.norm(x)
    b = apply_homography(x.reshape(3, 3), a) + rng.normal(0, 0.05, (25, 2))
    s1, s2 = 0.01, 0.013
    r, J = ste_residuals(x, a, b, s1, s2, jac=True)
    assert np.allclose(r, ste_residuals(x, a, b, s1, s2))
    Jn = np.empty_like(J)
    for k in range(9):
        e = np.zeros(9)
        e[k] = 1e-7
        Jn[:, k] = (ste_residuals(x + e, a, b, s1, s2) - ste_residuals(x - e, a, b, s1, s2)) / 2e-7
    assert np.abs(J - Jn).max() <= 1e-6 * np.abs(Jn).max()


def test_residuals_are_smoothed_root_distances():
    rng = np.random.default_rng(5)
    p = rng.uniform(0, 300, (20, 2))
    H = np.array([[1.0, 0.02, 3.0], [0.01, 0.98, -2.0], [1e-5, 0.0, 1.0]])
    q = apply_homography(H, p) + rng.normal(0, 1.0, (20, 2))
    T1, T2 = normalizing_transform(p), normalizing_transform(q)
    a = p @ T1[:2, :2].T + T1[:2, 2]
    b = q @ T2[:2, :2].T + T2[:2, 2]
    Hn = T2 @ H @ np.linalg.inv(T1)
    x = (Hn / np.linalg.norm(Hn)).ravel()
    r = ste_residuals(x, a, b, T1[0, 0], T2[0, 0])
    # sum of r^2 is the summed symmetric transfer error in pixels (up to the 1e-3 px smoothing)
    assert np.sum(r[:-1] ** 2) == pytest.approx(ste_sum(H, p, q), abs=2 * 20 * 1e-3)
    assert r[-1] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("solver", ["compiled", "minpack"])
@pytest.mark.parametrize("max_nfev", [20, 200])
def test_same_minimiser_as_finite_difference_lm(max_nfev, solver):
    rng = np.random.default_rng(11)
    worse = []
    for _ in range(12):
        H0, p, q = _problem(rng, int(rng.integers(20, 400)))
        e0 = ste_sum(H0, p, q)
        e_new = ste_sum(refine_homography_ste(H0, p, q, max_nfev=max_nfev, solver=solver), p, q)
        e_fd = ste_sum(_fd_refit(H0, p, q, max_nfev), p, q)
        assert e_new <= e0
        worse.append((e_new - e_fd) / e_fd)
    # the same local minimum: never more than 0.05 % above the finite-difference refit
    assert max(worse) <= 5e-4


def test_never_increases_and_degenerate_inputs():
    rng = np.random.default_rng(2)
    p = rng.uniform(0, 100, (10, 2))
    q = rng.uniform(0, 100, (10, 2))      # no homography explains these: still never worse
    H0 = np.eye(3)
    H1 = refine_homography_ste(H0, p, q)
    assert ste_sum(H1, p, q) <= ste_sum(H0, p, q)
    assert refine_homography_ste(H0, p[:3], q[:3]) is not None      # < 4 matches: the start
    assert np.allclose(refine_homography_ste(H0, p[:3], q[:3]), H0)
    r, J = ste_residuals(np.zeros(9), p, q, 1.0, 1.0, jac=True)     # singular H
    assert np.all(r == 1e6) and np.all(J == 0)


def test_compiled_lm_reaches_minpacks_optimum():
    """The compiled Levenberg–Marquardt loop and MINPACK's lmder on the same residuals and
    Jacobian, started at the same point with a large budget: the same optimum."""
    rng = np.random.default_rng(7)
    rel = []
    for _ in range(40):
        n = int(rng.integers(12, 300))
        H = np.array([[1.0, 0.1, 20], [-0.05, 0.9, 5], [2e-4, -1e-4, 1.0]])
        H = H + rng.normal(0, 0.02, (3, 3)) * [[1, 1, 100], [1, 1, 100], [1e-3, 1e-3, 0]]
        p = rng.uniform(0, 800, (n, 2))
        q = apply_homography(H, p) + rng.normal(0, rng.uniform(0.2, 2.0), (n, 2))
        H0 = H + rng.normal(0, 1, (3, 3)) * [[1e-3, 1e-3, 1.0], [1e-3, 1e-3, 1.0], [1e-6, 1e-6, 0]]
        e0 = ste_sum(H0, p, q)
        ec = ste_sum(refine_homography_ste(H0, p, q, max_nfev=2000), p, q)
        em = ste_sum(refine_homography_ste(H0, p, q, max_nfev=2000, solver="minpack"), p, q)
        assert ec < e0 and em < e0
        rel.append((ec - em) / em)
    rel = np.asarray(rel)
    # the same optimum on most problems (to rounding), never far above MINPACK's
    assert np.median(np.abs(rel)) < 1e-8
    assert rel.max() < 5e-4


def test_unknown_solver():
    p = np.random.default_rng(0).uniform(0, 100, (10, 2))
    with pytest.raises(ValueError, match="solver"):
        refine_homography_ste(np.eye(3), p, p + 1, solver="bfgs")
