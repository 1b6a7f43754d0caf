"""The classes of issue 19 (library side): image types, undetermined points, bad arguments reported
under the caller's name, work limits, coordinates far from the origin."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import fitmatch
from fitmatch import InputError
from fitmatch.datasets.synthetic import synthetic_pair, textured_plane_pair
from fitmatch.features import Features, as_gray_uint8, match_ratio

from _kslack_helpers import homography_data, line_data


def _same_features(a, b):
    return len(a) == len(b) and np.array_equal(a.xy, b.xy) and np.array_equal(a.descriptors, b.descriptors)


@pytest.fixture(scope="module")
def colour():
    """A BGR uint8 image whose channels differ (so colour conversion matters)."""
    g, _, _ = textured_plane_pair(seed=4, shape=(120, 160))
    rng = np.random.default_rng(0)
    return np.dstack([g, np.roll(g, 3, axis=1), (0.5 * g + 60 * rng.random(g.shape)).astype(np.uint8)])


# ------------------------------------------------------------------ detect: every image type
def test_every_image_type_gives_the_uint8_features(colour):
    grey = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY)
    ref_grey, ref_colour = fitmatch.detect(grey), fitmatch.detect(colour)
    assert len(ref_grey) > 20 and _same_features(ref_grey, ref_colour)
    for img in (grey.astype(np.uint16) * 257, grey.astype(np.uint16) << 8, grey / 255.0,
                (grey / 255.0).astype(np.float32), grey.astype(np.float64), grey[:, :, None], grey.astype(np.int32),
                ((grey.astype(np.uint16) << 4) << 4)):       # 12-bit data shifted up to 16 bits
        assert _same_features(fitmatch.detect(img), ref_grey), img.dtype
    bgra = cv2.cvtColor(colour, cv2.COLOR_BGR2BGRA)
    bgra[:, :, 3] = 17  # alpha is ignored
    for img in (colour.astype(np.uint16) * 257, colour / 255.0, colour.astype(np.float32) / 255, bgra, bgra / 255.0):
        assert _same_features(fitmatch.detect(img), ref_colour), (img.dtype, img.shape)


@pytest.mark.parametrize("ext", [".png", ".jpg"])
def test_path_and_imread_give_the_same_features(tmp_path, colour, ext):
    path = tmp_path / f"img{ext}"
    cv2.imwrite(str(path), colour)
    assert _same_features(fitmatch.detect(path), fitmatch.detect(cv2.imread(str(path))))
    assert _same_features(fitmatch.detect(str(path)), fitmatch.detect(cv2.imread(str(path))))


def test_bad_images_are_refused_by_name():
    g = np.full((40, 40), 0.5)
    g[5:10, 5:10] = np.nan
    for bad, what in [(g, "NaN"), (np.full((40, 40), np.inf), "NaN"), (np.ones((40, 40)) * 300.0, r"\[0, 1\]"),
                      (np.ones((40, 40), bool), "dtype"), (np.ones((40, 40), complex), "dtype"),
                      (-np.ones((40, 40), np.int16), "0..255"), (np.zeros((4, 4, 2), np.uint8), "shape"),
                      (np.zeros((0, 4), np.uint8), "empty")]:
        with pytest.raises(InputError, match=what):
            fitmatch.detect(bad)
    with pytest.raises(InputError, match="image2"):
        fitmatch.view_proposals(np.zeros((40, 40), np.uint8), g)
    assert as_gray_uint8(np.array([[0.0, 1.0]])).tolist() == [[0, 255]]


@pytest.mark.parametrize("kw, name", [({"max_features": -1}, "max_features"), ({"max_features": 1.5}, "max_features"),
                                      ({"max_features": "10"}, "max_features"),
                                      ({"contrast_threshold": -1}, "contrast_threshold"),
                                      ({"contrast_threshold": float("nan")}, "contrast_threshold")])
def test_detect_parameters(kw, name):
    with pytest.raises(InputError, match=name):
        fitmatch.detect(np.zeros((20, 20), np.uint8), **kw)


def test_tiny_images_have_no_features_rather_than_a_crash():
    one = np.zeros((1, 1), np.uint8)
    assert len(fitmatch.detect(one)) == 0 and len(fitmatch.detect_affine(one)) == 0
    vp = fitmatch.view_proposals(one, one)
    assert vp.models == [] and vp.n_matches == 0
    assert fitmatch.detect_affine(np.zeros((3, 300), np.uint8), max_tilt=8.0).xy.shape == (0, 2)


# ------------------------------------------------------------------ work limits
@pytest.mark.parametrize("kw, name", [({"rotate_step": 1e-2}, "rotate_step"), ({"max_tilt": 1e4}, "max_tilt"),
                                      ({"max_tilt": 8.0, "rotate_step": 5.0}, "views")])
def test_absurd_view_simulation_refused_up_front(kw, name):
    with pytest.raises(InputError, match=name):
        fitmatch.detect_affine(np.zeros((64, 64), np.uint8), **kw)
    if "max_tilt" in kw and "rotate_step" not in kw:
        with pytest.raises(InputError, match=name):   # before detecting anything
            fitmatch.view_proposals("/nonexistent.png", "/nonexistent.png", **kw)


def test_pearl_cost_matrix_limit():
    src, dst, _ = homography_data(40, 0.3, 1.0, 0)
    with pytest.raises(InputError, match="n_proposals"):
        fitmatch.pearl(src, dst, n_proposals=10 ** 9)


# ------------------------------------------------------------------ Features
def test_features_from_lists_and_bad_descriptors():
    f = Features([[0.0, 0.0], [5.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]], (10, 10))
    assert f.xy.dtype == np.float64 and f.descriptors.dtype == np.float32 and f.image_shape == (10, 10)
    assert match_ratio(f, f).tolist() == [[0, 0], [1, 1]]
    with pytest.raises(InputError, match="descriptors"):
        Features(np.zeros((3, 2)), np.ones(3))
    with pytest.raises(InputError, match="same length"):
        Features(np.zeros((3, 2)), np.ones((2, 4)))
    with pytest.raises(InputError, match="xy"):
        Features(np.zeros((3, 3)), np.ones((3, 4)))
    with pytest.raises(InputError, match="f2"):
        match_ratio(f, "x")


# ------------------------------------------------------------------ undetermined points
def test_triangulation_from_one_camera_centre_is_refused():
    P0 = np.c_[np.eye(3), [0.0, 0.0, 5.0]]
    P1 = np.c_[np.eye(3), [-1.0, 0.0, 5.0]]
    with pytest.raises(InputError, match="one camera centre"):
        fitmatch.Triangulation([[0, 0.1, 0.1], [0, 0.1, 0.1], [0, 0.12, 0.1]], np.stack([P0, P1]), 1e-3)
    # two cameras at the same centre (a rotation about it): still one ray bundle
    R = cv2.Rodrigues(np.array([0.0, 0.2, 0.0]))[0]
    P2 = R @ P0
    with pytest.raises(InputError, match="one camera centre"):
        fitmatch.Triangulation([[0, 0.1, 0.1], [1, 0.1, 0.1]], np.stack([P0, P2]), 1e-3)
    fitmatch.Triangulation([[0, 0.1, 0.1], [1, 0.1, 0.1]], np.stack([P0, P1]), 1e-3)


def test_sfm_point_from_one_camera_is_refused():
    from fitmatch.datasets.sfm import synthetic_scene

    scene, _ = synthetic_scene(3, 10, seed=0)
    obs = scene.obs.copy()
    rows = np.flatnonzero(obs[:, 0] == 0)
    obs[rows, 1] = obs[rows[0], 1]
    with pytest.raises(InputError, match="point 0 is observed by camera"):
        fitmatch.KnownRotationSfM(obs, scene.K, scene.R, 1.0)
    with pytest.raises(InputError, match="gauge"):
        fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0, gauge="a")


# ------------------------------------------------------------------ kslack arguments
@pytest.mark.parametrize("kw, name", [
    ({"threads": -2}, "threads"), ({"threads": 1.5}, "threads"), ({"solver_options": {"bogus": 1}}, "bogus"),
    ({"solver_options": {"time_limit": "x"}}, "time_limit"), ({"solver_options": 5}, "solver_options"),
    ({"tol": -1.0}, "tol"), ({"tol": float("nan")}, "tol"), ({"seed": 1.5}, "seed"), ({"seed": None}, "seed"),
    ({"seed": -1}, "seed"), ({"seed": "a"}, "seed"), ({"progress": 5}, "progress"), ({"max_rounds": 0}, "max_rounds"),
    ({"warm": "no"}, "warm"), ({"backend": "x"}, "backend"), ({"tie_rtol": 1.0}, "tie_rtol"),
])
def test_kslack_arguments(kw, name):
    x, y, _ = line_data(20, 0.2, 0.05, 0)
    with pytest.raises(InputError, match=name):
        fitmatch.kslack(fitmatch.LineFit(x, y, 0.05), **kw)


def test_complex_and_text_arrays_refused():
    x, y, _ = line_data(20, 0.2, 0.05, 0)
    with pytest.raises(InputError, match="x must be numeric"):
        fitmatch.LineFit(x + 0j, y, 0.05)
    with pytest.raises(InputError, match="y must be numeric"):
        fitmatch.LineFit(x, y.astype(str), 0.05)
    src, dst, _ = homography_data(20, 0.2, 1.0, 0)
    with pytest.raises(InputError, match="src"):
        fitmatch.find_homography(src.astype(complex), dst)


def test_messages_name_the_callers_arguments():
    src, dst, _ = homography_data(40, 0.3, 1.0, 0)
    for kw, name in [({"prefilter_method": "zz"}, "prefilter_method"), ({"prefilter_factor": -1}, "prefilter_factor"),
                     ({"restore_rounds": 0}, "restore_rounds"), ({"seed": None}, "seed")]:
        with pytest.raises(InputError, match=name):
            fitmatch.find_homography(src, dst, **kw)
    with pytest.raises(InputError, match="src/dst"):
        fitmatch.Homography(src[:3], dst[:3], 1.0)
    with pytest.raises(InputError, match="x/y"):
        fitmatch.LineFit(np.ones((1, 2)), np.ones(1), 1.0)
    f1, f2, _, _ = synthetic_pair(n=30, seed=0)
    with pytest.raises(InputError, match="pearl_kwargs"):
        fitmatch.efm(f1, f2, pearl_kwargs={"bogus": 1})
    with pytest.raises(InputError, match="seed"):
        fitmatch.efm(f1, f2, seed=1.5)


def test_numpy_scalars_accepted():
    img1, img2, _ = textured_plane_pair(seed=0, shape=(96, 128))
    vp = fitmatch.view_proposals(img1, img2, sbr=np.float32(0.8), max_tilt=np.float64(1.0), max_models=np.int64(1))
    assert len(vp.models) <= 1


# ------------------------------------------------------------------ coordinates far from the origin
def test_far_coordinates_fit():
    x, y, out = line_data(40, 0.2, 0.05, 1)
    ref = fitmatch.kslack(fitmatch.LineFit(x, y, 0.05), k=0.1)
    far = fitmatch.kslack(fitmatch.LineFit(x + 1e8, y + 1e8, 0.05), k=0.1)
    assert np.array_equal(ref.inliers, far.inliers) and not far.inliers[out].any()
    assert np.abs(far.model[0] * (x + 1e8) + far.model[1] - (y + 1e8))[far.inliers].max() <= 0.05 * (1 + 1e-4)
    src, dst, out = homography_data(80, 0.3, 1.0, 2, noise=0.3)
    for offset, scale in [(1e8, 1.0), (1e6, 1e3)]:   # the cases: 1e8 offset; ~1e6 px, eps proportional
        r = fitmatch.kslack(fitmatch.Homography(scale * src + offset, scale * dst + offset, scale), k=0.1)
        assert not r.inliers[out].any()
        H, mask, info = fitmatch.find_homography(scale * src + offset, scale * dst + offset, 2.0 * scale)
        assert mask[~out].mean() > 0.9 and not mask[out].any()
