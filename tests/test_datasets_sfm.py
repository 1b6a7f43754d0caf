"""Loaders of the known-rotation SfM data: counts from PROVENANCE.md, proper rotations,
reference reprojection errors, perturbation and synthetic scenes."""

import numpy as np
import pytest

from fitmatch.datasets import sfm
from fitmatch.errors import InputError

COUNTS = {  # PROVENANCE.md of each folder: cameras, points, observations
    "dinosaur": (36, 4983, 16432),
    "model_house": (10, 672, 2846),
    "merton_college_1": (3, 717, 1675),
    "lund_door": (12, 17650, 140585),
    "alcatraz": (172, 14828, 169618),
}
# median / 90% reprojection error of the source's own points quoted in PROVENANCE.md
# (House's figures are of the Euclidean error, the others of max(|dx|, |dy|))
REFERENCE = {"model_house": (0.26, 0.73, "l2"), "lund_door": (0.22, 0.54, "max"), "alcatraz": (0.38, 1.30, "max")}


def _check_cameras(d):
    R = d.R
    assert np.allclose(np.einsum("cij,ckj->cik", R, R), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0, atol=1e-9)
    assert np.allclose(np.tril(d.K, -1), 0) and np.all(np.diagonal(d.K, axis1=1, axis2=2) > 0)
    assert np.allclose(d.K[:, 2, 2], 1.0)


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_counts_and_rotations(data_dir, name):
    d = sfm.LOADERS[name]()
    C, P, M = COUNTS[name]
    assert (d.n_cameras, d.n_points, d.n_obs) == (C, P, M)
    assert d.obs.shape == (M, 4) and np.all(np.isfinite(d.obs))
    p, c = d.obs[:, 0].astype(int), d.obs[:, 1].astype(int)
    assert p.min() == 0 and p.max() == P - 1 and c.min() == 0 and c.max() == C - 1
    assert len(np.unique(p * C + c)) == M  # one observation per (point, camera)
    assert np.bincount(p, minlength=P).min() >= 2
    _check_cameras(d)
    if d.points is not None:
        e = d.reprojection_errors()
        uv, depth = d.project()
        if REFERENCE.get(name, (0, 0, "max"))[2] == "l2":
            e = np.linalg.norm(uv - d.obs[:, 2:4], axis=1)
        assert np.all(depth > 0)  # every reference point in front of every camera that sees it
        med, p90 = np.median(e), np.percentile(e, 90)
        if name in REFERENCE:
            assert med == pytest.approx(REFERENCE[name][0], abs=0.01)
            assert p90 == pytest.approx(REFERENCE[name][1], abs=0.01)
        assert med < 1.0


def test_dinosaur_cameras_reproject_tracks(data_dir):
    # no reference points in the source: linear triangulation with our K [R | t] must fit the tracks
    d = sfm.dinosaur()
    assert d.mirrored  # VGG frame is left-handed; see module docstring
    assert np.allclose(d.K, d.K[0])  # one shared K, with skew
    assert d.K[0, 0, 1] == pytest.approx(-78.6, abs=0.1)
    P = d.projection_matrices()
    errs, depths = [], []
    p = d.obs[:, 0].astype(int)
    for i in range(0, d.n_points, 40):
        rows = d.obs[p == i]
        X = sfm._dlt(P[rows[:, 1].astype(int)], rows[:, 2:4])
        h = np.einsum("mij,j->mi", P[rows[:, 1].astype(int)], np.r_[X, 1.0])
        errs.extend(np.max(np.abs(h[:, :2] / h[:, 2:3] - rows[:, 2:4]), axis=1))
        depths.extend(h[:, 2])
    assert np.median(errs) < 0.5 and np.all(np.array(depths) > 0)


def test_merton_reference_below_one_pixel(data_dir):
    d = sfm.merton_college_1()
    assert d.reprojection_errors().max() < 1.0


def test_perturb_is_seeded_and_bounded():
    scene, _ = sfm.synthetic_scene(4, 40, seed=3)
    a, ma = sfm.perturb(scene, 0.15, 5.0, seed=7)
    b, mb = sfm.perturb(scene, 0.15, 5.0, seed=7)
    assert np.array_equal(a.obs, b.obs) and np.array_equal(ma, mb)
    assert ma.sum() == round(0.15 * scene.n_obs)
    delta = np.abs(a.obs - scene.obs)
    assert np.all(delta[~ma] == 0) and delta[ma].max() <= 5.0 and np.all(delta[:, :2] == 0)
    assert scene.obs is not a.obs and not np.shares_memory(scene.obs, a.obs)
    with pytest.raises(InputError, match="fraction"):
        sfm.perturb(scene, 1.5)


def test_synthetic_scene_truth():
    scene, out = sfm.synthetic_scene(6, 100, outlier_fraction=0.2, noise=0.5, seed=0, skew=3.0)
    _check_cameras(scene)
    e = scene.reprojection_errors()
    assert e[~out].max() <= 0.5 + 1e-9 and e[out].min() >= 10.0 - 0.5
    _, depth = scene.project()
    assert depth.min() > 8 and depth.max() < 12


def test_load_errors(tmp_path):
    with pytest.raises(InputError, match="DATASET"):
        sfm.load("no-such-set")
    np.savez(tmp_path / "x.npz", obs=np.zeros((1, 4)))
    with pytest.raises(InputError, match="missing 'K'"):
        sfm.load(tmp_path / "x.npz")
