"""Plane fitting, plane-induced homographies (synthetic), and the Merton College I planes (real data)."""

import numpy as np
import pytest

from fitmatch.errors import InputError
from fitmatch.geometry.homography import apply_homography, dlt_homography, transfer_error
from fitmatch.geometry.planes import (camera_center, fit_plane_lsq, fit_planes, plane_distance,
                                      plane_homography)


def _rot(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _camera(rng, center, look_at, f=900.0):
    z = look_at - center
    z /= np.linalg.norm(z)
    x = np.cross(rng.normal(size=3), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    K = np.array([[f, 0.3, 500.0], [0, f * 1.1, 380.0], [0, 0, 1]])
    return K @ np.c_[R, -R @ center]


def _proj(P, X):
    x = np.c_[X, np.ones(len(X))] @ P.T
    return x[:, :2] / x[:, 2:], x[:, 2]


def _depth(P, X):
    """Hartley & Zisserman eq. 6.15 for finite points (T = 1)."""
    M = P[:, :3]
    w = (np.c_[X, np.ones(len(X))] @ P.T)[:, 2]
    return np.sign(np.linalg.det(M)) * w / np.linalg.norm(M[2])


def test_fit_plane_lsq_matches_svd_of_noise_free_points():
    rng = np.random.default_rng(0)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    basis = np.linalg.svd(n[None])[2][1:]
    X = rng.uniform(-5, 5, (40, 2)) @ basis - 3.0 * n
    pl = fit_plane_lsq(X)
    assert abs(abs(pl[:3] @ n) - 1) < 1e-12
    assert np.max(np.abs(plane_distance(pl, X))) < 1e-10
    assert pl[3] <= 0


def test_fit_planes_recovers_planted_planes_and_original_indices():
    rng = np.random.default_rng(3)
    a = np.c_[rng.uniform(0, 10, (120, 2)), rng.normal(0, 0.01, 120)]                  # z = 0
    b = np.c_[rng.uniform(0, 10, 70), 5 + rng.normal(0, 0.01, 70), rng.uniform(1, 9, 70)]  # y = 5
    out = rng.uniform(0, 10, (40, 3))
    X = np.r_[a, out, b]
    perm = rng.permutation(len(X))
    fits = fit_planes(X[perm], 2, threshold=0.04, seed=1)
    assert len(fits) == 2
    truth = [set(range(120)), set(range(160, 230))]
    for f, t, normal in zip(fits, truth, ([0, 0, 1], [0, 1, 0])):
        got = set(perm[f.inliers].tolist())
        assert len(got & t) >= 0.97 * len(t)
        assert len(got - t) <= 0.05 * len(X)  # random points close to the plane may join
        assert abs(abs(f.plane[:3] @ normal) - 1) < 1e-3
    assert not set(fits[0].inliers) & set(fits[1].inliers)


def test_fit_planes_bad_input():
    with pytest.raises(InputError, match="X"):
        fit_planes(np.zeros((5, 2)), 1, 0.1)
    with pytest.raises(InputError, match="threshold"):
        fit_planes(np.zeros((5, 3)), 1, 0.0)


@pytest.mark.parametrize("seed", range(6))
def test_plane_homography_exact_against_dlt_and_cheirality(seed):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    basis = np.linalg.svd(n[None])[2][1:]
    X = rng.uniform(-4, 4, (30, 2)) @ basis + 2.0 * n            # plane n.X - 2 = 0
    plane = np.r_[n, -2.0]
    c1 = 2.0 * n + 15 * n + rng.normal(0, 2, 3)
    c2 = c1 + rng.normal(0, 3, 3)
    P1, P2 = _camera(rng, c1, 2.0 * n), _camera(rng, c2, 2.0 * n)
    P1 *= rng.choice([-1, 1]) * rng.uniform(0.5, 2)   # the sign and scale of P are irrelevant
    P2 *= rng.choice([-1, 1]) * rng.uniform(0.5, 2)
    x1, _ = _proj(P1, X)
    x2, _ = _proj(P2, X)
    H = plane_homography(P1, P2, plane)
    assert np.max(transfer_error(H, x1, x2)) < 1e-7
    H_dlt = dlt_homography(x1, x2)
    assert np.allclose(H / H[2, 2], H_dlt / H_dlt[2, 2], atol=1e-8 * np.abs(H_dlt).max())
    assert np.allclose(camera_center(P1), c1)
    # cheirality: third coordinate of H x positive iff the point is in front of camera 2
    # (points in front of camera 1; both cameras on the same side here)
    w = (np.c_[x1, np.ones(len(x1))] @ H.T)[:, 2]
    in_front_2 = _depth(P2, X) > 0
    assert np.all(_depth(P1, X) > 0)
    assert np.array_equal(w > 0, in_front_2)
    assert abs(abs(H[2, 2]) - 1) < 1e-12


def test_plane_homography_sign_for_point_behind_camera_2():
    K = np.array([[800.0, 0, 320], [0, 800, 240], [0, 0, 1]])
    P1 = K @ np.c_[np.eye(3), np.zeros(3)]
    # camera 2 at z = 20 looking back at the origin (rotation pi about y)
    R = np.diag([-1.0, 1.0, -1.0])
    P2 = K @ np.c_[R, -R @ np.array([0, 0, 20.0])]
    H = plane_homography(P1, P2, [0, 0, 1, -10])                 # z = 10: in front of both
    Hb = plane_homography(P1, P2, [0, 0, 1, -30])                # z = 30: behind camera 2
    x = np.array([[320.0, 240.0, 1.0]])
    assert (x @ H.T)[0, 2] > 0 and (x @ Hb.T)[0, 2] < 0
    # det < 0: the cameras see the plane z = 10 from opposite sides (orientation reversed)
    assert np.linalg.det(H) < 0


def test_plane_homography_bad_input():
    P = np.c_[np.eye(3), np.zeros(3)]
    with pytest.raises(InputError, match="P1"):
        plane_homography(np.zeros((3, 4)), P, [0, 0, 1, -1])
    with pytest.raises(InputError, match="centre"):
        plane_homography(P, P, [0, 0, 1, 0])
    with pytest.raises(InputError, match="plane"):
        plane_homography(P, P, [0, 0, 1])


def test_convex_region_mask_against_brute_force():
    from fitmatch.datasets.merton import convex_region_mask
    from matplotlib.path import Path as MplPath
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 100, (30, 2))
    poly = pts[ConvexHull(pts).vertices]
    q = rng.uniform(-20, 120, (600, 2))
    m0 = convex_region_mask(poly, q)
    assert np.array_equal(m0, MplPath(poly).contains_points(q))
    m = convex_region_mask(poly[::-1], q, margin=7.0)        # orientation does not matter
    # brute force: distance to a dense sampling of the boundary
    t = np.linspace(0, 1, 300, endpoint=False)
    edges = [a + t[:, None] * (b - a) for a, b in zip(poly, np.roll(poly, -1, axis=0))]
    bd = np.concatenate(edges)
    dist = np.sqrt(((q[:, None] - bd[None]) ** 2).sum(-1)).min(1)
    clear = np.abs(dist - 7.0) > 0.05
    assert np.array_equal(m[clear], (m0 | (dist <= 7.0))[clear])


# ------------------------------------------------------------------ real data: Merton College I

@pytest.fixture(scope="module")
def merton(data_dir):
    from fitmatch.datasets.merton import merton_planes
    return merton_planes((1, 2), n_planes=4)


def test_merton_planes_are_the_facades_and_roofs(merton):
    normals = np.array([p[:3] for p in merton.planes])
    # the two facades are perpendicular, both vertical (the p3d frame's up axis is X)
    assert abs(normals[0] @ normals[1]) < 0.05
    assert abs(normals[0][0]) < 0.05 and abs(normals[1][0]) < 0.05
    # the roofs are tilted (not vertical)
    assert abs(normals[2][0]) > 0.4 and abs(normals[3][0]) > 0.4
    assert [len(p) for p in merton.plane_points[:2]] >= [100, 100]
    for k, idx in enumerate(merton.plane_points):
        assert np.max(np.abs(plane_distance(merton.planes[k], merton.points[idx]))) <= 0.06


def test_merton_plane_h_maps_projected_plane_points(merton):
    for k, H in enumerate(merton.homographies):
        X = merton.points[merton.plane_points[k]]
        e = transfer_error(H, merton.project("a", X), merton.project("b", X))
        assert np.max(e) < 1.0, (k, np.max(e))
        # exactly planar points (the plane points projected onto the plane) map exactly
        n, d = merton.planes[k][:3], merton.planes[k][3]
        Xp = X - plane_distance(merton.planes[k], X)[:, None] * n[None]
        assert np.max(transfer_error(H, merton.project("a", Xp), merton.project("b", Xp))) < 1e-6
        assert np.isfinite(d)


def test_merton_nview_corners_on_a_plane_agree_with_its_h(merton):
    """VGG's measured corners (not reprojections) of the plane's 3-D points."""
    for k, H in enumerate(merton.homographies):
        on = np.isin(merton.correspondence_points, merton.plane_points[k])
        c = merton.correspondences[on]
        assert len(c) >= 20
        e = transfer_error(H, c[:, :2], c[:, 2:])
        assert np.median(e) < 0.5 and np.max(e) < 1.6, (k, np.median(e), np.max(e))
    # corners of the other facade do not agree with a facade's H (the planes are distinct)
    other = np.isin(merton.correspondence_points, merton.plane_points[1])
    c = merton.correspondences[other]
    assert np.median(transfer_error(merton.homographies[0], c[:, :2], c[:, 2:])) > 5.0


def test_merton_plane_lines_map_by_its_h(merton):
    """VGG's 3-D line segments on a plane: their endpoints' projections agree with its H."""
    for k, H in enumerate(merton.homographies[:2]):
        seg = merton.lines[merton.plane_lines[k]]
        assert len(seg) >= 10
        ends = seg.reshape(-1, 3)
        assert np.max(np.abs(plane_distance(merton.planes[k], ends))) <= 0.05
        e = transfer_error(H, merton.project("a", ends), merton.project("b", ends))
        assert np.max(e) < 1.0, (k, np.max(e))


def test_merton_plane_h_cheirality(merton):
    for k, H in enumerate(merton.homographies):
        X = merton.points[merton.plane_points[k]]
        x = np.c_[merton.project("a", X), np.ones(len(X))]
        assert np.all((x @ H.T)[:, 2] > 0)          # in front of both cameras
        assert np.linalg.det(H) > 0                 # both cameras see the same side of the plane
        assert np.all(_depth(merton.P_a, X) > 0) and np.all(_depth(merton.P_b, X) > 0)


def test_merton_regions_contain_their_plane_points(merton):
    for k in range(len(merton.planes)):
        X = merton.points[merton.plane_points[k]]
        masks = merton.region_masks(merton.project("a", X), merton.project("b", X), margin=1e-6)
        xa = merton.project("a", X)
        inside = (xa[:, 0] >= 0) & (xa[:, 0] <= 1023) & (xa[:, 1] >= 0) & (xa[:, 1] <= 767)
        assert np.all(masks[k][0][inside])


def test_merton_bad_pair(data_dir):
    from fitmatch.datasets.merton import merton_planes
    with pytest.raises(InputError, match="pair"):
        merton_planes((1, 1))
    with pytest.raises(InputError, match="pair"):
        merton_planes((1, 4))
