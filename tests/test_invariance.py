"""Invariances a user relies on (hypothesis): permutation of the data, translation and scaling of
the coordinates, swapping the two images, float32 against float64 input.

The K-slack LP is solved on the data in a canonical order (``canonical_data_order``) and every
problem normalises its coordinates, so these hold *exactly* (the same inlier set) for the default
simplex backend, not only up to the LP's optimum.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fitmatch
from fitmatch.datasets.sfm import synthetic_scene
from fitmatch.geometry.homography import apply_homography

from _kslack_helpers import homography_data, line_data

SETTINGS = settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
seeds = st.integers(0, 10_000)


def _inliers(problem, **kw):
    """The inlier mask, or the SolverError's message (the same data must fail the same way)."""
    try:
        return fitmatch.kslack(problem, **kw).inliers
    except fitmatch.SolverError as exc:
        return str(exc)


def _same(a, b, perm=None):
    if isinstance(a, str) or isinstance(b, str):
        return isinstance(a, str) and isinstance(b, str) and a == b
    return np.array_equal(a if perm is None else a[perm], b)


# ------------------------------------------------------------------ permutation, every problem class
def _line_problem(seed, perm=None):
    x, y, _ = line_data(40, 0.3, 0.05, seed)
    p = slice(None) if perm is None else perm
    return fitmatch.LineFit(x[p], y[p], 0.05)


def _homography_problem(seed, perm=None):
    src, dst, _ = homography_data(40, 0.4, 1.0, seed)
    p = slice(None) if perm is None else perm
    return fitmatch.Homography(src[p], dst[p], 1.0)


@SETTINGS
@given(seed=seeds, k=st.sampled_from([1, 0.1, 0.3]), build=st.sampled_from([_line_problem, _homography_problem]))
def test_line_and_homography_permutation(seed, k, build):
    perm = np.random.default_rng(seed + 1).permutation(40)
    assert _same(_inliers(build(seed), k=k), _inliers(build(seed, perm), k=k), perm)


def _sfm_scene(seed):
    scene, _ = synthetic_scene(4, 25, outlier_fraction=0.15, seed=seed)
    return scene


@settings(max_examples=4, deadline=None)
@given(seed=seeds)
def test_sfm_permutation(seed):
    scene = _sfm_scene(seed)
    perm = np.random.default_rng(seed + 1).permutation(len(scene.obs))
    a = _inliers(fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0), k=0.1)
    b = _inliers(fitmatch.KnownRotationSfM(scene.obs[perm], scene.K, scene.R, 1.0), k=0.1)
    assert _same(a, b, perm)


def test_sfm_permutation_with_working_set():
    scene, _ = synthetic_scene(5, 120, outlier_fraction=0.1, seed=3)
    perm = np.random.default_rng(4).permutation(len(scene.obs))
    kw = dict(k=0.05, working_set=True)
    a = _inliers(fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0), **kw)
    b = _inliers(fitmatch.KnownRotationSfM(scene.obs[perm], scene.K, scene.R, 1.0), **kw)
    assert _same(a, b, perm)


@settings(max_examples=4, deadline=None)
@given(seed=seeds)
def test_triangulation_permutation_and_offset(seed):
    scene = _sfm_scene(seed)
    Ps = scene.projection_matrices()
    obs = scene.obs
    perm = np.random.default_rng(seed + 1).permutation(len(obs))
    a = fitmatch.kslack(fitmatch.Triangulation(obs, Ps, 1.0, depth=(0.1, 100.0)), k=0.1)
    b = fitmatch.kslack(fitmatch.Triangulation(obs[perm], Ps, 1.0, depth=(0.1, 100.0)), k=0.1)
    assert np.array_equal(a.inliers[perm], b.inliers)
    # the same scene moved 1e6 away (camera centres C -> C + o: P = [M | p4 - M o])
    o = np.array([1e6, -2e6, 5e5])
    Pm = Ps.copy()
    Pm[:, :, 3] -= Ps[:, :, :3] @ o
    c = fitmatch.kslack(fitmatch.Triangulation(obs, Pm, 1.0, depth=(0.1, 100.0)), k=0.1)
    assert np.array_equal(a.inliers, c.inliers)
    assert c.model.errors[c.inliers].max() <= 1.0 + 1e-6   # (the L-inf point is not unique: no point test)


# ------------------------------------------------------------------ translation and scale
def _grid(a):
    """On the grid of multiples of 2^-10: sums, means over 2^k data and shifts by multiples of
    2^10 are then exact in float64, so a translated copy is the same data, moved."""
    return np.round(np.asarray(a) * 1024.0) / 1024.0


OFFSETS = st.sampled_from([0.0, 1024.0, -2.0 ** 20, 2.0 ** 27])   # 2^27 ~ 1.3e8


@SETTINGS
@given(seed=seeds, offset=OFFSETS, log2s=st.integers(-10, 10))
def test_linefit_translation_and_scale(seed, offset, log2s):
    x, y, _ = line_data(64, 0.3, 0.05, seed)
    x, y = _grid(x), _grid(y)
    s = 2.0 ** log2s
    a = _inliers(fitmatch.LineFit(x, y, 0.05), k=0.1)
    b = _inliers(fitmatch.LineFit(s * x + offset, s * y + offset, 0.05 * s), k=0.1)
    assert _same(a, b)


@SETTINGS
@given(seed=seeds, offset=OFFSETS, log2s=st.integers(-6, 6))
def test_homography_translation_and_scale(seed, offset, log2s):
    src, dst, _ = homography_data(64, 0.4, 1.0, seed)
    src, dst = _grid(src), _grid(dst)
    s = 2.0 ** log2s
    a = _inliers(fitmatch.Homography(src, dst, 1.0), k=0.1)
    b = _inliers(fitmatch.Homography(s * src + offset, s * dst - offset, 1.0 * s), k=0.1)
    assert _same(a, b)


def _first_objective(problem, **kw):
    rounds = []
    res = fitmatch.kslack(problem, progress=lambda rec, alive: rounds.append(rec.objective), **kw)
    return res, rounds[0]


@settings(max_examples=6, deadline=None)
@given(seed=seeds, scale=st.floats(1e-3, 1e4), rel_offset=st.floats(-1e5, 1e5))
def test_homography_any_similarity_agrees_up_to_the_input_rounding(seed, scale, rel_offset):
    """Any scale and translation (not exactly representable): ``x * scale + offset`` rounds every
    coordinate by up to 2^-53 |x * scale + offset|, at most ~1.2e-11 of the data's spread here
    (|offset| <= 1e5 scale, spread 640 scale); after Hartley's normalisation the LP's rows move by
    that order, and so does its optimum (continuous in the rows; in normalised units, which scale
    with the data): measured over 24 draws at most 5.1e-14 relative, so 1e-9 leaves a wide margin.
    The simplex may end at another optimal vertex of a degenerate LP, so the inlier sets may
    differ on data at the bound (measured: identical in all 24 draws); the test asks that the
    planted outliers go and >= 90 % of the labels agree, and kslack checks every model."""
    offset = scale * rel_offset   # up to 1e5 times the spread of the data
    src, dst, out = homography_data(40, 0.3, 1.0, seed, noise=0.3)
    ref, obj_ref = _first_objective(fitmatch.Homography(src, dst, 1.0), k=0.1)
    res, obj = _first_objective(fitmatch.Homography(scale * src + offset, scale * dst + offset, 1.0 * scale), k=0.1)
    assert obj == pytest.approx(obj_ref, rel=1e-9, abs=1e-12)
    assert not res.inliers[out].any() and (res.inliers == ref.inliers).mean() >= 0.9


@settings(max_examples=6, deadline=None)
@given(seed=seeds, scale=st.floats(1e-3, 1e4), rel_offset=st.floats(-1e5, 1e5))
def test_linefit_any_similarity_agrees_up_to_the_input_rounding(seed, scale, rel_offset):
    """LineFit under any scale and translation of x and y: the input rounds by <= 2^-53 of
    |x * scale + offset|, <= ~1e-11 of the spread. LineFit divides y by a power of two near its
    spread (``y_scale``), so the LP's objective is in units of y / y_scale, a unit that changes
    by a factor in [1/2, 2] with a non-power-of-two scale; in y units (objective x y_scale /
    scale) it is continuous in the rows: measured over 24 draws at most 4.4e-12 relative, tested
    to 1e-8. Inlier sets: measured identical in 23 of 24 draws, one datum of 40 differing in the
    last (another optimal vertex). Another optimal vertex of a degenerate LP also changes the
    later rounds: seed 217 at scale 9 keeps 19 of 40 against 24 (agreement 0.825, the first
    objectives equal to 1e-15), both without any planted outlier. So the test asks that the planted
    outliers the reference removes are removed here too, >= 75 % label agreement, and a valid fit."""
    offset = scale * rel_offset
    x, y, out = line_data(40, 0.3, 0.05, seed)
    pa, pb = fitmatch.LineFit(x, y, 0.05), fitmatch.LineFit(scale * x + offset, scale * y + offset, 0.05 * scale)
    ra, oa = _first_objective(pa, k=0.1)
    rb, ob = _first_objective(pb, k=0.1)
    assert ob * pb.y_scale / scale == pytest.approx(oa * pa.y_scale, rel=1e-8, abs=1e-12)
    assert not rb.inliers[out & ~ra.inliers].any()
    assert (ra.inliers == rb.inliers).mean() >= 0.75 and rb.max_inlier_residual <= 0.05 * scale * (1 + 1e-4)


def _sfm_grid_scene(seed):
    scene, out = synthetic_scene(4, 25, outlier_fraction=0.15, seed=seed)
    obs, K = scene.obs.copy(), scene.K.copy()
    obs[:, 2:4] = _grid(obs[:, 2:4])
    K[:, :2, 2] = _grid(K[:, :2, 2])
    return obs, K, scene.R, out


def _sfm_moved(obs, K, s, offset):
    """Pixels x -> s x + offset with every K moved alike (focal lengths and skew times s, the
    principal point to s c + offset): the same cameras observing the same scene."""
    obs2, K2 = obs.copy(), K.copy()
    obs2[:, 2:4] = s * obs[:, 2:4] + offset
    K2[:, :2, :] *= s
    K2[:, :2, 2] += offset
    return obs2, K2


@settings(max_examples=4, deadline=None)
@given(seed=seeds, offset=OFFSETS, log2s=st.integers(-6, 6), log2d=st.integers(-8, 8),
       row_scale=st.sampled_from(["focal", "pixel"]))
def test_sfm_translation_and_scale(seed, offset, log2s, log2d, row_scale):
    """KnownRotationSfM: pixels moved exactly (grid data, principal points with them), pixels and
    eps scaled by 2^a, the depth range scaled by 2^b: the same LP bit for bit, the same inliers, and
    the reconstruction scaled by 2^b. ("pixel" weighs pixels against depths, so it keeps only the
    translation and the depth scale.)"""
    obs, K, R, _ = _sfm_grid_scene(seed)
    s = 2.0 ** log2s if row_scale == "focal" else 1.0
    d = 2.0 ** log2d
    a = fitmatch.KnownRotationSfM(obs, K, R, 1.0, (0.1, 100.0), row_scale=row_scale)
    obs2, K2 = _sfm_moved(obs, K, s, offset)
    b = fitmatch.KnownRotationSfM(obs2, K2, R, 1.0 * s, (0.1 * d, 100.0 * d), row_scale=row_scale)
    ra, rb = a.rows(), b.rows()
    assert np.array_equal(ra.A.toarray(), rb.A.toarray()) and np.array_equal(ra.b, rb.b)
    res_a, res_b = fitmatch.kslack(a, k=0.1), fitmatch.kslack(b, k=0.1)
    assert np.array_equal(res_a.inliers, res_b.inliers)
    np.testing.assert_array_equal(res_b.model.points, d * res_a.model.points)
    np.testing.assert_allclose(res_b.model.errors, s * res_a.model.errors, rtol=1e-9, atol=1e-9 * s)


@settings(max_examples=4, deadline=None)
@given(seed=seeds, scale=st.floats(1e-3, 1e4), rel_offset=st.floats(-1e5, 1e5))
def test_sfm_any_similarity_agrees_up_to_the_input_rounding(seed, scale, rel_offset):
    """Any pixel scale s and translation (not exactly representable): ``s x + offset`` rounds
    each coordinate by up to 2^-53 |s x + offset|, here (|offset| <= 6.4e7 s) at most ~7e-9 s px,
    i.e. ~7e-9 eps against LP coefficients of order f / eps ~ 800: a relative change of ~1e-11 in
    the rows. The first LP's optimum is continuous in the rows and moves by that order (measured
    over 24 draws: at most 7.9e-11 relative), so 1e-6 leaves a wide margin. Which optimal vertex
    the simplex ends at can change with the last bits, and with it the data removed and every
    later round: the inlier sets are therefore not compared (seed 1036, s = 17: the first
    objectives agree to 1e-14, the first rounds remove 35 and 39 observations, the runs end with
    16 and 28 inliers). Every run's model must fit its inliers within eps."""
    obs, K, R, out = _sfm_grid_scene(seed)
    offset = scale * rel_offset * 640.0
    a = fitmatch.kslack(fitmatch.KnownRotationSfM(obs, K, R, 1.0), k=0.1)
    obs2, K2 = _sfm_moved(obs, K, scale, offset)
    b = fitmatch.kslack(fitmatch.KnownRotationSfM(obs2, K2, R, 1.0 * scale), k=0.1)
    assert b.rounds[0].objective == pytest.approx(a.rounds[0].objective, rel=1e-6, abs=1e-12)
    assert a.max_inlier_residual <= 1 + 1e-4
    assert b.max_inlier_residual <= scale * (1 + 1e-4)
    assert b.inliers.sum() >= 4 and a.inliers.sum() >= 4


# ------------------------------------------------------------------ swapping the two images
@settings(max_examples=6, deadline=None)
@given(seed=seeds)
def test_swapped_images_give_the_inverse_homography(seed):
    src, dst, out = homography_data(60, 0.3, 1.0, seed, noise=0.2)
    H, mask, _ = fitmatch.find_homography(src, dst, 1.0)
    Hs, mask_s, _ = fitmatch.find_homography(dst, src, 1.0)
    assert np.array_equal(mask[~out], mask_s[~out]) and not mask[out].any() and not mask_s[out].any()
    Hinv = np.linalg.inv(H)
    Hinv /= Hinv[2, 2]
    pts = src[~out]
    # the two estimates map image 2 back to image 1 alike (within the noise)
    assert np.abs(apply_homography(Hs, dst[~out]) - apply_homography(Hinv, dst[~out])).max() < 1.0
    assert np.abs(apply_homography(Hs, apply_homography(H, pts)) - pts).max() < 1.0


# ------------------------------------------------------------------ float32 against float64
@SETTINGS
@given(seed=seeds)
def test_float32_input_is_its_float64_value(seed):
    src, dst, _ = homography_data(40, 0.4, 1.0, seed)
    s32, d32 = src.astype(np.float32), dst.astype(np.float32)
    a = fitmatch.kslack(fitmatch.Homography(s32, d32, np.float32(1.0)), k=0.1)
    b = fitmatch.kslack(fitmatch.Homography(s32.astype(np.float64), d32.astype(np.float64), 1.0), k=0.1)
    assert np.array_equal(a.inliers, b.inliers) and np.array_equal(a.model, b.model)
    x, y, _ = line_data(30, 0.2, 0.05, seed)
    a = fitmatch.kslack(fitmatch.LineFit(x.astype(np.float32), y.astype(np.float32), 0.05), k=0.1)
    b = fitmatch.kslack(fitmatch.LineFit(x.astype(np.float32).astype(float), y.astype(np.float32).astype(float), 0.05),
                        k=0.1)
    assert np.array_equal(a.inliers, b.inliers)


def test_float32_image_detects_like_uint8():
    from fitmatch.datasets.synthetic import textured_plane_pair

    img, _, _ = textured_plane_pair(seed=1, shape=(120, 160))
    ref = fitmatch.detect(img)
    for im in (img.astype(np.float32) / 255, img.astype(np.float64) / 255):
        f = fitmatch.detect(im)
        assert np.array_equal(f.xy, ref.xy) and np.array_equal(f.descriptors, ref.descriptors)


@pytest.mark.parametrize("backend", ["highs-simplex", "clarabel"])
def test_permutation_invariance_per_backend(backend):
    """Documented: the simplex (default below 1500 rows) is exactly order-invariant; so is Clarabel
    (the same LP in the same order)."""
    src, dst, _ = homography_data(50, 0.4, 1.0, 11)
    perm = np.random.default_rng(12).permutation(len(src))
    a = _inliers(fitmatch.Homography(src, dst, 1.0), k=0.1, backend=backend)
    b = _inliers(fitmatch.Homography(src[perm], dst[perm], 1.0), k=0.1, backend=backend)
    assert _same(a, b, perm)


def _two_view(seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform([-1, -1, 4], [1, 1, 6], (60, 3))
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    a = rng.uniform(0.1, 0.3)
    R2 = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def proj(R, t):
        h = (X @ R.T + t) @ K.T
        return h[:, :2] / h[:, 2:]

    src = proj(np.eye(3), np.zeros(3)) + rng.normal(0, 0.2, (60, 2))
    dst = proj(R2, np.array([-1.0, 0.1, 0.2])) + rng.normal(0, 0.2, (60, 2))
    dst[:10] = rng.uniform(0, 640, (10, 2))
    return src, dst


def _unit(F):
    F = np.asarray(F) / np.linalg.norm(F)
    return F * np.sign(F.ravel()[np.argmax(np.abs(F))])


@settings(max_examples=4, deadline=None)
@given(seed=seeds)
def test_swapped_images_give_the_transposed_fundamental_matrix(seed):
    from fitmatch.models.fundamental import eight_point, sampson_distance, seven_point

    src, dst = _two_view(seed)
    F, G = eight_point(src, dst), eight_point(dst, src)
    np.testing.assert_allclose(_unit(G), _unit(F).T, atol=1e-9)
    np.testing.assert_allclose(sampson_distance([F], src, dst), sampson_distance([F.T], dst, src), atol=1e-9)
    A, _ = seven_point(src[10:17][None], dst[10:17][None])     # (solutions, their sample index)
    B, _ = seven_point(dst[10:17][None], src[10:17][None])
    fa = [_unit(M).T for M in np.asarray(A).reshape(-1, 3, 3)]
    fb = [_unit(M) for M in np.asarray(B).reshape(-1, 3, 3)]
    assert len(fa) == len(fb) and all(min(np.abs(a - b).max() for b in fb) < 1e-6 for a in fa)
    # (PEARL's multi-model search on swapped images is not compared: its energies agree to rounding,
    # which can steer the discrete moves to another local optimum)
