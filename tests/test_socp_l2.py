"""norm="l2": K-slack with one second-order cone per observation (Euclidean reprojection error),
checked against an independent bisection of SOC feasibility problems."""

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp

import fitmatch
from fitmatch.algorithms.restoration import pixel_residuals
from fitmatch.algorithms.sfm import kslack_sfm
from fitmatch.datasets.sfm import synthetic_scene

DEPTH = (0.1, 100.0)


def soc_feasible(L, uv, Kc, gamma, n_vars):
    """Is there w with ||(K cam)_{1,2} - uv cam_3|| <= gamma cam_3 and d1 <= cam_3 <= d2 for every
    observation, cam = L_j w + c_j (L: list of (3, n_vars) maps and offsets)?  Clarabel, zero objective."""
    rows_G, h, cones = [], [], []
    d1, d2 = DEPTH
    for (Lj, cj), (x, y), K in zip(L, uv, Kc):
        M = K @ Lj
        mc = K @ cj
        nx, ny = M[0] - x * Lj[2], M[1] - y * Lj[2]
        cx, cy = mc[0] - x * cj[2], mc[1] - y * cj[2]
        # s = h - G w in SOC(3): (gamma depth, nx, ny)
        rows_G += [-gamma * Lj[2], -nx, -ny]
        h += [gamma * cj[2], cx, cy]
        cones.append(clarabel.SecondOrderConeT(3))
    lin_G, lin_h = [], []
    for (Lj, cj) in L:
        lin_G += [-Lj[2], Lj[2]]
        lin_h += [cj[2] - d1, d2 - cj[2]]
    G = sp.csc_matrix(np.array(lin_G + rows_G))
    hv = np.array(lin_h + h)
    s = clarabel.DefaultSettings()
    s.verbose = False
    sol = clarabel.DefaultSolver(sp.csc_matrix((n_vars, n_vars)), np.zeros(n_vars), G, hv,
                                 [clarabel.NonnegativeConeT(len(lin_h))] + cones, s).solve()
    return str(sol.status) in ("Solved", "SolverStatus.Solved", "AlmostSolved", "SolverStatus.AlmostSolved")


def bisect_minimax(L, uv, Kc, n_vars, hi=100.0, iters=40):
    lo = 0.0
    assert soc_feasible(L, uv, Kc, hi, n_vars)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if soc_feasible(L, uv, Kc, mid, n_vars) else (mid, hi)
    return hi


def sfm_maps(scene):
    """cam_j = R_c X_p + t_c as linear maps of w = (X_0..X_{P-1}, t_1..t_{C-1}); t_0 = 0 (gauge)."""
    P, C = scene.points.shape[0], scene.K.shape[0]
    n = 3 * P + 3 * (C - 1)
    L = []
    for p, c in scene.obs[:, :2].astype(int):
        Lj = np.zeros((3, n))
        Lj[:, 3 * p:3 * p + 3] = scene.R[c]
        if c > 0:
            Lj[:, 3 * P + 3 * (c - 1):3 * P + 3 * c] = np.eye(3)
        L.append((Lj, np.zeros(3)))
    return L, n


def kslack_threshold_check(prob_at, gamma):
    """At eps just above the bisection's minimax error K-slack keeps everything after one SOCP;
    just below, the first SOCP has a positive optimum."""
    hi = fitmatch.kslack(prob_at(gamma * (1 + 1e-3)), k=1)
    assert hi.inliers.all() and hi.n_lps == 1 and hi.rounds[0].objective <= 1e-6
    seen = []
    lo_prob = prob_at(gamma * (1 - 1e-3))
    try:
        fitmatch.kslack(lo_prob, k=1, progress=lambda r, a: seen.append(r.objective))
    except fitmatch.SolverError:
        pass
    assert seen[0] > 1e-7


@pytest.mark.parametrize("seed", [0, 1])
def test_sfm_l2_threshold_equals_soc_bisection(seed):
    scene, _ = synthetic_scene(3, 6, noise=0.8, views=(2, 3), seed=seed)
    L, n = sfm_maps(scene)
    Kc = scene.K[scene.obs[:, 1].astype(int)]
    gamma = bisect_minimax(L, scene.obs[:, 2:4], Kc, n)
    kslack_threshold_check(lambda e: fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, e, DEPTH, norm="l2"), gamma)
    # the linf threshold is below: max(|dx|, |dy|) <= ||d||_2 <= sqrt(2) max(|dx|, |dy|)
    lin = fitmatch.kslack(fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, gamma / np.sqrt(2) * (1 - 1e-3),
                                                    DEPTH), k=1)
    assert not lin.inliers.all()
    lin = fitmatch.kslack(fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, gamma * (1 + 1e-3), DEPTH), k=1)
    assert lin.inliers.all()


def test_triangulation_l2_threshold_equals_soc_bisection():
    rng = np.random.default_rng(3)
    Ps, uv = [], []
    X = np.array([0.1, -0.2, 0.3])
    for j in range(5):
        a = rng.normal(size=3) * 0.3
        R = np.linalg.qr(np.eye(3) + np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]))[0]
        R *= np.sign(np.diag(R))[None, :]
        if np.linalg.det(R) < 0:
            R[:, 2] *= -1
        t = np.array([rng.normal() * 0.5, rng.normal() * 0.5, 6.0])
        P = np.array([[700., 0, 320], [0, 700, 240], [0, 0, 1]]) @ np.c_[R, t]
        h = P @ np.r_[X, 1]
        Ps.append(P)
        uv.append(h[:2] / h[2] + rng.uniform(-1.5, 1.5, 2))
    Ps = np.stack(Ps)
    obs = np.c_[np.arange(5), np.array(uv)]
    # independent maps: cam = K^-1 P [X; 1] (depth = its third entry, since K[2] = e3)
    K = np.array([[700., 0, 320], [0, 700, 240], [0, 0, 1]])
    L = [(np.linalg.solve(K, P[:, :3]), np.linalg.solve(K, P[:, 3])) for P in Ps]
    Kc = [K] * 5
    gamma = bisect_minimax(L, np.array(uv), Kc, 3)
    kslack_threshold_check(lambda e: fitmatch.Triangulation(obs, Ps, e, DEPTH, norm="l2"), gamma)


@pytest.mark.parametrize("seed,k", [(0, 0.1), (1, 1), (2, "all")])
def test_sfm_l2_planted_outliers_guarantee(seed, k):
    scene, out = synthetic_scene(5, 40, noise=0.4, outlier_fraction=0.1, seed=seed, views=(3, 5))
    eps = 1.5
    prob = fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, eps, DEPTH, norm="l2")
    run = kslack_sfm(prob, k=k, restore=True)
    res = run.result
    # the engine's final check passed: recompute the Euclidean errors independently
    e = np.linalg.norm(pixel_residuals(prob, res.model.points, res.model.translations), axis=1)
    assert np.all(e[res.inliers] <= eps * (1 + 1e-4))
    assert res.max_inlier_residual == pytest.approx(e[res.inliers].max(), rel=1e-9)
    d = res.model.depths[res.inliers]
    assert np.all(d >= DEPTH[0] * (1 - 1e-6)) and np.all(d <= DEPTH[1] * (1 + 1e-6))
    gross = out & (scene.reprojection_errors() >= 10.0)
    assert not res.inliers[gross].any()
    # restoration keeps the Euclidean bound
    m = run.model
    e2 = np.linalg.norm(pixel_residuals(prob, m.points, m.translations), axis=1)
    assert np.all(e2[run.inliers] <= eps * (1 + 1e-6)) and run.inliers.sum() >= res.inliers.sum()
    assert {r.backend for r in res.rounds} == {"clarabel-socp"}


def test_norm_input_errors():
    scene, _ = synthetic_scene(3, 5, seed=0)
    with pytest.raises(fitmatch.InputError, match="norm"):
        fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0, norm="l1")
    prob = fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0, norm="l2")
    with pytest.raises(fitmatch.InputError, match="backend"):
        fitmatch.kslack(prob, backend="highs-simplex")
    with pytest.raises(fitmatch.InputError, match="working_set"):
        fitmatch.kslack(fitmatch.LineFit(np.arange(5.), np.arange(5.), 0.1), cost="squared", working_set=True)
    assert fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0).cone_rows() is None


def homography_soc_feasible(src, dst, gamma):
    """Some H (h33 = 1, pixels) with ||((h1 - x' h3) u, (h2 - y' h3) u)|| <= gamma h3 u for all data?"""
    G, h, cones = [], [], []
    for (x, y), (xp, yp) in zip(src, dst):
        u = np.array([x, y, 1.0])
        # w = (h11 h12 h13 h21 h22 h23 h31 h32); h3 u = h31 x + h32 y + 1
        d = np.r_[np.zeros(6), x, y]
        nx = np.r_[u, np.zeros(3), -xp * x, -xp * y]
        ny = np.r_[np.zeros(3), u, -yp * x, -yp * y]
        G += [-gamma * d, -nx, -ny]
        h += [gamma, -xp, -yp]
        cones.append(clarabel.SecondOrderConeT(3))
    s = clarabel.DefaultSettings()
    s.verbose = False
    sol = clarabel.DefaultSolver(sp.csc_matrix((8, 8)), np.zeros(8), sp.csc_matrix(np.array(G)), np.array(h),
                                 cones, s).solve()
    return str(sol.status) in ("Solved", "SolverStatus.Solved", "AlmostSolved", "SolverStatus.AlmostSolved")


def test_homography_l2_guarantee_and_threshold_equals_soc_bisection():
    from fitmatch.geometry.homography import apply_homography

    rng = np.random.default_rng(7)
    H = np.array([[1.1, 0.05, 20.0], [-0.03, 0.95, -10.0], [1e-4, -5e-5, 1.0]])
    src = rng.uniform(0, 500, (40, 2))
    dst = apply_homography(H, src) + rng.uniform(-1, 1, (40, 2))
    dst[:6] += rng.uniform(20, 60, (6, 2))
    res = fitmatch.kslack(fitmatch.Homography(src, dst, 2.0, norm="l2"), k=0.1)
    e = np.linalg.norm(apply_homography(res.model, src) - dst, axis=1)
    assert np.all(e[res.inliers] <= 2.0 * (1 + 1e-4)) and not res.inliers[:6].any()
    lo, hi = 0.0, 10.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if homography_soc_feasible(src[6:], dst[6:], mid) else (mid, hi)
    kslack_threshold_check(lambda eps: fitmatch.Homography(src[6:], dst[6:], eps, norm="l2"), hi)


@pytest.mark.parametrize("seed,k", [(0, 0.1), (1, 3), (2, 0.05)])
def test_sfm_l2_block_working_set_is_exact(seed, k):
    """Every round's optimum with the block working set equals the full SOCP's on the same data
    (the working-set run's own data left after each round)."""
    from fitmatch.engines.socp import KSlackSOCP

    scene, _ = synthetic_scene(6, 60, noise=0.4, outlier_fraction=0.12, seed=seed, views=(3, 6))
    prob = fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.5, DEPTH, norm="l2")
    rounds = []
    res = fitmatch.kslack(prob, k=k, working_set=True, progress=lambda r, alive: rounds.append(r))
    alive = np.ones(prob.n_data, bool)
    kk = res.k
    for r in rounds:
        full = KSlackSOCP(prob.cone_rows(), prob.n_data, k=min(kk, int(alive.sum())), rows=prob.rows())
        full.remove(np.flatnonzero(~alive))
        assert r.objective == pytest.approx(full.solve().objective, rel=1e-5, abs=1e-6)
        alive[r.removed] = False
    assert any(r.n_inner > 1 or r.n_start < r.n_data for r in rounds)   # the working set was used
    e = np.linalg.norm(pixel_residuals(prob, res.model.points, res.model.translations), axis=1)
    assert np.all(e[res.inliers] <= 1.5 * (1 + 1e-4))
