"""Algorithm 1 (K-slack): theorems and special cases against independent scipy LPs."""

from __future__ import annotations

import numpy as np
import pytest

import fitmatch
from fitmatch.algorithms.kslack import potential_outlier_set, resolve_k
from fitmatch.errors import InputError, SolverError
from fitmatch.problems.base import LinearResidualProblem

from _kslack_helpers import homography_data, l1_optimum, line_data, min_max_slack


def _alive_per_round(res, n):
    alive = np.ones(n, dtype=bool)
    out = []
    for r in res.rounds:
        out.append(np.flatnonzero(alive))
        alive[r.removed] = False
    return out


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("k", [1, 3, 0.2, "all"])
def test_theorem_a1_every_round_line(seed, k):
    x, y, _ = line_data(30, 0.35, 0.05, seed)
    prob = fitmatch.LineFit(x, y, 0.05)
    res = fitmatch.kslack(prob, k=k, backend="highs-simplex")
    checked = 0
    for r in res.rounds:
        if len(r.potential_outliers) >= r.k:
            assert min_max_slack(prob, r.potential_outliers) > 1e-7, (r.index, r.potential_outliers)
            checked += 1
    assert res.n_lps == len(res.rounds) >= 1
    # the run ends on a zero optimum: a solved LP with O empty, or the exact early stop
    assert res.certified or len(res.rounds[-1].potential_outliers) == 0
    if k != "all":
        assert checked >= 1


@pytest.mark.parametrize("seed", range(3))
def test_theorem_a1_every_round_homography(seed):
    src, dst, _ = homography_data(40, 0.3, 2.0, seed)
    prob = fitmatch.Homography(src, dst, 2.0)
    res = fitmatch.kslack(prob, k=4, backend="highs-simplex")
    checked = 0
    for r in res.rounds:
        if len(r.potential_outliers) >= r.k:
            assert min_max_slack(prob, r.potential_outliers) > 1e-7
            checked += 1
    assert checked >= 1


@pytest.mark.parametrize("seed", range(4))
def test_k1_is_one_slack_every_round(seed):
    """(10) with K = 1 has the optimum max(0, min_w max_i s_i) of the 1-slack problem (2)."""
    x, y, _ = line_data(25, 0.3, 0.05, seed)
    prob = fitmatch.LineFit(x, y, 0.05)
    res = fitmatch.kslack(prob, k=1)
    for r, data in zip(res.rounds, _alive_per_round(res, prob.n_data)):
        assert r.objective == pytest.approx(max(0.0, min_max_slack(prob, data)), abs=1e-7)


@pytest.mark.parametrize("seed", range(3))
def test_k1_homography_first_round(seed):
    src, dst, _ = homography_data(30, 0.2, 2.0, seed)
    prob = fitmatch.Homography(src, dst, 2.0)
    res = fitmatch.kslack(prob, k=1)
    assert res.rounds[0].objective == pytest.approx(max(0.0, min_max_slack(prob, np.arange(30))), rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("seed", range(4))
def test_kN_is_l1(seed):
    """K = N gives the L1 problem (3): same optimum, and O = all positive slacks."""
    x, y, _ = line_data(30, 0.35, 0.05, seed)
    prob = fitmatch.LineFit(x, y, 0.05)
    res = fitmatch.kslack(prob, k="all")
    assert res.k == 30
    assert res.rounds[0].objective == pytest.approx(l1_optimum(prob), rel=1e-7, abs=1e-9)
    src, dst, _ = homography_data(30, 0.2, 2.0, seed)
    hp = fitmatch.Homography(src, dst, 2.0)
    hr = fitmatch.kslack(hp, k=1.0)
    assert hr.rounds[0].objective == pytest.approx(l1_optimum(hp), rel=1e-6, abs=1e-8)


def test_contract_model_fits_inliers_and_indices_original():
    x, y, out = line_data(60, 0.3, 0.05, 11)
    perm = np.random.default_rng(0).permutation(60)
    prob = fitmatch.LineFit(x[perm], y[perm], 0.05)
    res = fitmatch.kslack(prob, k=0.1)
    assert res.inliers.shape == (60,) and res.inliers.dtype == bool
    assert np.all(prob.residuals(res.model)[res.inliers] <= 0.05 * (1 + 1e-6))
    removed = np.concatenate([r.removed for r in res.rounds])
    assert len(removed) == len(np.unique(removed)) == (~res.inliers).sum()
    assert res.rounds[-1].objective == pytest.approx(0.0, abs=1e-7)
    assert all(r.objective > 1e-7 for r in res.rounds[:-1])
    # same data in the original order: the removed data map back through the permutation
    res0 = fitmatch.kslack(fitmatch.LineFit(x, y, 0.05), k=res.k)
    assert set(perm[~res.inliers]) == set(np.flatnonzero(~res0.inliers))


@pytest.mark.parametrize("k", [1, 0.1, 0.2])
def test_planted_line_precision_recall(k):
    prec, rec = [], []
    for seed in range(5):
        x, y, out = line_data(100, 0.35, 0.05, 100 + seed)
        res = fitmatch.kslack(fitmatch.LineFit(x, y, 0.05), k=k)
        rem = ~res.inliers
        rec.append((rem & out).sum() / out.sum())
        prec.append((rem & out).sum() / rem.sum())
        assert np.allclose(res.model, [0.7, 0.2], atol=0.1)
    assert np.mean(rec) == 1.0                # every planted outlier is >= 4 eps off the line
    assert np.mean(prec) >= 0.6               # and most removed data are outliers


def test_planted_homography_precision_recall():
    src, dst, out = homography_data(300, 0.2, 2.0, 5)
    prob = fitmatch.Homography(src, dst, 2.0)
    res = fitmatch.kslack(prob, k=0.1)
    rem = ~res.inliers
    assert (rem & out).sum() / out.sum() == 1.0
    assert (rem & out).sum() / rem.sum() >= 0.5
    from _kslack_helpers import H_TRUE
    from fitmatch.geometry.homography import transfer_error

    grid = np.stack(np.meshgrid(np.linspace(0, 640, 5), np.linspace(0, 640, 5)), -1).reshape(-1, 2)
    assert transfer_error(res.model, grid, fitmatch.geometry.homography.apply_homography(H_TRUE, grid)).max() < 4.0


def test_l1_removes_more_than_kslack_on_fig1_like_data():
    x, y, out = line_data(38, 0.35, 0.05, 3)
    prob = fitmatch.LineFit(x, y, 0.05)
    r1 = fitmatch.kslack(prob, k=1)
    rn = fitmatch.kslack(prob, k="all")
    assert r1.n_lps >= rn.n_lps


def test_potential_outlier_set_rules():
    s = np.array([0.0, 5.0, 1.0, 3.0, 3.0 * (1 - 1e-9), 2.0])
    assert potential_outlier_set(s, 2, 1e-9, 1e-6).tolist() == [1, 3, 4]   # tie joins
    assert potential_outlier_set(s, 2, 1e-9, 0.0).tolist() == [1, 3]
    assert potential_outlier_set(s, 10, 1e-9, 1e-6).tolist() == [1, 2, 3, 4, 5]  # fewer than K positive
    assert potential_outlier_set(np.zeros(4), 1, 1e-9, 1e-6).tolist() == []


def test_resolve_k_rules():
    assert resolve_k(1, 10) == 1 and resolve_k(10, 10) == 10 and resolve_k(np.int64(3), 10) == 3
    assert resolve_k(0.15, 38) == 6 and resolve_k(0.001, 38) == 1 and resolve_k("all", 7) == 7
    for bad in [0, 11, -1, 0.0, 1.5, -0.2, float("nan"), True, "most", None, [1]]:
        with pytest.raises(InputError, match="k"):
            resolve_k(bad, 10)


def test_progress_and_dependent_removals_hook():
    x, y, _ = line_data(40, 0.1, 0.05, 2)

    class Paired(fitmatch.LineFit):
        # datum 2j+1 must leave with datum 2j and vice versa
        def dependent_removals(self, alive):
            partner = np.arange(self.n_data) ^ 1
            return np.flatnonzero(alive & ~alive[partner])

    prob = Paired(x, y, 0.05)
    seen = []
    res = fitmatch.kslack(prob, k=1, progress=lambda rec, alive: seen.append((rec.index, alive.sum())))
    assert [s[0] for s in seen] == list(range(res.n_lps))
    assert np.all(res.inliers == res.inliers[np.arange(40) ^ 1])
    dep = np.concatenate([r.dependent for r in res.rounds])
    assert len(dep) >= 1
    for r in res.rounds:
        assert set(r.dependent) <= set(r.removed) and not set(r.dependent) & set(r.potential_outliers)


def test_verification_failure_raises():
    x, y, _ = line_data(20, 0.3, 0.05, 2)

    class Lying(fitmatch.LineFit):   # kslack checks its result with vector_residuals
        def vector_residuals(self, w):
            return super().vector_residuals(w) + 1.0

    with pytest.raises(SolverError, match="does not fit"):
        fitmatch.kslack(Lying(x, y, 0.05), k=2)
    with pytest.warns(RuntimeWarning, match="does not fit"):
        fitmatch.kslack(Lying(x, y, 0.05), k=2, verify="warn")


def test_bad_arguments():
    x, y, _ = line_data(20, 0.3, 0.05, 2)
    prob = fitmatch.LineFit(x, y, 0.05)
    with pytest.raises(InputError, match="problem"):
        fitmatch.kslack(np.zeros(3))
    with pytest.raises(InputError, match="k must lie in 1..20"):
        fitmatch.kslack(prob, k=21)
    with pytest.raises(InputError, match="k must"):
        fitmatch.kslack(prob, k="half")
    with pytest.raises(InputError, match="tol"):
        fitmatch.kslack(prob, tol=0)
    with pytest.raises(InputError, match="backend"):
        fitmatch.kslack(prob, backend="cplex")
    with pytest.raises(InputError, match="verify"):
        fitmatch.kslack(prob, verify="maybe")


def test_solver_failure_is_reported():
    x, y, _ = line_data(200, 0.3, 0.05, 2)
    with pytest.raises(SolverError, match="HiGHS"):
        fitmatch.kslack(fitmatch.LineFit(x, y, 0.05), backend="highs-simplex",
                        solver_options={"simplex_iteration_limit": 1})


def test_reproducible():
    src, dst, _ = homography_data(80, 0.2, 2.0, 9)
    a = fitmatch.kslack(fitmatch.Homography(src, dst, 2.0), k=0.1)
    b = fitmatch.kslack(fitmatch.Homography(src, dst, 2.0), k=0.1)
    assert np.array_equal(a.inliers, b.inliers) and np.array_equal(a.model, b.model)


def test_realdata_graf_cmp_matches(data_dir):
    """Smoke test on real data: the CMP graf tentative matches (243, shipped, no SIFT run)."""
    from fitmatch.datasets.image_pairs import cmp_homogr
    from fitmatch.geometry.homography import transfer_error

    pair = cmp_homogr("graf")
    m = pair.matches
    prob = fitmatch.Homography(m[:, :2], m[:, 2:], 2.0)
    res = fitmatch.kslack(prob, k=0.15)
    assert res.max_inlier_residual <= 2.0 * (1 + 1e-4)
    assert 0 < (~res.inliers).sum() < 0.5 * len(m)
    err = transfer_error(res.model, pair.gt_points[:, :2], pair.gt_points[:, 2:])
    assert err.mean() < 3.0 and err.max() < 8.0   # hand-checked points; measured 1.90 / 4.15 px


@pytest.mark.parametrize("seed", range(2))
def test_theorem_a1_with_working_set(seed):
    x, y, out = line_data(600, 0.25, 0.05, 50 + seed)
    prob = fitmatch.LineFit(x, y, 0.05)
    res = fitmatch.kslack(prob, k=0.05, working_set=True, backend="clarabel")
    ref = fitmatch.kslack(prob, k=0.05, working_set=False, backend="clarabel")
    assert res.rounds[0].objective == pytest.approx(ref.rounds[0].objective, rel=1e-6)
    for r in res.rounds:
        if len(r.potential_outliers) >= r.k:
            assert min_max_slack(prob, r.potential_outliers) > 1e-7
    assert np.all(prob.residuals(res.model)[res.inliers] <= 0.05 * (1 + 1e-4))
    assert ((~res.inliers) & out).sum() == out.sum()


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("k", [1, 3, "all"])
def test_early_stop_is_exact(seed, k):
    """The exact early stop skips only the confirming LP: same inliers, model within eps,
    and its certificate holds (every datum left fits all its rows at the last w)."""
    x, y, _ = line_data(40, 0.3, 0.05, seed)
    for prob in (fitmatch.LineFit(x, y, 0.05), fitmatch.Homography(*homography_data(40, 0.2, 2.0, seed)[:2], 2.0)):
        a = fitmatch.kslack(prob, k=k, backend="highs-simplex", early_stop=True)
        b = fitmatch.kslack(prob, k=k, backend="highs-simplex", early_stop=False)
        assert not b.certified
        np.testing.assert_array_equal(a.inliers, b.inliers)
        assert a.n_lps == len(a.rounds) == b.n_lps - int(a.certified)
        assert a.max_inlier_residual <= prob.eps * (1 + 1e-6)
        ra = np.asarray(prob.residuals(a.model))[a.inliers]
        rb = np.asarray(prob.residuals(b.model))[b.inliers]
        assert np.all(ra <= prob.eps * (1 + 1e-6)) and np.all(rb <= prob.eps * (1 + 1e-6))
        if a.certified:
            rows = prob.rows()
            g = rows.A @ a.w - rows.b
            assert np.all(g[a.inliers[rows.owner]] <= 1e-7)
