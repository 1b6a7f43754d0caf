"""VGG Merton College I as a multi-plane two-view scene with geometric plane ground truth.

VGG ships the three cameras (``2D/00N.P``), the reconstructed 3-D points (``3D/p3d``) and their
corner observations (``2D/nview-corners``), but no plane labels. :func:`merton_planes` recovers
the dominant planes from the 3-D points (sequential RANSAC + least squares,
:func:`fitmatch.geometry.planes.fit_planes`), keeps each plane's largest spatially connected
group of points (single linkage in 3-D, radius ``link_factor`` x the median nearest-neighbour
distance of the plane's points: drops coplanar points of other structures, e.g. the tower behind
the right facade), and returns for each plane the exact homography it induces between the two
images (:func:`fitmatch.geometry.planes.plane_homography`) and its region in each image: the
convex hull of the projections of its points and of the endpoints of VGG's 3-D line segments
(``3D/l3d``) lying on it (both endpoints within ``plane_threshold``), grown by ``margin`` px. These replace the paper's
manually segmented regions and RANSAC start of section 4.

Planes are returned in the order found (most supporting points first). With the defaults the
first two are the two facades (the paper's two models, its Fig. 2), the next two the roofs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, cKDTree

from fitmatch.datasets import require
from fitmatch.errors import InputError
from fitmatch.geometry.planes import fit_plane_lsq, fit_planes, plane_distance, plane_homography
from fitmatch.validation import as_points, positive_float, positive_int

__all__ = ["MertonPlanes", "merton_planes", "convex_region_mask", "merton_views"]

IMAGE_SIZE = (1024, 768)  # width, height


def convex_region_mask(polygon: np.ndarray, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Points within ``margin`` px of a convex polygon (inside, or at distance <= margin).

    Exact: the Minkowski sum of the polygon with a disc of radius ``margin``.

    Parameters
    ----------
    polygon : ndarray (m, 2)
        Vertices of a convex polygon in order (either orientation), m >= 3.
    points : ndarray (n, 2)
    margin : float, default 0

    Returns
    -------
    ndarray (n,) bool

    Examples
    --------
    >>> import numpy as np
    >>> sq = np.array([[0., 0.], [10., 0.], [10., 10.], [0., 10.]])
    >>> convex_region_mask(sq, np.array([[5., 5.], [12., 5.], [13., 13.], [-1., 5.]]), margin=2.5).tolist()
    [True, True, False, True]
    """
    poly = as_points(polygon, "polygon")
    pts = as_points(points, "points")
    margin = positive_float(margin, "margin", allow_zero=True)
    if len(poly) < 3:
        raise InputError(f"polygon must have >= 3 vertices, got {len(poly)}")
    a, b = poly, np.roll(poly, -1, axis=0)
    e = b - a
    cross = e[None, :, 0] * (pts[:, None, 1] - a[None, :, 1]) - e[None, :, 1] * (pts[:, None, 0] - a[None, :, 0])
    area2 = np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1])
    inside = np.all(cross * np.sign(area2) >= 0, axis=1)
    if margin == 0:
        return inside
    L2 = np.maximum(np.einsum("ij,ij->i", e, e), 1e-300)
    t = np.clip(((pts[:, None, :] - a[None]) * e[None]).sum(-1) / L2, 0.0, 1.0)
    closest = a[None] + t[..., None] * e[None]
    dist = np.sqrt(((pts[:, None, :] - closest) ** 2).sum(-1)).min(axis=1)
    return inside | (dist <= margin)


@dataclass(frozen=True)
class MertonPlanes:
    """Two views of Merton College I with the scene's dominant planes.

    Attributes
    ----------
    name : str
        e.g. ``"merton1_001-002"``.
    image_a, image_b : Path
    P_a, P_b : ndarray (3, 4)
        VGG's cameras of the two views (pixels ~ P [X; 1]).
    points : ndarray (N, 3)
        All 3-D points of ``3D/p3d`` (717).
    planes : list of ndarray (4,)
        ``(n, d)`` per plane, unit normal, least squares on ``plane_points``.
    plane_points : list of ndarray (k,) int
        Indices into ``points`` of each plane's points (RANSAC inliers of the plane, largest
        connected group).
    lines : ndarray (L, 6)
        VGG's 3-D line segments ``x0 y0 z0 x1 y1 z1`` (``3D/l3d``).
    plane_lines : list of ndarray (j,) int
        Indices into ``lines`` of the segments on each plane (both endpoints within
        ``plane_threshold`` and within the linking radius of the plane's points).
    homographies : list of ndarray (3, 3)
        Plane-induced homography image A -> image B (OpenCV convention), signed so that
        ``(H @ [x, y, 1])[2] > 0`` for plane points in front of both cameras, ``|H[2, 2]| = 1``.
    regions_a, regions_b : list of ndarray (m, 2)
        Convex-hull polygon (no margin) of the plane's point projections in each image.
    margin : float
        Px added around each polygon by :meth:`region_masks`.
    correspondences : ndarray (M, 4)
        VGG corner pairs ``xA yA xB yB`` of every 3-D point seen in both views.
    correspondence_points : ndarray (M,) int
        The 3-D point (index into ``points``) of each correspondence.
    """

    name: str
    image_a: Path
    image_b: Path
    P_a: np.ndarray
    P_b: np.ndarray
    points: np.ndarray
    planes: list
    plane_points: list
    lines: np.ndarray
    plane_lines: list
    homographies: list
    regions_a: list
    regions_b: list
    margin: float
    correspondences: np.ndarray
    correspondence_points: np.ndarray

    def project(self, view: str, X: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) of 3-D points in view ``"a"`` or ``"b"``."""
        P = {"a": self.P_a, "b": self.P_b}.get(view)
        if P is None:
            raise InputError(f"view must be 'a' or 'b', got {view!r}")
        x = np.c_[np.asarray(X, np.float64), np.ones(len(X))] @ P.T
        return x[:, :2] / x[:, 2:]

    def region_masks(self, xy_a: np.ndarray, xy_b: np.ndarray, margin: float | None = None) -> list:
        """Per plane ``(mask_a, mask_b)``: which of the points ``xy_a`` (image A) and ``xy_b``
        (image B) lie in the plane's region (hull + ``margin``, default ``self.margin``), the
        ``regions`` argument of :func:`fitmatch.evaluation.ground_truth.ground_truth`."""
        m = self.margin if margin is None else margin
        return [(convex_region_mask(ra, xy_a, m), convex_region_mask(rb, xy_b, m))
                for ra, rb in zip(self.regions_a, self.regions_b)]


def merton_views():
    """(P, points, lines, corners, nview) of Merton College I: the 3 cameras, ``p3d``, ``l3d``,
    the corners of each view and the (717, 3) corner index table (-1 = not seen)."""
    d = require("vgg_merton_college") / "merton_college_I"
    P = [np.loadtxt(d / "2D" / f"00{j}.P") for j in (1, 2, 3)]
    X = np.loadtxt(d / "3D" / "p3d")
    L = np.loadtxt(d / "3D" / "l3d")
    corners = [np.loadtxt(d / "2D" / f"00{j}.corners") for j in (1, 2, 3)]
    idx = np.array([[-1 if tok == "*" else int(tok) for tok in line.split()]
                    for line in open(d / "2D" / "nview-corners") if line.strip()])
    return P, X, L, corners, idx


def _largest_group(Y: np.ndarray, link_factor: float):
    """Indices of the largest single-linkage group of Y and the linking radius."""
    if len(Y) < 3:
        return np.arange(len(Y)), np.inf
    tree = cKDTree(Y)
    nn = tree.query(Y, 2)[0][:, 1]
    r = link_factor * float(np.median(nn))
    graph = tree.sparse_distance_matrix(tree, r)
    _, lab = connected_components(graph, directed=False)
    return np.flatnonzero(lab == np.argmax(np.bincount(lab))), r


def _hull(xy: np.ndarray) -> np.ndarray:
    w, h = IMAGE_SIZE
    xy = xy[(xy[:, 0] >= 0) & (xy[:, 0] <= w - 1) & (xy[:, 1] >= 0) & (xy[:, 1] <= h - 1)]
    if len(xy) < 3:
        raise InputError("a plane has fewer than 3 points inside an image: no region")
    return xy[ConvexHull(xy).vertices]


def merton_planes(pair=(1, 2), n_planes: int = 2, plane_threshold: float = 0.05, margin: float = 15.0,
                  link_factor: float = 6.0, seed: int = 0) -> MertonPlanes:
    """Merton College I views ``pair`` with the dominant 3-D planes, their induced homographies
    and image regions.

    Parameters
    ----------
    pair : (int, int), default (1, 2)
        The views (1, 2 or 3): image A = ``00{pair[0]}.jpg``, image B = ``00{pair[1]}.jpg``.
    n_planes : int, default 2
        Planes returned (the two facades; 4 adds the two roofs).
    plane_threshold : float, default 0.05
        Largest distance of a plane's point (units of ``p3d``). Between views 1 and 2 one unit
        off a facade moves a point ≈ 9 px from the facade's homography, so 0.05 ≈ 0.45 px.
    margin : float, default 15
        Px around each region's hull.
    link_factor : float, default 6
        Linking radius of a plane's connected group, x the median nearest-neighbour distance.
    seed : int, default 0
        Seeds the RANSAC of the plane fit.

    Returns
    -------
    MertonPlanes

    Examples
    --------
    >>> from fitmatch.datasets.merton import merton_planes
    >>> s = merton_planes((1, 2))                                   # doctest: +SKIP
    >>> [len(p) for p in s.plane_points]                            # doctest: +SKIP
    [174, 128]
    """
    if (not isinstance(pair, (tuple, list)) or len(pair) != 2 or any(v not in (1, 2, 3) for v in pair)
            or pair[0] == pair[1]):
        raise InputError(f"pair must be two different views of (1, 2, 3), got {pair!r}")
    n_planes = positive_int(n_planes, "n_planes")
    positive_float(plane_threshold, "plane_threshold")
    margin = positive_float(margin, "margin", allow_zero=True)
    link_factor = positive_float(link_factor, "link_factor")
    d = require("vgg_merton_college") / "merton_college_I"
    P, X, L, corners, idx = merton_views()
    a, b = pair[0] - 1, pair[1] - 1
    fits = fit_planes(X, n_planes, plane_threshold, seed=seed)
    if len(fits) < n_planes:
        raise InputError(f"only {len(fits)} planes found, n_planes={n_planes}")
    planes, members, on_lines, Hs, ra, rb = [], [], [], [], [], []

    def proj(Pm, Y):
        x = np.c_[Y, np.ones(len(Y))] @ Pm.T
        return x[:, :2] / x[:, 2:]

    for f in fits:
        grp, radius = _largest_group(X[f.inliers], link_factor)
        keep = f.inliers[grp]
        plane = fit_plane_lsq(X[keep])
        ends = L.reshape(-1, 3)
        near = cKDTree(X[keep]).query(ends)[0].reshape(-1, 2) <= radius
        on = np.abs(plane_distance(plane, ends)).reshape(-1, 2) <= plane_threshold
        seg = np.flatnonzero(np.all(on & near, axis=1))
        pts = np.r_[X[keep], L[seg, :3], L[seg, 3:]]
        planes.append(plane)
        members.append(keep)
        on_lines.append(seg)
        Hs.append(plane_homography(P[a], P[b], plane))
        ra.append(_hull(proj(P[a], pts)))
        rb.append(_hull(proj(P[b], pts)))
    both = np.flatnonzero((idx[:, a] >= 0) & (idx[:, b] >= 0))
    corr = np.c_[corners[a][idx[both, a]], corners[b][idx[both, b]]]
    return MertonPlanes(name=f"merton1_00{pair[0]}-00{pair[1]}", image_a=d / f"00{pair[0]}.jpg",
                        image_b=d / f"00{pair[1]}.jpg", P_a=P[a], P_b=P[b], points=X, planes=planes,
                        plane_points=members, lines=L, plane_lines=on_lines, homographies=Hs,
                        regions_a=ra, regions_b=rb, margin=margin,
                        correspondences=corr, correspondence_points=both)
