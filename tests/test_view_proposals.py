"""Tests of affine view-simulation proposals (fitmatch.algorithms.view_proposals) and efm(proposals=)."""

import numpy as np
import pytest

from fitmatch.algorithms.efm import efm, synthetic_pair
from fitmatch.algorithms.view_proposals import detect_affine, fit_view_proposals, view_proposals, _view_params
from fitmatch.datasets.synthetic import textured_plane_pair
from fitmatch.errors import InputError
from fitmatch.features import detect
from fitmatch.geometry.homography import apply_homography, symmetric_transfer_error

GRID = np.mgrid[100:380:40, 80:280:40].reshape(2, -1).T.astype(float)


def grid_error(G, H):
    """Median distance (px) between the maps of G and H over the central part of the image."""
    return float(np.median(np.linalg.norm(apply_homography(G, GRID) - apply_homography(H, GRID), axis=1)))


def test_view_params_tilts_and_rolls():
    tilts, rolls = _view_params(2.0, 72.0)
    # tilt 1 once, then t = sqrt(2) at 0, 50.9, 101.8, 152.7 degrees and t = 2 at 0, 36, ..., 144
    assert tilts.count(1.0) == 1
    assert sum(np.isclose(t, np.sqrt(2)) for t in tilts) == 4
    assert sum(np.isclose(t, 2.0) for t in tilts) == 5
    assert max(rolls) < 180.0


def test_detect_affine_is_deterministic_and_superset_of_views():
    img1, _, _ = textured_plane_pair(seed=0, shape=(200, 260))
    a, b = detect_affine(img1), detect_affine(img1)
    assert np.array_equal(a.xy, b.xy) and np.array_equal(a.descriptors, b.descriptors)
    assert len(a) > 2 * len(detect(img1))         # the tilted views add keypoints
    assert np.allclose(np.linalg.norm(a.descriptors, axis=1), 1.0, atol=1e-5)
    assert (a.xy >= -1).all() and (a.xy[:, 0] <= 261).all() and (a.xy[:, 1] <= 201).all()
    with pytest.raises(InputError):
        detect_affine(img1, max_tilt=0.5)


@pytest.mark.parametrize("seed", [1, 2])
def test_views_reach_a_plane_that_plain_sift_cannot(seed):
    """At 70 degrees of foreshortening plain EFM finds no model; with view proposals it recovers
    the known homography, and its matches are correct under it."""
    img1, img2, H = textured_plane_pair(seed=seed, tilt_deg=70)
    f1, f2 = detect(img1), detect(img2)
    plain = efm(f1, f2, threshold=2.0, seed=0)
    assert plain.models == []
    vp = view_proposals(img1, img2, 2.0)
    assert vp.models and grid_error(vp.models[0], H) < 1.5
    res = efm(f1, f2, threshold=2.0, seed=0, proposals=vp)
    assert len(res.models) == 1 and grid_error(res.models[0], H) < 1.5
    e = symmetric_transfer_error(H, f1.xy[res.matches[:, 0]], f2.xy[res.matches[:, 1]])
    assert len(e) >= 10 and np.mean(e < 2.0) >= 0.6
    assert res.timings["polish"] > 0


def test_fit_view_proposals_sequential_two_planes():
    """Two planted planes: the sequential fit returns both, strongest first."""
    from fitmatch.datasets.synthetic import planted_plane_features

    f1, f2, m, lab, Hs = planted_plane_features(seed=0, n_planes=2, per_plane=80, n_outliers=20, dim=128,
                                                descriptor_noise=0.05)
    vp = fit_view_proposals(f1, f2, 1.0, min_inliers=15)
    assert len(vp.models) == 2 and vp.inliers[0] >= vp.inliers[1] >= 15
    for k, H in enumerate(Hs):
        pts = f1.xy[m[lab == k, 0]]
        err = [np.median(np.linalg.norm(apply_homography(G, pts) - apply_homography(H, pts), axis=1))
               for G in vp.models]
        assert min(err) < 1.0


def test_proposals_bad_input():
    f1, f2, H, _ = synthetic_pair(n=60, seed=0)
    with pytest.raises(InputError, match="proposals"):
        efm(f1, f2, proposals=[np.eye(2)])
    with pytest.raises(InputError, match="proposals"):
        efm(f1, f2, proposals=[np.full((3, 3), np.nan)])
    with pytest.raises(InputError, match="proposals"):
        efm(f1, f2, proposals=[np.zeros((3, 3))])
    with pytest.raises(InputError, match="ef"):
        efm(f1, f2, variant="ef", proposals=[H])


def test_proposals_true_model_with_no_sbr_support():
    """The true H given as a proposal: one model, and its matches are the planted pairs."""
    f1, f2, H, gt = synthetic_pair(n=120, seed=5, noise=0.3)
    res = efm(f1, f2, threshold=2.0, seed=0, proposals=[H], restarts=1)
    assert len(res.models) == 1
    found = {tuple(r) for r in res.matches.tolist()}
    assert len(found & {tuple(r) for r in gt.tolist()}) >= 0.95 * len(gt)


def test_proposals_never_raise_the_energy():
    """The proposals' run is added to the restarts: same seed, never a higher energy, one more
    restart energy, and the other restarts' energies are those of the call without proposals."""
    img1, img2, H = textured_plane_pair(seed=0, tilt_deg=55)
    f1, f2 = detect(img1), detect(img2)
    wrong = H @ np.array([[1, 0, 25.0], [0, 1, -10.0], [0, 0, 1]])
    for props in ([wrong], view_proposals(img1, img2, 2.0)):
        a = efm(f1, f2, threshold=2.0, seed=3, restarts=2)
        b = efm(f1, f2, threshold=2.0, seed=3, restarts=2, proposals=props)
        assert len(b.restart_energies) == 3 and b.restart_energies[:2] == a.restart_energies
        assert b.energy <= a.energy


def test_cli_match_views(tmp_path):
    """``fitmatch match --views`` on a generated 70-degree pair recovers the plane; without it, none."""
    import json

    import cv2
    from click.testing import CliRunner

    from fitmatch.cli import main

    img1, img2, H = textured_plane_pair(seed=2, tilt_deg=70)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    cv2.imwrite(str(a), img1)
    cv2.imwrite(str(b), img2)
    out = tmp_path / "out.json"
    r = CliRunner().invoke(main, ["match", str(a), str(b), "--views", "--json", str(out)])
    assert r.exit_code == 0, r.output
    j = json.loads(out.read_text())
    assert j["parameters"]["views"] and len(j["view_proposals"]["models"]) >= 1
    assert len(j["models"]) == 1 and grid_error(np.array(j["models"][0]), H) < 1.5
    r = CliRunner().invoke(main, ["match", str(a), str(b), "--json", str(out)])
    assert r.exit_code == 0 and json.loads(out.read_text())["models"] == []
    bad = CliRunner().invoke(main, ["match", str(a), str(b), "--views", "--max-tilt", "0.5"])
    assert bad.exit_code != 0 and "max_tilt" in bad.output


def test_noinit_with_proposals_keeps_the_true_plane():
    f1, f2, H, gt = synthetic_pair(n=80, seed=6, noise=0.3)
    a = efm(f1, f2, threshold=2.0, seed=1, variant="noinit", n_proposals=20)
    b = efm(f1, f2, threshold=2.0, seed=1, variant="noinit", n_proposals=20, proposals=[H])
    assert len(b.restart_energies) == len(a.restart_energies) + 1
    assert b.energy <= a.energy
    found = {tuple(r) for r in b.matches.tolist()}
    assert len(found & {tuple(r) for r in gt.tolist()}) >= 0.9 * len(gt)
