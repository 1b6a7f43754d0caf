"""Fundamental matrices in pixel coordinates: the 8-point method enforces rank 2 where it solves
(Hartley-normalised coordinates), and PEARL-F fits in centred coordinates, so neither the image
size nor an offset of the coordinates changes what is found."""

import cv2
import numpy as np
import pytest

from fitmatch.algorithms.pearl import pearl
from fitmatch.datasets.synthetic import planted_motions
from fitmatch.models import get_model
from fitmatch.models.fundamental import eight_point, inlier_eight_point_refine, sampson_distance

F_MODEL = get_model("fundamental")


def _unit(A):
    A = A / np.linalg.norm(A)
    return A * np.sign(A.ravel()[np.argmax(np.abs(A))])


@pytest.mark.parametrize("seed", range(4))
def test_eight_point_equals_opencv_fm_8point_on_noisy_pixels(seed):
    # OpenCV's 8-point also projects to rank 2 in the normalised coordinates: the same matrix.
    # (Projected in pixels instead, the result is off by up to 7e-2 here and its inliers' mean
    # Sampson distance reaches tens of pixels.)
    src, dst, lab, _ = planted_motions(seed=seed, noise=1.0)
    m = lab == 1
    s, d = src[m] + [300.0, 200.0], dst[m] + [250.0, 100.0]
    F = eight_point(s, d)
    C, _ = cv2.findFundamentalMat(s, d, cv2.FM_8POINT)
    assert np.abs(_unit(F) - _unit(C)).max() < 1e-6
    assert np.median(sampson_distance([F], s, d)) < 1.5       # noise 1 px per coordinate


def test_inlier_polish_is_the_eight_point_fit_of_its_inliers():
    src, dst, lab, _ = planted_motions(seed=3, noise=1.0)
    m = lab == 2
    s, d = src[m] + [300.0, 200.0], dst[m] + [250.0, 100.0]
    start = eight_point(s[:10], d[:10])
    (G,) = inlier_eight_point_refine([start], s, d, 1e9, iterations=1)   # every match an inlier
    assert np.abs(_unit(G) - _unit(eight_point(s, d))).max() < 1e-8


def test_fundamental_translated_keeps_the_relation():
    src, dst, lab, Fs = planted_motions(seed=1)
    t1, t2 = np.array([310.0, -25.0]), np.array([7.0, 4.0e5])
    for F in Fs:
        G = F_MODEL.translated(F, t1, t2)
        assert abs(np.linalg.det(G)) < 1e-12 and np.isclose(np.linalg.norm(G), 1.0)
        np.testing.assert_allclose(sampson_distance([G], src - t1, dst - t2), sampson_distance([F], src, dst),
                                   rtol=1e-6, atol=1e-6)
        back = F_MODEL.translated(G, -t1, -t2)
        assert min(np.abs(back - F).max(), np.abs(back + F).max()) < 1e-9


def test_pearl_fundamental_offset_gives_the_same_labels_and_energies():
    # coordinates on a 1/256 px grid stay exact after the offset: the centred run is the same bit for bit
    src, dst, lab, _ = planted_motions(seed=2, n_motions=2, per_motion=40, n_outliers=20)
    src, dst = np.round(src * 256.0) / 256.0, np.round(dst * 256.0) / 256.0
    kw = dict(model="fundamental", seed=0, n_proposals=80, restarts=1)
    r0 = pearl(src, dst, **kw)
    off = np.array([1e6, -3.5e5])
    r1 = pearl(src + off, dst + off, **kw)
    assert np.array_equal(r1.labels, r0.labels)
    assert np.array_equal(r1.energy_trace, r0.energy_trace)
    for F0, F1 in zip(r0.models, r1.models):
        # F1 relates src + off and dst + off as F0 relates src and dst
        G = F_MODEL.translated(F1, off, off)
        assert min(np.abs(G - F0).max(), np.abs(G + F0).max()) < 1e-6


def test_pearl_fundamental_reports_the_data_term_of_its_labelling():
    src, dst, lab, _ = planted_motions(seed=4, n_motions=2, per_motion=40, n_outliers=20)
    T, cap = 5.0, 50.0
    r = pearl(src, dst, model="fundamental", seed=0, n_proposals=60, restarts=1)
    D = np.minimum(sampson_distance(r.models, src, dst), cap)
    inl = r.labels >= 0
    data = D[np.flatnonzero(inl), r.labels[inl]].sum() + T * (~inl).sum()
    assert r.data == pytest.approx(data, rel=1e-6)
    e = r.energy_trace.sum(axis=1)
    assert np.all(np.diff(e) <= 1e-9 * max(1.0, abs(e[0])))
