"""Registered benchmark tasks: their metrics agree with a direct computation."""

from __future__ import annotations

import numpy as np
import pytest

import fitmatch
from fitmatch.bench import data
from fitmatch.bench.tasks import available, get_task, run_task
from fitmatch.errors import InputError
from fitmatch.geometry.homography import apply_homography, transfer_error


def _run(method, dataset, params, seed=0):
    rec = run_task({"method": method, "dataset": dataset, "params": params, "seed": seed})
    assert rec["status"] == "ok", rec["error"] + rec["traceback"]
    return rec["metrics"]


def test_synthetic_homography_is_what_it_says():
    m = data.matches_for({"name": "synthetic_homography", "n_inliers": 50, "n_outliers": 25, "noise": 0.0}, seed=3)
    assert len(m.src) == 75 and m.truth.sum() == 50 and m.n_positive == 50
    assert np.allclose(apply_homography(m.H, m.src[m.truth]), m.dst[m.truth])
    assert np.median(transfer_error(m.H, m.src[~m.truth], m.dst[~m.truth])) > 20
    again = data.matches_for({"name": "synthetic_homography", "n_inliers": 50, "n_outliers": 25, "noise": 0.0}, seed=3)
    assert np.array_equal(again.src, m.src)   # reproducible from the seed


def test_bad_dataset_specs():
    with pytest.raises(InputError, match="nosuch"):
        data.matches_for({"name": "nosuch"})
    with pytest.raises(InputError, match="bad arguments"):
        data.matches_for({"name": "synthetic_homography", "colour": 1})
    with pytest.raises(InputError, match="unknown params"):
        get_task("homography.ransac").fn({"name": "synthetic_homography"}, {"thresh": 1}, 0)


@pytest.mark.skipif("kslack.line" not in available() or get_task("kslack.line").missing(),
                    reason="fitmatch.kslack not in this checkout")
def test_kslack_line_task_matches_direct_run():
    ds = {"name": "synthetic_line", "n": 40, "outlier_fraction": 0.25}
    got = _run("kslack.line", ds, {"k": 0.1, "eps": 0.05}, seed=2)
    d = data.line_data(ds, 2)
    res = fitmatch.kslack(fitmatch.LineFit(d.x, d.y, 0.05), k=0.1)
    assert got["k"] == 4 and got["n_lp"] == res.n_lps and got["n_removed"] == (~res.inliers).sum()
    assert got["outliers_removed"] + got["outliers_kept"] == 10
    assert got["outliers_removed"] + got["inliers_removed"] == got["n_removed"]
    r = np.abs(d.x * res.model[0] + res.model[1] - d.y)[res.inliers]
    assert got["rms"] == pytest.approx(np.sqrt(np.mean(r ** 2)))
    assert got["max_inlier_residual"] <= 0.05 * (1 + 1e-4)


@pytest.mark.skipif("kslack.homography" not in available() or get_task("kslack.homography").missing(),
                    reason="fitmatch.kslack not in this checkout")
def test_kslack_homography_task_on_planted_data():
    ds = {"name": "synthetic_homography", "n_inliers": 60, "n_outliers": 15, "noise": 0.3}
    got = _run("kslack.homography", ds, {"k": "all", "eps": 2.0}, seed=1)
    assert got["n_data"] == 75 and got["k"] == 75 and got["k_pct"] == 100.0
    assert got["tp"] + got["fp"] == 75 - got["n_removed"]
    # every kept match within eps (max-abs residual) => one-way RMS within sqrt(2) eps
    assert got["max_inlier_residual"] <= 2.0 * (1 + 1e-4) and got["rms"] <= 2.0 * np.sqrt(2)
    assert np.isfinite(got["gq"]) and got["fp"] <= 2   # a uniform outlier within 2 px: rare


def test_cmp_pair_scores(data_dir):
    m = data.matches_for({"name": "cmp", "pair": "graf"})
    assert len(m.src) > 100 and 0 < m.truth.sum() < len(m.src)
    got = _run("homography.ransac", {"name": "cmp", "pair": "graf"}, {"iterations": 300, "threshold": 3.0})
    assert np.isnan(got["gq"]) and got["gt_ste"] < 5 and got["tp"] > got["fp"]


@pytest.mark.skipif("kslack.sfm" not in available() or get_task("kslack.sfm").missing(),
                    reason="fitmatch.kslack / KnownRotationSfM not in this checkout")
def test_kslack_sfm_task_on_synthetic_scene():
    ds = {"name": "synthetic_sfm", "n_cameras": 4, "n_points": 25, "outlier_fraction": 0.1}
    got = _run("kslack.sfm", ds, {"k": 0.1, "eps": 1.0, "d1": 1.0, "d2": 30.0}, seed=0)
    scene, planted = data.sfm_data(ds, 0)
    assert got["n_obs"] == scene.n_obs and got["perturbed"] == planted.sum()
    assert got["perturbed_removed"] + got["perturbed_kept"] == planted.sum()
    # planted outliers are 10-40 px off with eps = 1: none can be kept; inlier noise 0.3 px (max-norm)
    assert got["perturbed_kept"] == 0
    assert got["max_inlier_residual"] <= 1.0 * (1 + 1e-4) and got["rms"] <= np.sqrt(2) * 1.0 * (1 + 1e-4)
    assert got["n_removed"] >= planted.sum()


@pytest.mark.skipif("efm.homography" not in available() or get_task("efm.homography").missing(),
                    reason="fitmatch.efm not in this checkout")
def test_fit_and_match_tasks_on_planted_pair():
    from fitmatch.algorithms.efm import synthetic_pair
    from fitmatch.evaluation.roc import roc_attributes

    ds = {"name": "synthetic_pair", "n": 60, "seed": 2}
    params = {"T": 2.0, "n_proposals": 50}
    f1, f2, H, gt = synthetic_pair(n=60, seed=2)
    for method in ("pearl.homography", "efm.homography"):
        got = _run(method, ds, params, seed=0)
        assert got["n_left"] == len(f1) and got["n_right"] == len(f2) and got["p"] == len(gt)
        assert got["tp"] + got["fp"] == got["n_matched"]
        assert got["tpr"] == pytest.approx(got["tp"] / len(gt))
        # planted scene, 0.3 px noise: the single model is found and nearly all true matches
        assert got["n_models"] >= 1 and got["gq"] < 1.2 and got["tpr"] > 0.8
    # EF and the direct call agree (same seed -> same result)
    res = fitmatch.efm(f1, f2, threshold=2.0, seed=0, variant="ef", sbr=0.8, n_proposals=50)
    roc = roc_attributes(res.matches, gt, len(f1), len(f2))
    assert _run("pearl.homography", ds, params, seed=0)["tp"] == roc.TP


@pytest.mark.skipif("efm.homography" not in available() or get_task("efm.homography").missing(),
                    reason="fitmatch.efm not in this checkout")
def test_fit_and_match_tasks_multi_region_ground_truth():
    """Two planted planes: one ground-truth model per region, per-model GQ / TP in the row."""
    from fitmatch.evaluation.multi_model import planted_scene
    from fitmatch.geometry.homography import symmetric_transfer_error

    ds = {"name": "synthetic_planes", "per_plane": 30, "n_outliers": 15}
    params = {"T": 2.0, "n_proposals": 50}
    got = _run("pearl.homography", ds, params, seed=1)
    # the same run by hand: scene, section-4 ground truth per region, EF
    s = planted_scene(per_plane=30, n_outliers=15)
    gt = s.ground_truth(threshold=2.0, n_restarts=5, seed=0)
    res = fitmatch.efm(s.f1, s.f2, threshold=2.0, seed=1, variant="ef", sbr=0.8, n_proposals=50)
    assert got["n_gt_models"] == 2 and got["p"] == len(gt.matches)
    est = {tuple(r) for r in res.matches.tolist()}
    for k in range(2):
        sel = gt.matches[gt.labels == k]
        a, b = s.f1.xy[sel[:, 0]], s.f2.xy[sel[:, 1]]
        ref = symmetric_transfer_error(gt.models[k], a, b).sum()
        want = min(symmetric_transfer_error(H, a, b).sum() for H in res.models) / ref
        assert got["gq" if k == 0 else "gq_2"] == pytest.approx(want, rel=1e-12)
        assert got[f"p_{k + 1}"] == len(sel)
        assert got[f"tp_{k + 1}"] == len({tuple(r) for r in sel.tolist()} & est)
    assert got["tp_1"] + got["tp_2"] == got["tp"] and got["p_1"] + got["p_2"] == got["p"]
    # planted planes, 0.3 px noise: both found, both models close to the ground truth's
    assert got["found_1"] == got["found_2"] == 1 and max(got["gq"], got["gq_2"]) < 1.2
    efm = _run("efm.homography", ds, params, seed=1)
    assert efm["n_gt_models"] == 2 and efm["found_1"] == efm["found_2"] == 1
    assert max(efm["gq"], efm["gq_2"]) < 1.2 and efm["tpr"] > 0.9
    # single-model sets keep their one ground-truth model
    one = _run("pearl.homography", {"name": "synthetic_pair", "n": 60, "seed": 2}, params)
    assert one["n_gt_models"] == 1 and "gq_2" not in one and one["tp_1"] == one["tp"]


def test_fm_pair_bad_specs():
    with pytest.raises(InputError, match="nosuch"):
        data.fm_pair({"name": "nosuch"})
    with pytest.raises(InputError, match="unknown arguments"):
        data.fm_pair({"name": "merton", "pair": [1, 2]})
    with pytest.raises(InputError, match="unknown arguments"):
        data.fm_pair({"name": "synthetic_planes", "planes": 2})


def test_merton_two_facade_ground_truth(data_dir):
    """Real data (Merton College I 001 -> 002): two ground-truth models, one per facade."""
    from fitmatch.datasets.merton import merton_planes
    from fitmatch.geometry.homography import symmetric_transfer_error

    p = data.fm_pair({"name": "merton", "a": 1, "b": 2}, T=2.0, max_features=3000, gt_restarts=1)
    planes = merton_planes((1, 2))
    regions = planes.region_masks(p.f1.xy, p.f2.xy)
    assert len(p.gt.models) == 2 and p.name == "merton1_001-002" and len(p.f1) == 3000
    for k in range(2):
        sel = p.gt.matches[p.gt.labels == k]
        assert len(sel) > 100
        assert regions[k][0][sel[:, 0]].all() and regions[k][1][sel[:, 1]].all()
        assert symmetric_transfer_error(p.gt.models[k], p.f1.xy[sel[:, 0]], p.f2.xy[sel[:, 1]]).max() <= 2.0 + 1e-9
        # the refined model stays near the exact plane-induced homography on the facade's matches
        d = symmetric_transfer_error(planes.homographies[k], p.f1.xy[sel[:, 0]], p.f2.xy[sel[:, 1]])
        assert np.median(d) < 2.0
