"""The cone side of K-slack: the squared-cost SOCP against independent solvers of (12)."""

from itertools import combinations

import numpy as np
import pytest

import fitmatch
from fitmatch.algorithms.kslack import conic_form
from fitmatch.engines.socp import KSlackSOCP
from fitmatch.evaluation.maxmin_ls import maxmin_concave, nguyen_welsch_sdp, weighted_rss


def planted(n, d, seed, frac=0.2, noise=0.02):
    rng = np.random.default_rng(seed)
    X = np.c_[rng.uniform(-1, 1, (n, d - 1)), np.ones(n)]
    y = X @ rng.normal(size=d) + rng.normal(0, noise, n)
    out = rng.choice(n, int(frac * n), replace=False)
    y[out] += rng.choice([-1, 1], len(out)) * rng.uniform(0.5, 2.0, len(out))
    return X, y, out


class FirstRound(Exception):
    pass


def first_round_value(X, y, k, eps=0.0):
    """The first round's optimum through fitmatch.kslack itself (cost='squared')."""
    def stop(r, alive):
        raise FirstRound(r.objective)

    with pytest.raises(FirstRound) as info:
        fitmatch.kslack(fitmatch.LineFit(X, y, 0.05), k=k, cost="squared", eps=eps, progress=stop)
    return info.value.args[0]


@pytest.mark.parametrize("n,d,seed", [(30, 2, 0), (40, 3, 1), (25, 4, 2)])
def test_first_round_equals_nguyen_welsch(n, d, seed):
    X, y, _ = planted(n, d, seed)
    for k in (1, 3, n // 4, n // 2, n):
        v = first_round_value(X, y, k)
        v_sdp, pi_sdp = nguyen_welsch_sdp(X, y, k)
        v_cc, pi_cc = maxmin_concave(X, y, k)
        assert v == pytest.approx(v_sdp, rel=1e-6, abs=1e-9), (k, v, v_sdp)
        assert v == pytest.approx(v_cc, rel=1e-6, abs=1e-9), (k, v, v_cc)
        # the maximisers are feasible and attain the value
        for pi in (pi_sdp, pi_cc):
            assert np.all(pi >= -1e-7) and np.all(pi <= 1 + 1e-7) and pi.sum() == pytest.approx(k, abs=1e-6)
            assert weighted_rss(X, y, np.clip(pi, 0, 1))[0] == pytest.approx(v, rel=1e-5, abs=1e-8)


def test_value_is_top_k_squared_and_bounds_integer_adversary():
    """Primal side: the SOCP's w minimises the sum of the K largest squared residuals (its tight
    slacks give back the optimum); the relaxed adversary beats every integral one (exhaustive)."""
    X, y, _ = planted(9, 2, 3, frac=0.3)
    for k in (1, 2, 4, 9):
        cones, _ = conic_form(fitmatch.LineFit(X, y, 0.05), "squared", 0.0)
        sol = KSlackSOCP(cones, len(y), k=k).solve()
        assert sol.topk_objective == pytest.approx(sol.objective, rel=1e-6, abs=1e-9)
        best_int = max(weighted_rss(X, y, np.isin(np.arange(9), S).astype(float))[0]
                       for S in combinations(range(9), k))
        assert best_int <= sol.objective * (1 + 1e-7) + 1e-10
        if k == 9:
            assert best_int == pytest.approx(sol.objective, rel=1e-6)   # pi = 1 is the only choice


def test_squared_kslack_removes_planted_outliers_and_fits_eps():
    X, y, out = planted(80, 2, 4, frac=0.15, noise=0.01)
    res = fitmatch.kslack(fitmatch.LineFit(X, y, 0.04), k=0.1, cost="squared")
    assert not res.inliers[out].any()
    r = np.abs(X @ res.model - y)   # res.w is in the problem's normalised coordinates
    assert np.all(r[res.inliers] <= 0.04 * (1 + 1e-4) + 1e-3)
    assert res.max_inlier_residual == pytest.approx(r[res.inliers].max())
    assert {ro.backend for ro in res.rounds} == {"clarabel-socp"}


def test_squared_eps_zero_ends_on_an_interpolated_subset():
    """eps = 0 (the paper's setting of the equivalence): Algorithm 1 only stops once the data
    left are fitted exactly, i.e. on a subset of d points for noisy data."""
    X, y, _ = planted(12, 2, 5)
    res = fitmatch.kslack(fitmatch.LineFit(X, y, 0.05), k=2, cost="squared", eps=0.0)
    assert res.inliers.sum() <= 2
    assert res.max_inlier_residual <= 1e-3


def test_squared_cost_input_errors():
    prob = fitmatch.LineFit(np.arange(5.), np.arange(5.), 0.1)
    with pytest.raises(fitmatch.InputError, match="cost"):
        fitmatch.kslack(prob, cost="cubic")
    with pytest.raises(fitmatch.InputError, match="eps"):
        fitmatch.kslack(prob, eps=0.1)
    with pytest.raises(fitmatch.InputError, match="eps"):
        fitmatch.kslack(prob, cost="squared", eps=-1.0)
    with pytest.raises(fitmatch.InputError, match="backend"):
        fitmatch.kslack(prob, cost="squared", backend="highs-simplex")
    src = np.array([[0., 0.], [1., 0.], [0., 1.], [1., 1.], [.5, .2]])
    with pytest.raises(fitmatch.InputError, match="affine"):
        fitmatch.kslack(fitmatch.Homography(src, src, 0.1), cost="squared")


def test_engine_input_errors_and_linear_rows():
    import scipy.sparse as sp

    cones = dict(F=sp.csr_matrix(np.eye(2)), g=np.zeros(2), start=np.array([0, 1, 2]), h=sp.csr_matrix((2, 2)),
                 k=np.zeros(2), owner=np.array([0, 1]), power=1)
    with pytest.raises(fitmatch.InputError, match="needs a cone or a row"):
        KSlackSOCP(cones, 3, k=1)
    with pytest.raises(fitmatch.InputError, match="power"):
        KSlackSOCP({**cones, "power": 3}, 2, k=1)
    with pytest.raises(fitmatch.InputError, match="k must"):
        KSlackSOCP(cones, 2, k=0)
    # |w_0| <= s_0, |w_1| <= s_1, and a linear row w_0 + w_1 - s_2 <= -2 for datum 2:
    # K = 1 minimises the largest slack: w = (-2/3, -2/3), every slack 2/3
    rows = dict(A=sp.csr_matrix(np.array([[1.0, 1.0]])), b=np.array([-2.0]), owner=np.array([2]))
    sol = KSlackSOCP({**cones, "owner": np.array([0, 1])}, 3, k=1, rows=rows).solve()
    assert sol.objective == pytest.approx(2 / 3, rel=1e-6)
    assert np.allclose(sol.slack, 2 / 3, rtol=1e-5)
