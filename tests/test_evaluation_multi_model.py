"""Multi-region scenes and per-model scores (fitmatch.evaluation.multi_model, roc.tp_per_model)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay

from fitmatch.datasets.synthetic import planted_plane_features
from fitmatch.errors import InputError
from fitmatch.evaluation.ground_truth import ground_truth
from fitmatch.evaluation.multi_model import (labelled_regions, match_scores, planted_scene,
                                             single_model_scene)
from fitmatch.evaluation.roc import roc_attributes, tp_per_model
from fitmatch.geometry.homography import apply_homography, dlt_homography, symmetric_transfer_error


def test_tp_per_model_against_sets():
    rng = np.random.default_rng(0)
    for _ in range(20):
        n1, n2, k = 30, 25, 3
        gt = np.c_[rng.permutation(n1)[:15], rng.permutation(n2)[:15]]
        lab = rng.integers(0, k, len(gt))
        est = np.vstack([gt[rng.random(len(gt)) < 0.6], np.c_[rng.integers(0, n1, 8), rng.integers(0, n2, 8)]])
        est = np.vstack([est, est[:3]])                      # duplicates count once
        want = [len({tuple(r) for r in gt[lab == j]} & {tuple(r) for r in est}) for j in range(k)]
        assert tp_per_model(est, gt, lab, k, n_right=n2).tolist() == want
        assert tp_per_model(est, gt, lab, k).tolist() == want   # n_right from the data
        # the per-model TPs partition TP (ground-truth matches are one-to-one)
        assert sum(want) == roc_attributes(est, gt, n1, n2).TP
    with pytest.raises(InputError, match="gt_labels"):
        tp_per_model(gt, gt, lab[:-1], k)
    with pytest.raises(InputError, match="gt_labels must lie"):
        tp_per_model(gt, gt, lab + 5, k)


def _dist_to_polygon(poly, p):
    d = np.inf
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
        d = min(d, np.linalg.norm(p - (a + t * (b - a))))
    return d


def test_labelled_regions_are_grown_hulls():
    rng = np.random.default_rng(3)
    H = np.array([[1.1, 0.05, 20.0], [-0.02, 0.95, -10.0], [1e-4, 0.0, 1.0]])
    pts = rng.uniform(100, 200, (12, 2))
    out = rng.uniform(0, 300, (5, 2))
    m = np.c_[np.vstack([pts, out]), np.vstack([apply_homography(H, pts), out])]
    lab = np.r_[np.full(12, 2), np.zeros(5, int)]
    q1, q2 = rng.uniform(50, 250, (400, 2)), rng.uniform(50, 300, (400, 2))
    regions, starts = labelled_regions(m, lab, q1, q2, margin=10.0)
    assert len(regions) == 1 and np.allclose(starts[0] / starts[0][2, 2], H / H[2, 2], atol=1e-6)
    for side, q, src in ((0, q1, m[:12, :2]), (1, q2, m[:12, 2:])):
        poly = src[ConvexHull(src).vertices]
        tri = Delaunay(src)
        want = np.array([tri.find_simplex(p) >= 0 or _dist_to_polygon(poly, p) <= 10.0 for p in q])
        assert np.array_equal(regions[0][side], want)
        assert 0 < want.sum() < len(q)
    with pytest.raises(InputError, match="no region"):
        labelled_regions(m, np.zeros(len(m), int), q1, q2)
    line = np.c_[np.arange(5.0), np.arange(5.0), np.arange(5.0), np.arange(5.0)]
    with pytest.raises(InputError, match="label 1"):
        labelled_regions(line, np.ones(5, int), q1, q2)
    with pytest.raises(InputError, match="labels has"):
        labelled_regions(m, lab[:-1], q1, q2)
    with pytest.raises(InputError, match="margin"):
        labelled_regions(m, lab, q1, q2, margin=-1)


def test_planted_plane_features_truth():
    f1, f2, m, lab, Hs = planted_plane_features(seed=4, n_planes=3, per_plane=20, n_outliers=10, noise=0.2)
    assert len(f1) == len(f2) == 70 and len(m) == 60 and np.bincount(lab).tolist() == [20, 20, 20]
    for k in range(3):
        mk = m[lab == k]
        err = symmetric_transfer_error(Hs[k], f1.xy[mk[:, 0]], f2.xy[mk[:, 1]])
        assert err.max() < 3.0
        others = [j for j in range(3) if j != k]
        assert all(np.median(symmetric_transfer_error(Hs[j], f1.xy[mk[:, 0]], f2.xy[mk[:, 1]])) > 10
                   for j in others)
    # true pairs share a descriptor (up to noise), unmatched features do not
    sim = np.sum(f1.descriptors[m[:, 0]] * f2.descriptors[m[:, 1]], axis=1)
    assert sim.min() > 0.8
    again = planted_plane_features(seed=4, n_planes=3, per_plane=20, n_outliers=10, noise=0.2)
    assert np.array_equal(again[0].xy, f1.xy) and np.array_equal(again[2], m)


def test_match_scores_multi_model():
    s = planted_scene(seed=2, per_plane=25, n_outliers=10)
    gt = s.ground_truth(threshold=2.0, n_restarts=2)
    P = np.bincount(gt.labels, minlength=2)
    assert len(gt.models) == 2 and np.all(P >= 23)       # 25 planted pairs per plane, 0.3 px noise
    # drop model 2 and half of its matches: GQ of model 2 is its best remaining model's (model 1's)
    keep = (gt.labels == 0) | (np.arange(len(gt.matches)) % 2 == 0)
    sc = match_scores(gt.models[:1], gt.matches[keep], gt, s.f1.xy, s.f2.xy)
    roc = roc_attributes(gt.matches[keep], gt.matches, len(s.f1), len(s.f2))
    assert sc.roc == roc
    assert sc.p_per_model.tolist() == P.tolist()
    assert sc.tp_per_model.tolist() == [P[0], int(keep[gt.labels == 1].sum())]
    assert sc.found().tolist() == [True, sc.tp_per_model[1] >= P[1] / 2]
    sel = gt.matches[gt.labels == 1]
    a, b = s.f1.xy[sel[:, 0]], s.f2.xy[sel[:, 1]]
    want = symmetric_transfer_error(gt.models[0], a, b).sum() / symmetric_transfer_error(gt.models[1], a, b).sum()
    assert sc.gq[0] == pytest.approx(1.0) and sc.gq[1] == pytest.approx(want) and want > 10
    m = sc.metrics()
    assert m["gq"] == sc.gq[0] and m["gq_2"] == sc.gq[1] and m["tp_1"] + m["tp_2"] == m["tp"]
    assert m["p_1"] + m["p_2"] == m["p"] and m["found_1"] == 1
    # no estimated model: GQ inf for both
    assert np.all(np.isinf(match_scores([], np.zeros((0, 2), int), gt, s.f1.xy, s.f2.xy).gq))


def test_single_model_scene_is_the_whole_image_ground_truth():
    from fitmatch.algorithms.efm import synthetic_pair

    f1, f2, H, _ = synthetic_pair(n=40, seed=1)
    s = single_model_scene("x", f1, f2, H)
    a = s.ground_truth(threshold=2.0, n_restarts=2, seed=0)
    b = ground_truth(f1, f2, [H], threshold=2.0, n_restarts=2, seed=0)
    assert np.array_equal(a.matches, b.matches) and np.allclose(a.models[0], b.models[0])
    assert s.region_features() == [(len(f1), len(f2))]


def test_planted_scene_starts_are_the_planes():
    s = planted_scene(seed=5, n_planes=2, per_plane=30, n_outliers=0, noise=0.0)
    f1, f2, m, lab, Hs = planted_plane_features(seed=5, n_planes=2, per_plane=30, n_outliers=0, noise=0.0)
    for k in range(2):
        H = dlt_homography(f1.xy[m[lab == k, 0]], f2.xy[m[lab == k, 1]])
        assert np.allclose(s.starts[k], H)
        assert np.allclose(s.starts[k] / s.starts[k][2, 2], Hs[k] / Hs[k][2, 2], atol=1e-6)
