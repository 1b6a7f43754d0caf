"""K-slack on known-rotation SfM: planted outliers, Theorem A.1, restoration, refinement, CLI."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.optimize import linprog

import fitmatch
from fitmatch.algorithms.restoration import restore_inliers
from fitmatch.algorithms.sfm import kslack_sfm
from fitmatch.datasets.sfm import synthetic_scene
from fitmatch.problems.sfm import KnownRotationSfM, refine

EPS = 1.0
DEPTH = (0.1, 100.0)


def _problem(seed, C=6, P=40, frac=0.1, noise=0.2, views=(4, 6)):
    scene, out = synthetic_scene(C, P, noise=noise, outlier_fraction=frac, skew=2.0, seed=seed, views=views)
    return scene, out, KnownRotationSfM(scene.obs, scene.K, scene.R, EPS, DEPTH)


def _check_contract(prob, res):
    inl = res.inliers
    m = res.model
    assert np.all(m.errors[inl] <= EPS * (1 + 1e-6))
    d1, d2 = DEPTH
    assert np.all(m.depths[inl] >= d1 * (1 - 1e-6)) and np.all(m.depths[inl] <= d2 * (1 + 1e-6))
    counts = np.bincount(prob.point[inl], minlength=prob.n_points)
    assert not np.any(counts == 1)  # a point left with one observation went with it


@pytest.mark.parametrize("seed,k", [(0, 1), (1, 1), (0, 0.1), (1, 0.1), (2, 0.1), (0, "all"), (2, "all")])
def test_planted_outliers(seed, k):
    scene, out, prob = _problem(seed)
    res = fitmatch.kslack(prob, k=k)
    _check_contract(prob, res)
    gross = out & (scene.reprojection_errors() >= 10.0)
    assert gross.sum() > 5
    _gross_removed_or_undetectable(prob, res.inliers, gross)
    assert res.model.points.shape == (prob.n_points, 3) and res.model.translations.shape == (prob.n_cameras, 3)
    assert res.model.errors.shape == (prob.n_data,) and res.inliers.shape == (prob.n_data,)
    # removed points are counted through dependent removals where they happened
    dep = np.concatenate([r.dependent for r in res.rounds])
    assert np.all(~res.inliers[dep])
    # K-slack also removes clean data (ties in O, points that lose their support); restoration,
    # with the cameras now known, brings most of it back and still no gross outlier
    rest = restore_inliers(prob, res.model, res.inliers)
    _gross_removed_or_undetectable(prob, rest.inliers, gross)
    assert rest.inliers[~out].mean() >= res.inliers[~out].mean()
    assert rest.inliers[~out].mean() > (0.55 if k == 1 else 0.75), (res.inliers[~out].mean(), rest.inliers[~out].mean())


def _gross_removed_or_undetectable(prob, inliers, gross):
    """A gross outlier may survive only on a point left with exactly 2 observations: two views
    always admit a point that fits both within eps when the offset runs along the epipolar line,
    so nothing can detect it there. On points with >= 3 kept observations it must be gone."""
    counts = np.bincount(prob.point[inliers], minlength=prob.n_points)
    kept = np.flatnonzero(inliers & gross)
    assert np.all(counts[prob.point[kept]] == 2), kept
    assert len(kept) <= max(1, 0.1 * gross.sum())


def _min_max_slack(prob, data):
    rows = prob.rows()
    sel = np.isin(rows.owner, data)
    A = rows.A[sel].toarray()
    cols = np.flatnonzero(np.abs(A).sum(axis=0) > 0)
    A = A[:, cols]
    n = A.shape[1]
    res = linprog(np.r_[np.zeros(n), 1.0], A_ub=np.hstack([A, -np.ones((len(A), 1))]), b_ub=rows.b[sel],
                  bounds=[(None, None)] * n + [(0, None)], method="highs")
    assert res.status == 0
    return res.fun


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("k", [2, 0.1])
def test_theorem_a1_every_round(seed, k):
    _, _, prob = _problem(seed, C=4, P=20, views=(3, 4))
    res = fitmatch.kslack(prob, k=k)
    checked = 0
    for r in res.rounds:
        if len(r.potential_outliers) >= r.k:
            checked += 1
            # O alone cannot be fitted within eps: positive minimum max-slack (independent LP)
            assert _min_max_slack(prob, r.potential_outliers) > 1e-7
    assert checked >= 1


def test_restoration_and_refinement():
    scene, out, prob = _problem(5)
    # L1 removes plenty; without the early stop the confirming LP moves the model, so some removed
    # data fit again (with it, L1's w has positive slack on every removed datum and, the L1 LP
    # decoupling per point once cameras are fixed, nothing need be restorable)
    res = fitmatch.kslack(prob, k="all", early_stop=False)
    rest = restore_inliers(prob, res.model, res.inliers)
    assert np.all(rest.inliers >= res.inliers)
    assert rest.inliers.sum() == res.inliers.sum() + rest.restored_obs_kept_points + rest.restored_obs_removed_points
    assert rest.inliers.sum() > res.inliers.sum()
    r = prob.residuals(rest.model)
    assert np.all(r[rest.inliers] <= EPS * (1 + 1e-6))  # restored data obey the same bound
    gross = out & (scene.reprojection_errors() >= 10.0)
    assert not np.any(rest.inliers[gross])
    counts = np.bincount(prob.point[rest.inliers], minlength=prob.n_points)
    assert not np.any(counts == 1)
    assert rest.removed_obs_after == (~rest.inliers).sum()
    assert rest.removed_points_after <= rest.removed_points_before
    # refinement lowers the least-squares error on the kept data; rotations untouched
    ref = refine(prob, rest.model, rest.inliers)
    from fitmatch.algorithms.restoration import pixel_residuals, rms
    before = rms(pixel_residuals(prob, rest.model.points, rest.model.translations)[rest.inliers])
    after = rms(pixel_residuals(prob, ref.points, ref.translations)[rest.inliers])
    assert after <= before + 1e-9 and np.allclose(ref.translations[prob.gauge], 0)
    assert np.array_equal(prob.R, scene.R)


def test_kslack_sfm_pipeline_counts():
    scene, out, prob = _problem(6)
    run = kslack_sfm(prob, k=0.1, restore=True, refine=True, backend="highs-simplex")
    s = run.summary()
    assert s["removed_obs"] == (~run.result.inliers).sum()
    assert s["removed_points"] == len(prob.removed_points(run.result.inliers))
    assert s["restoration"]["removed_obs_after"] == (~run.inliers).sum()
    assert s["rms_refined"] <= s["restoration"]["rms_after"] + 1e-9
    assert s["rms_lp"] > 0 and run.backend == "highs-simplex"


def test_cli_sfm(tmp_path):
    scene, _ = synthetic_scene(4, 25, noise=0.3, outlier_fraction=0.1, seed=2)
    path = tmp_path / "scene.npz"
    np.savez(path, obs=scene.obs, K=scene.K, R=scene.R)
    from fitmatch.cli import main
    out = tmp_path / "o.json"
    r = CliRunner().invoke(main, ["kslack", "sfm", str(path), "--eps", "1", "--k", "10%", "--perturb", "0.1:3",
                                  "--restore", "--backend", "highs-simplex", "--out", str(out),
                                  "--plot", str(tmp_path / "p.png")])
    assert r.exit_code == 0, r.output
    data = json.loads(out.read_text())
    assert data["summary"]["lps"] >= 1 and (tmp_path / "p.png").exists()
    assert len(data["points"]) == scene.n_points
    r = CliRunner().invoke(main, ["kslack", "sfm", "nonexistent-set"])
    assert r.exit_code != 0 and "DATASET" in r.output
    r = CliRunner().invoke(main, ["kslack", "sfm", str(path), "--perturb", "x"])
    assert r.exit_code != 0 and "FRACTION:PIXELS" in r.output


@pytest.mark.parametrize("seed", range(3))
def test_batched_restoration_equals_per_point(seed):
    """One stacked (block-diagonal) L1 triangulation gives the per-point loop's results."""
    from fitmatch.datasets.sfm import synthetic_scene

    scene, _ = synthetic_scene(6, 80, noise=0.5, outlier_fraction=0.15, seed=seed)
    prob = fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0)
    res = fitmatch.kslack(prob, k=0.1, backend="highs-simplex")
    a = restore_inliers(prob, res.model, res.inliers, batch=True)
    b = restore_inliers(prob, res.model, res.inliers, batch=False)
    assert a.removed_points_before > 0 and a.restored_points > 0
    np.testing.assert_array_equal(a.inliers, b.inliers)
    assert (a.restored_points, a.restored_obs_removed_points, a.restored_obs_kept_points) == \
        (b.restored_points, b.restored_obs_removed_points, b.restored_obs_kept_points)
    np.testing.assert_allclose(a.model.points, b.model.points, atol=1e-6, equal_nan=True)
    assert np.all(prob.residuals(a.model)[a.inliers] <= 1.0 * (1 + 1e-6))
