"""PEARL with homographies does not depend on where the image coordinates start: it fits in
coordinates centred on whole pixels, so a translation of both images leaves labels (and energies)
unchanged and moves the models by the same translation."""

import numpy as np
import pytest

from fitmatch.algorithms.pearl import pearl
from fitmatch.datasets.synthetic import planted_planes
from fitmatch.geometry.homography import apply_homography

OFFSETS = ([1e6, 1e6], [-3.5e5, 7.25e5])


def _grid(p):
    """Coordinates on a 1/256 px grid: exactly representable after any of OFFSETS is added."""
    return np.round(p * 256.0) / 256.0


@pytest.mark.parametrize("seed", [0])
def test_homography_offset_gives_the_same_labels_and_energies(seed):
    src, dst, lab, _ = planted_planes(seed=seed, n_planes=3, per_plane=40, n_outliers=20)
    src, dst = _grid(src), _grid(dst)
    kw = dict(threshold=4.0, label_cost=40.0, seed=seed, n_proposals=100)
    r0 = pearl(src, dst, **kw)
    assert len(r0.models) == 3
    for off in OFFSETS:
        r1 = pearl(src + off, dst + off, **kw)
        # the centred coordinates are the same bit for bit: the whole run is
        assert np.array_equal(r1.labels, r0.labels)
        assert np.array_equal(r1.energy_trace, r0.energy_trace)
        for H0, H1 in zip(r0.models, r1.models):
            # H1 maps src + off to dst + off as H0 maps src to dst
            assert np.allclose(apply_homography(H1, src + off) - off, apply_homography(H0, src), atol=1e-6)


def test_homography_offset_off_grid_same_labels():
    # arbitrary coordinates lose their last bits when 1e6 is added: the labels still agree
    src, dst, _, _ = planted_planes(seed=2, n_planes=3, per_plane=40, n_outliers=20)
    kw = dict(threshold=4.0, label_cost=40.0, seed=2, n_proposals=100)
    r0 = pearl(src, dst, **kw)
    r1 = pearl(src + 1e6, dst + 1e6, **kw)
    assert np.array_equal(r1.labels, r0.labels)
    assert r1.energy == pytest.approx(r0.energy, rel=1e-8)


def test_homography_offset_with_restarts_same_labels_and_models():
    # restarts run in the centred frame too; the returned models are mapped back once
    src, dst, _, _ = planted_planes(seed=1, n_planes=2, per_plane=40, n_outliers=20)
    src, dst = _grid(src), _grid(dst)
    kw = dict(threshold=4.0, label_cost=40.0, seed=1, n_proposals=60, restarts=1)
    r0 = pearl(src, dst, **kw)
    assert "restart" in r0.steps
    off = np.array([1e6, -2e6])
    r1 = pearl(src + off, dst + off, **kw)
    assert np.array_equal(r1.labels, r0.labels)
    assert np.array_equal(r1.energy_trace, r0.energy_trace)
    for H0, H1 in zip(r0.models, r1.models):
        assert np.allclose(apply_homography(H1, src + off) - off, apply_homography(H0, src), atol=1e-6)


@pytest.mark.parametrize("offset", [1e5, 1e6])
def test_fundamental_far_from_origin_is_fitted(offset):
    # far from the origin (fundamental matrices are fitted in centred coordinates; a restart's label
    # set keeps only the models the class accepts)
    from scipy.optimize import linear_sum_assignment

    from fitmatch.datasets.synthetic import planted_motions

    src, dst, gt = planted_motions(seed=0)[:3]
    r = pearl(src + offset, dst + offset, model="fundamental", seed=0)
    a, b = np.unique(r.labels), np.unique(gt)
    C = np.array([[np.sum((r.labels == x) & (gt == y)) for y in b] for x in a])
    i, j = linear_sum_assignment(-C)
    assert 1 - C[i, j].sum() / len(gt) <= 0.05
