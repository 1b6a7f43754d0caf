"""PEARL-F search options: plane + parallax proposals (6-match solver) and split samples in the
restarts' proposals."""

import cv2
import numpy as np
import pytest

import fitmatch
from fitmatch.datasets.synthetic import planted_motions
from fitmatch.errors import InputError
from fitmatch.evaluation.misclassification import misclassification
from fitmatch.geometry.graph import delaunay_edges, neighbour_lists
from fitmatch.models import FundamentalModel
from fitmatch.models.base import label_proposals
from fitmatch.models.fundamental import PlaneParallaxSampler, eight_point, plane_parallax, sampson_distance


def _box_scene(seed, n_face=30, n_off=30, noise=0.0):
    """A rigid object seen in two views: n_face points on one plane, n_off points off it."""
    rng = np.random.default_rng(seed)
    K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    uv = rng.uniform(-2, 2, (n_face, 2))                    # the plane Z = 5 + 0.4 X - 0.3 Y
    xy = rng.uniform(-1, 1, (n_off, 2))
    z = rng.uniform(4.0, 7.0, n_off)
    X = np.r_[np.c_[uv, 5.0 + 0.4 * uv[:, 0] - 0.3 * uv[:, 1]], np.c_[xy * z[:, None], z]]
    ang = rng.normal(0, 0.1, 3)
    R, _ = cv2.Rodrigues(ang)
    t = rng.normal(0, 1, 3)
    t = 0.5 * t / np.linalg.norm(t)
    Y = X @ R.T + t

    def proj(P):
        p = P @ K.T
        return p[:, :2] / p[:, 2:]

    src = proj(X) + rng.normal(0, noise, (len(X), 2))
    dst = proj(Y) + rng.normal(0, noise, (len(X), 2))
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    Ki = np.linalg.inv(K)
    F = Ki.T @ tx @ R @ Ki
    return src, dst, F / np.linalg.norm(F)


def _same_up_to_scale(A, B):
    A, B = A / np.linalg.norm(A), B / np.linalg.norm(B)
    return min(np.abs(A - B).max(), np.abs(A + B).max())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_plane_parallax_recovers_the_motion_from_4_plane_and_2_off_plane_matches(seed):
    src, dst, F_true = _box_scene(seed)
    rng = np.random.default_rng(seed)
    idx = np.r_[rng.choice(30, 4, replace=False), 30 + rng.choice(30, 2, replace=False)]
    F, k = plane_parallax(src[idx][None], dst[idx][None])
    assert len(F) == 1 and k.tolist() == [0]
    assert np.linalg.svd(F[0], compute_uv=False)[2] < 1e-12 * np.linalg.norm(F[0])    # rank 2
    # the whole motion, not only the sample, is on it: the ground truth and OpenCV's 8-point
    # fit of all exact matches give the same matrix
    assert sampson_distance(F, src, dst).max() < 1e-8
    assert _same_up_to_scale(F[0], F_true) < 1e-8
    F_cv, _ = cv2.findFundamentalMat(src, dst, cv2.FM_8POINT)
    assert _same_up_to_scale(F[0], F_cv) < 1e-6


def test_plane_parallax_rejects_samples_without_parallax_and_batches_like_one_by_one():
    src, dst, _ = _box_scene(3)
    on_plane = np.arange(6)                     # all 6 on the plane: no epipole
    F, k = plane_parallax(src[on_plane][None], dst[on_plane][None])
    assert len(F) == 0 and len(k) == 0
    rng = np.random.default_rng(0)
    idx = np.array([np.r_[rng.choice(30, 4, replace=False), 30 + rng.choice(30, 2, replace=False)]
                    for _ in range(5)])
    idx = np.r_[idx[:2], on_plane[None], idx[2:]]
    F, k = plane_parallax(src[idx], dst[idx])
    assert k.tolist() == [0, 1, 3, 4, 5]
    for f, j in zip(F, k):
        one, _ = plane_parallax(src[idx[j]][None], dst[idx[j]][None])
        np.testing.assert_allclose(f, one[0], rtol=0, atol=1e-14)
    assert PlaneParallaxSampler().sample_size == 6


def test_pearl_with_plane_parallax_proposals_only_finds_planted_motions():
    src, dst, lab, _ = planted_motions(seed=1, n_motions=2, per_motion=80, n_outliers=20, noise=0.3)
    r = fitmatch.pearl(src, dst, model="fundamental", n_proposals=0, parallax_proposals=200, seed=0,
                       restarts=0)
    assert len(r.models) == 2 and misclassification(r.labels, lab) <= 0.03
    e = r.energy_trace.sum(axis=1)
    assert np.all(np.diff(e) <= 1e-9 * max(1.0, abs(e[0])))
    # deterministic per seed; the default draws none (the 7-point stream is unchanged)
    again = fitmatch.pearl(src, dst, model="fundamental", n_proposals=0, parallax_proposals=200, seed=0,
                           restarts=0)
    np.testing.assert_array_equal(r.labels, again.labels)
    a = fitmatch.pearl(src, dst, model="fundamental", n_proposals=60, seed=2, restarts=0)
    b = fitmatch.pearl(src, dst, model="fundamental", n_proposals=60, seed=2, restarts=0, parallax_proposals=0)
    np.testing.assert_array_equal(a.energy_trace, b.energy_trace)
    with pytest.raises(InputError, match="parallax_proposals"):
        fitmatch.pearl(src, dst, n_proposals=20, parallax_proposals=10)          # homography: no such solver
    with pytest.raises(InputError, match="parallax_proposals"):
        fitmatch.pearl(src, dst, model="fundamental", parallax_proposals=-1)


def test_split_samples_propose_each_of_two_motions_absorbed_by_one_model():
    src, dst, lab, Fs = planted_motions(seed=2, n_motions=2, per_motion=60, n_outliers=0, noise=0.0)
    labels = np.zeros(len(src), np.int64)                     # both motions under one label
    merged = eight_point(src, dst)
    nbrs = neighbour_lists(len(src), delaunay_edges(src), 1)
    M = FundamentalModel()

    def cover(F, k):
        return np.mean(sampson_distance([F], src[lab == k], dst[lab == k])[:, 0] < 1.0)

    assert max(cover(merged, 1), cover(merged, 2)) < 0.9
    kw = dict(n_member=0, n_union=0, n_outlier=0, iterations=2)
    none = label_proposals(M, src, dst, labels, [merged], np.random.default_rng(0), 1.0, 1.0, nbrs, **kw)
    assert len(none) == 0                                     # n_split defaults to 0
    props = label_proposals(M, src, dst, labels, [merged], np.random.default_rng(0), 1.0, 1.0, nbrs,
                            n_split=20, **kw)
    assert 0 < len(props)
    assert max(cover(F, 1) for F in props) > 0.95 and max(cover(F, 2) for F in props) > 0.95
    # the samples stay inside the label: with motion 2 labelled outlier, a split proposal is
    # motion 1's matrix and none is motion 2's (the other roots of a 7-point sample fit neither)
    only1 = np.where(lab == 1, 0, -1)
    props1 = label_proposals(M, src, dst, only1, [merged], np.random.default_rng(1), 1.0, 1.0, nbrs,
                             n_split=10, **kw)
    assert max(cover(F, 1) for F in props1) > 0.95 and max(cover(F, 2) for F in props1) < 0.5


def test_pearl_split_proposals_only_enter_the_restarts():
    src, dst, lab, _ = planted_motions(seed=4, n_motions=3, per_motion=60, n_outliers=40, noise=0.5)
    kw = dict(model="fundamental", n_proposals=100, seed=4)
    r0 = fitmatch.pearl(src, dst, restarts=1, split_proposals=0, **kw)
    r1 = fitmatch.pearl(src, dst, restarts=1, split_proposals=10, **kw)
    k = r0.steps.index("restart")
    np.testing.assert_array_equal(r0.energy_trace[:k], r1.energy_trace[:k])   # the same first run
    assert r1.n_proposals > r0.n_proposals
    e = r1.energy_trace.sum(axis=1)
    assert np.all(np.diff(e) <= 1e-9 * max(1.0, abs(e[0])))
    with pytest.raises(InputError, match="split_proposals"):
        fitmatch.pearl(src, dst, split_proposals=-1, **kw)
    # the fundamental default draws 10 per model; the homography class does not restart
    default = fitmatch.pearl(src, dst, restarts=1, **kw)
    np.testing.assert_array_equal(default.energy_trace, r1.energy_trace)


def test_pearl_split_refresh_keeps_the_first_expansion_and_never_raises_the_energy():
    src, dst, lab, _ = planted_motions(seed=5, n_motions=3, per_motion=60, n_outliers=40, noise=0.5)
    kw = dict(model="fundamental", n_proposals=60, seed=3, restarts=0)
    r0 = fitmatch.pearl(src, dst, **kw)
    r1 = fitmatch.pearl(src, dst, split_refresh=10, **kw)
    np.testing.assert_array_equal(r0.energy_trace[:3], r1.energy_trace[:3])   # init, expand, refit
    e = r1.energy_trace.sum(axis=1)
    assert np.all(np.diff(e) <= 1e-9 * max(1.0, abs(e[0])))
    if r1.n_iterations > 1:
        assert r1.n_proposals > r0.n_proposals
    with pytest.raises(InputError, match="split_refresh"):
        fitmatch.pearl(src, dst, split_refresh=-1, **kw)
