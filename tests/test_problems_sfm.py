"""KnownRotationSfM and Triangulation rows against independent formulations (scipy linprog)."""

import numpy as np
import pytest
from scipy.optimize import linprog

from fitmatch.datasets.sfm import synthetic_scene
from fitmatch.errors import InputError
from fitmatch.problems.sfm import KnownRotationSfM, to_gauge
from fitmatch.problems.triangulation import Triangulation


def _scene(C=4, P=12, noise=0.3, skew=4.0, seed=0, **kw):
    return synthetic_scene(C, P, noise=noise, skew=skew, seed=seed, **kw)


def _independent_terms(scene, X, T, eps, depth):
    """Per observation: [|num_x| - eps d, |num_y| - eps d, d1 - d, d - d2] from the projection itself."""
    out = []
    for p, c, x, y in scene.obs:
        p, c = int(p), int(c)
        cam = scene.R[c] @ X[p] + T[c]
        h = scene.K[c] @ cam   # h[2] == depth since K[2] = (0, 0, 1)
        d = cam[2]
        out.append([abs(h[0] - x * d) - eps * d, abs(h[1] - y * d) - eps * d, depth[0] - d, d - depth[1]])
    return np.array(out)


def _independent_lp(scene, eps, depth, gauge=0, objective="linf"):
    """The same LP, built by evaluating the linear functionals of the projection on unit vectors;
    variables (X_0..X_P-1, t_0..t_C-1, s) with t_gauge fixed by bounds."""
    P, C, M = scene.n_points, scene.n_cameras, scene.n_obs
    n = 3 * P + 3 * C
    nv = n + (1 if objective == "linf" else M)

    def functionals(p, c, x, y):
        def f(z):
            X = z[:3 * P].reshape(P, 3)
            T = z[3 * P:].reshape(C, 3)
            cam = scene.R[c] @ X[p] + T[c]
            h = scene.K[c] @ cam
            return np.array([h[0] - x * cam[2], h[1] - y * cam[2], cam[2]])
        # the functionals are linear: f(z) = G z (no constant term)
        return np.array([f(e) for e in np.eye(n)]).T

    rows, rhs = [], []
    for m, (p, c, x, y) in enumerate(scene.obs):
        G = functionals(int(p), int(c), x, y)
        fx, fy, d = G
        for g in (fx - eps * d, -fx - eps * d, fy - eps * d, -fy - eps * d):
            rows.append((g, m)); rhs.append(0.0)
        rows.append((-d, m)); rhs.append(-depth[0])
        rows.append((d, m)); rhs.append(depth[1])
    A = np.zeros((len(rows), nv))
    for r, (g, m) in enumerate(rows):
        A[r, :n] = g
        A[r, n if objective == "linf" else n + m] = -1.0
    bounds = [(None, None)] * n + [(0, None)] * (nv - n)
    for k in range(3):
        bounds[3 * P + 3 * gauge + k] = (0, 0)
    cost = np.zeros(nv); cost[n:] = 1.0
    res = linprog(cost, A_ub=A, b_ub=np.array(rhs), bounds=bounds, method="highs")
    assert res.status == 0
    return res.fun


def _our_lp(prob, objective="linf"):
    rows = prob.rows()
    A = rows.A.toarray()
    R, d = A.shape
    M = prob.n_data
    if objective == "linf":
        S = -np.ones((R, 1))
    else:
        S = np.zeros((R, M)); S[np.arange(R), rows.owner] = -1.0
    Afull = np.hstack([A, S])
    cost = np.r_[np.zeros(d), np.ones(S.shape[1])]
    res = linprog(cost, A_ub=Afull, b_ub=rows.b, bounds=[(None, None)] * d + [(0, None)] * S.shape[1], method="highs")
    assert res.status == 0
    return res.fun, res.x[:d]


def test_rows_equal_the_projection_constraints_at_random_points():
    scene, _ = _scene()
    eps, depth = 1.5, (0.5, 30.0)
    prob = KnownRotationSfM(scene.obs, scene.K, scene.R, eps, depth, row_scale="pixel")
    rows = prob.rows()
    rng = np.random.default_rng(1)
    for _ in range(5):
        X = rng.normal(size=(scene.n_points, 3)) * 3
        T = rng.normal(size=(scene.n_cameras, 3)) * 3
        T[0] = 0
        v = rows.A @ prob.vector_from(X, T) - rows.b
        ours = v.reshape(-1, 6) * prob.slack_unit      # the LP's unit back to pixels x depth
        ref = _independent_terms(scene, X, T, eps, depth)
        assert np.allclose(np.maximum(ours[:, 0], ours[:, 1]), ref[:, 0], atol=1e-8)
        assert np.allclose(np.maximum(ours[:, 2], ours[:, 3]), ref[:, 1], atol=1e-8)
        assert np.allclose(ours[:, 4:], ref[:, 2:], atol=1e-9)
    assert np.array_equal(rows.owner, np.repeat(np.arange(scene.n_obs), 6))


def test_focal_rows_are_pixel_rows_scaled_per_camera():
    scene, _ = _scene(skew=5.0)
    scene.K[1, 0, 0] = 900.0  # cameras with different focal lengths
    pix = KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0, row_scale="pixel").rows()
    foc = KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0).rows()
    cam = scene.obs[:, 1].astype(int)
    fc = np.sqrt(scene.K[:, 0, 0] * scene.K[:, 1, 1])
    f, f_ref = fc[cam], np.median(fc)
    sc = np.c_[np.repeat(f_ref / f[:, None], 4, 1), np.full((len(f), 2), f_ref)].ravel()
    assert np.allclose(foc.A.toarray(), sc[:, None] * pix.A.toarray()) and np.allclose(foc.b, sc * pix.b)
    with pytest.raises(InputError, match="row_scale"):
        KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0, row_scale="px")


def test_truth_is_feasible_and_a_moved_observation_is_not():
    scene, _ = _scene(noise=0.4)
    X, T = to_gauge(scene.points, scene.t, scene.R, 0)
    prob = KnownRotationSfM(scene.obs, scene.K, scene.R, eps=0.5, depth=(1.0, 20.0))
    w = prob.vector_from(X, T)
    rows = prob.rows()
    viol = (rows.A @ w - rows.b).reshape(-1, 6).max(axis=1)
    assert viol.max() <= 1e-9
    model = prob.model_from_vector(w)
    assert np.all(prob.residuals(model) <= 0.4 + 1e-9)
    assert np.allclose(model.errors, scene.reprojection_errors(), atol=1e-9)
    obs = scene.obs.copy(); obs[5, 2] += 3.0
    prob2 = KnownRotationSfM(obs, scene.K, scene.R, eps=0.5, depth=(1.0, 20.0))
    viol2 = (prob2.rows().A @ w - prob2.rows().b).reshape(-1, 6).max(axis=1)
    assert viol2[5] > 0 and np.all(np.delete(viol2, 5) <= 1e-9)
    assert prob2.residuals(prob2.model_from_vector(w))[5] > 2.5
    # depth outside the range -> residual inf although the pixel error is small
    prob3 = KnownRotationSfM(scene.obs, scene.K, scene.R, eps=0.5, depth=(1.0, 9.0))
    r3 = prob3.residuals(prob3.model_from_vector(prob3.vector_from(X, T)))
    assert np.all(np.isinf(r3[model.depths > 9.0 + 1e-3])) and np.any(model.depths > 9.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("objective", ["linf", "l1"])
def test_lp_optimum_matches_independent_formulation(seed, objective):
    scene, _ = _scene(C=3, P=6, noise=0.3, seed=seed, outlier_fraction=0.15)
    eps, depth = 0.5, (0.1, 100.0)
    prob = KnownRotationSfM(scene.obs, scene.K, scene.R, eps, depth, gauge=1, row_scale="pixel")
    ours, w = _our_lp(prob, objective)
    ours *= prob.slack_unit          # the LP's unit back to the independent formulation's pixels x depth
    ref = _independent_lp(scene, eps, depth, gauge=1, objective=objective)
    assert ours == pytest.approx(ref, rel=1e-6, abs=1e-6)
    assert ours > 1e-3  # planted outliers make it positive


def test_linf_optimum_by_bisection_agrees_with_independent_lp():
    # the L-infinity reprojection optimum: smallest eps with a feasible LP (s = 0)
    scene, _ = _scene(C=3, P=5, noise=0.8, seed=4)

    def feasible_ours(eps):
        return _our_lp(KnownRotationSfM(scene.obs, scene.K, scene.R, eps, (0.1, 100.0), row_scale="pixel"))[0] <= 1e-9

    def feasible_ref(eps):
        return _independent_lp(scene, eps, (0.1, 100.0)) <= 1e-9

    lo, hi = 0.0, 2.0
    for _ in range(18):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if feasible_ours(mid) else (mid, hi)
    assert 0.05 < hi < 0.8 + 1e-9  # below the planted noise bound
    assert feasible_ref(hi + 1e-4) and not feasible_ref(lo - 1e-4)
    prob = KnownRotationSfM(scene.obs, scene.K, scene.R, hi, (0.1, 100.0))
    _, w = _our_lp(prob)
    assert prob.residuals(prob.model_from_vector(w)).max() <= hi + 1e-6


def test_dependent_removals_and_removed_points():
    scene, _ = _scene(C=4, P=5, seed=2)
    prob = KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0)
    alive = np.ones(scene.n_obs, bool)
    assert prob.dependent_removals(alive).size == 0
    first = np.nonzero(prob.point == 0)[0]
    alive[first[:-1]] = False  # point 0 keeps one observation
    assert prob.dependent_removals(alive).tolist() == [first[-1]]
    alive[first[-1]] = False
    assert prob.dependent_removals(alive).size == 0 and prob.removed_points(alive).tolist() == [0]


def test_model_layout_gauge_and_unobserved_points():
    scene, _ = _scene(C=3, P=4, seed=3)
    obs = scene.obs.copy()
    obs[:, 0] = obs[:, 0] * 2  # points 1, 3, 5 unobserved
    prob = KnownRotationSfM(obs, scene.K, scene.R, 1.0, gauge=2)
    assert prob.n_vars == 3 * 4 + 3 * 2
    model = prob.model_from_vector(np.arange(prob.n_vars, dtype=float))
    assert model.points.shape == (7, 3) and np.all(np.isnan(model.points[1::2]))
    assert np.array_equal(model.translations[2], np.zeros(3))
    assert model.errors.shape == (len(obs),)


def test_bad_input():
    scene, _ = _scene(C=3, P=5, seed=0)
    K, R, obs = scene.K, scene.R, scene.obs
    with pytest.raises(InputError, match="camera 7"):
        o = obs.copy(); o[2, 1] = 7; KnownRotationSfM(o, K, R, 1.0)
    with pytest.raises(InputError, match="point 9"):
        o = obs.copy(); o[2, 0] = 9; KnownRotationSfM(o, K, R, 1.0, n_points=5)
    with pytest.raises(InputError, match="non-finite"):
        o = obs.copy(); o[3, 2] = np.nan; KnownRotationSfM(o, K, R, 1.0)
    with pytest.raises(InputError, match=r"R\[1\] is not a rotation"):
        R2 = R.copy(); R2[1] *= 1.01; KnownRotationSfM(obs, K, R2, 1.0)
    with pytest.raises(InputError, match=r"R\[0\] is not a rotation"):
        R2 = R.copy(); R2[0] = -R2[0]; KnownRotationSfM(obs, K, R2, 1.0)
    with pytest.raises(InputError, match="camera 3 has no observations"):
        KnownRotationSfM(obs, np.concatenate([K, K[:1]]), np.concatenate([R, R[:1]]), 1.0)
    with pytest.raises(InputError, match="only 1 observation"):
        o = np.vstack([obs, [[99, 0, 10.0, 10.0]]]); KnownRotationSfM(o, K, R, 1.0)
    with pytest.raises(InputError, match="eps"):
        KnownRotationSfM(obs, K, R, 0.0)
    with pytest.raises(InputError, match="depth"):
        KnownRotationSfM(obs, K, R, 1.0, depth=(5, 1))
    with pytest.raises(InputError, match="indices must be non-negative integers"):
        o = obs.copy(); o[0, 0] = 0.5; KnownRotationSfM(o, K, R, 1.0)
    with pytest.raises(InputError, match="upper triangular"):
        K2 = K.copy(); K2[0, 1, 0] = 1.0; KnownRotationSfM(obs, K2, R, 1.0)
    before = obs.copy()
    KnownRotationSfM(obs, K, R, 1.0)
    assert np.array_equal(obs, before)


# ---------------------------------------------------------------- triangulation
def _tri_setup(seed=0, noise=0.5):
    scene, _ = _scene(C=5, P=3, noise=noise, seed=seed, views=(4, 5))
    Ps = scene.projection_matrices()
    rows = scene.obs[scene.obs[:, 0] == 0]
    return scene, Ps, rows


def test_triangulation_rows_exact_point_and_linf_optimum():
    scene, Ps, rows = _tri_setup()
    X = scene.points[0]
    prob = Triangulation(rows[:, 1:], Ps, eps=0.5)
    r = prob.rows()
    v = (r.A @ prob.vector_from_points(X) - r.b).reshape(len(rows), 6)
    assert v.max() <= 1e-9  # the truth fits within the planted noise
    # rows = projection constraints at a random X
    Z = X + np.array([0.3, -0.2, 0.1])
    v = (r.A @ prob.vector_from_points(Z) - r.b).reshape(len(rows), 6)
    for k, (c, x, y) in enumerate(rows[:, 1:]):
        h = Ps[int(c)] @ np.r_[Z, 1.0]
        assert np.isclose(max(v[k, :2]), abs(h[0] - x * h[2]) - 0.5 * h[2])
        assert np.isclose(max(v[k, 2:4]), abs(h[1] - y * h[2]) - 0.5 * h[2])
    # L-infinity optimum by bisection is a lower bound of the max error of any point
    lo, hi = 0.0, 2.0
    for _ in range(25):
        mid = 0.5 * (lo + hi)
        p = Triangulation(rows[:, 1:], Ps, eps=mid)
        rr = p.rows()
        res = linprog(np.r_[np.zeros(3), 1.0], A_ub=np.hstack([rr.A.toarray(), -np.ones((rr.A.shape[0], 1))]),
                      b_ub=rr.b, bounds=[(None, None)] * 3 + [(0, None)], method="highs")
        lo, hi = (lo, mid) if res.fun <= 1e-10 else (mid, hi)
        if res.fun <= 1e-10:
            best = p.model_from_vector(res.x[:3]).point
    assert prob.reprojection(best[None])[0].max() <= hi + 1e-6
    rng = np.random.default_rng(0)
    for _ in range(200):
        Y = best + rng.normal(scale=1e-2, size=3)
        assert prob.reprojection(Y[None])[0].max() >= lo - 1e-7
    assert scene.reprojection_errors()[scene.obs[:, 0] == 0].max() >= lo - 1e-9


def test_triangulation_multi_point_and_bad_input():
    scene, Ps, _ = _tri_setup()
    prob = Triangulation(scene.obs, Ps, eps=0.5)
    model = prob.model_from_vector(prob.vector_from_points(scene.points))
    assert np.allclose(model.points, scene.points)
    assert model.points.shape == (3, 3) and np.all(prob.residuals(model) <= 0.5 + 1e-9)
    with pytest.raises(InputError, match="at least 2"):
        Triangulation(scene.obs[:1, 1:], Ps, 1.0)
    with pytest.raises(InputError, match="camera 9"):
        o = scene.obs[:3, 1:].copy(); o[0, 0] = 9; Triangulation(o, Ps, 1.0)
    with pytest.raises(InputError, match="shape"):
        Triangulation(scene.obs[:, :2], Ps, 1.0)
    with pytest.raises(InputError, match="non-finite"):
        o = scene.obs.copy(); o[0, 3] = np.inf; Triangulation(o, Ps, 1.0)
