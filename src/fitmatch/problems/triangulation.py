"""L-infinity triangulation with fully known cameras as linear rows (one datum per observation).

With a camera ``P`` (3x4, pixels, scaled so that ``|P[2, :3]| = 1`` and points in front have
``P[2] . [X; 1] > 0``) the bound ``max(|dx|, |dy|) <= eps`` on an observation ``(x, y)`` is::

    +-(p_1 - x p_3) . [X; 1] - eps p_3 . [X; 1] <= s,    +-(p_2 - y p_3) . [X; 1] - eps p_3 . [X; 1] <= s

and the depth range ``d1 <= p_3 . [X; 1] <= d2`` gives two more rows on the same slack, exactly
as in :mod:`fitmatch.problems.sfm` with the translations known. Several points can be
triangulated at once (the LP is then block diagonal); each point needs >= 2 observations from
cameras at >= 2 different centres (else ``InputError``: the point is not determined). The LP's
unknowns are the points relative to the mean camera centre (added back by ``model_from_vector``),
so a scene far from the origin fits as well as a centred one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fitmatch.errors import InputError
from fitmatch.problems.base import ConeRows, LinearResidualProblem, ResidualRows, check_norm, reprojection_error
from fitmatch.problems.sfm import DEPTH_RTOL, MAX_POINTS, first_camera
from fitmatch.results import Result
from fitmatch.validation import as_float_array, check_work, positive_float

__all__ = ["Triangulation", "TriangulationModel", "undetermined_points"]


def _one_centre_points(point, camera, cameras, n_points):
    """(points seen from one camera centre only, camera centres (NaN at infinity), finite mask)."""
    cameras = np.asarray(cameras, dtype=np.float64)
    M3 = cameras[:, :, :3]
    finite = np.abs(np.linalg.det(M3)) > 1e-12 * np.abs(M3).max(axis=(1, 2)) ** 3
    C = np.full((len(cameras), 3), np.nan)
    if finite.any():
        C[finite] = -np.linalg.solve(M3[finite], cameras[finite, :, 3:4])[:, :, 0]
    first = first_camera(point, camera, n_points)
    Ci, Cf = C[camera], C[first[point]]
    tol = 1e-9 * (1.0 + np.maximum(np.abs(Ci).max(axis=1), np.abs(Cf).max(axis=1)))
    with np.errstate(invalid="ignore"):
        same = (camera == first[point]) | (np.abs(Ci - Cf).max(axis=1) <= tol)
    moved = np.bincount(point, weights=~same, minlength=n_points)
    seen = np.bincount(point, minlength=n_points) > 0
    return np.nonzero(seen & (moved == 0))[0], C, finite


def undetermined_points(point, camera, cameras) -> np.ndarray:
    """Ids of the points whose observations all come from one camera centre (one camera, or
    cameras at the same place): their depth along the ray is not determined, and
    :class:`Triangulation` refuses them.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.stack([np.c_[np.eye(3), [0., 0., 5.]], np.c_[np.eye(3), [-1., 0., 5.]]])
    >>> undetermined_points(np.array([0, 0, 1, 1]), np.array([0, 0, 0, 1]), P).tolist()
    [0]
    """
    point = np.asarray(point, dtype=np.int64)
    n = int(point.max()) + 1 if len(point) else 0
    return _one_centre_points(point, np.asarray(camera, dtype=np.int64), cameras, n)[0]


@dataclass(frozen=True)
class TriangulationModel(Result):
    """Triangulated point(s).

    Attributes
    ----------
    points : ndarray (P, 3)
        One row per point (P = 1 for a single-point problem); NaN for points without data.
    errors : ndarray (M,)
        Reprojection error (px) of every observation in the problem's norm
        (``max(|dx|, |dy|)`` or Euclidean).
    depths : ndarray (M,)
    """

    points: np.ndarray
    errors: np.ndarray
    depths: np.ndarray

    @property
    def point(self) -> np.ndarray:
        """The (3,) point of a single-point problem."""
        return self.points[0]


class Triangulation(LinearResidualProblem):
    """Triangulate from pixel observations in known cameras.

    Parameters
    ----------
    obs : array (m, 3) or (M, 4)
        ``(camera, x, y)`` rows of one point, or ``(point, camera, x, y)`` rows of several.
    cameras : array (C, 3, 4)
        Pixel cameras ``K [R | t]``; each is rescaled to ``|P[2, :3]| = 1`` (its sign is kept:
        points in front must have ``P[2] . [X; 1] > 0``).
    eps : float
        Tolerance on the reprojection error in pixels (``max(|dx|, |dy|)``; Euclidean with
        ``norm="l2"``).
    depth : (float, float)
        Depth range ``0 <= d1 < d2`` (``d2`` may be inf: then no upper row).
    norm : {"linf", "l2"}
        "linf" (default): four linear rows per observation. "l2": one second-order cone
        ``||(p_1 - x p_3, p_2 - y p_3) . [X; 1]|| <= eps p_3 . [X; 1] + s`` per observation
        (:meth:`cone_rows`; :meth:`rows` then holds only the depth rows).

    Examples
    --------
    >>> import numpy as np
    >>> P0 = np.c_[np.eye(3), [0., 0., 5.]]; P1 = np.c_[np.eye(3), [-1., 0., 5.]]
    >>> X = np.array([0.2, 0.1, 1.0])
    >>> uv = [(P @ np.r_[X, 1])[:2] / (P @ np.r_[X, 1])[2] for P in (P0, P1)]
    >>> prob = Triangulation([[0, *uv[0]], [1, *uv[1]]], np.stack([P0, P1]), eps=1e-3)
    >>> prob.n_data, prob.n_vars, prob.rows().A.shape
    (2, 3, (12, 3))
    >>> bool(np.all(prob.residuals(prob.model_from_vector(prob.vector_from_points(X))) < 1e-12))
    True
    """

    def __init__(self, obs, cameras, eps, depth=(0.1, 100.0), norm: str = "linf"):
        self.norm = check_norm(norm)
        P = as_float_array(cameras, "cameras", ndim=3)
        if P.shape[1:] != (3, 4) or P.shape[0] == 0:
            raise InputError(f"cameras must have shape (C, 3, 4) with C >= 1, got {P.shape}")
        n3 = np.linalg.norm(P[:, 2, :3], axis=1)
        if np.any(n3 == 0):
            raise InputError(f"cameras[{int(np.argmin(n3))}] has a zero third row (camera at infinity)")
        self.cameras = P / n3[:, None, None]
        o = as_float_array(obs, "obs", ndim=2)
        if o.shape[1] == 3:
            self.single = True
            o = np.column_stack([np.zeros(len(o)), o])
        elif o.shape[1] == 4:
            self.single = False
        else:
            raise InputError(f"obs must have shape (m, 3) or (M, 4), got {o.shape}")
        if len(o) < 2:
            raise InputError(f"obs must hold at least 2 observations, got {len(o)}")
        idx = o[:, :2]
        bad = np.nonzero(np.any((idx != np.round(idx)) | (idx < 0), axis=1))[0]
        if len(bad):
            raise InputError(f"obs[{bad[0]}] has a non-integer or negative index {idx[bad[0]].tolist()}")
        check_work(float(o[:, 0].max()) + 1, MAX_POINTS, "the number of points (largest point index + 1 in obs)",
                   "number the points 0..P-1")
        self.point = o[:, 0].astype(np.int64)
        self.camera = o[:, 1].astype(np.int64)
        bad = np.nonzero(self.camera >= len(P))[0]
        if len(bad):
            raise InputError(f"obs[{bad[0]}] names camera {self.camera[bad[0]]} but there are only {len(P)} cameras")
        self.obs = o
        self.n_points = int(self.point.max()) + 1
        counts = np.bincount(self.point, minlength=self.n_points)
        if np.any((counts > 0) & (counts < 2)):
            i = int(np.nonzero((counts > 0) & (counts < 2))[0][0])
            raise InputError(f"point {i} has only 1 observation; triangulation needs >= 2")
        self._observed = counts > 0
        # a point seen only from one camera centre (one camera, or cameras at the same place) lies
        # anywhere on a ray: not determined
        bad, C, finite = _one_centre_points(self.point, self.camera, self.cameras, self.n_points)
        if len(bad):
            raise InputError(f"point {int(bad[0])} is observed from one camera centre only (camera "
                             f"{int(first_camera(self.point, self.camera, self.n_points)[bad[0]])}): its depth "
                             "along the ray is not determined; obs needs observations from >= 2 cameras at "
                             "different centres")
        # the LP works in a world frame translated to the mean finite camera centre, so a scene far
        # from the origin fits as well as a centred one
        c = np.zeros(3)
        if finite.any():
            c = np.array([math.fsum(C[finite, j]) / int(finite.sum()) for j in range(3)])
        self._origin = c
        self._cameras_lp = self.cameras.copy()
        self._cameras_lp[:, :, 3] += self.cameras[:, :, :3] @ c
        self.eps = positive_float(eps, "eps")
        try:
            d1, d2 = (float(v) for v in depth)
        except (TypeError, ValueError) as exc:
            raise InputError(f"depth must be a pair (d1, d2), got {depth!r}") from exc
        if not (np.isfinite(d1) and d1 >= 0 and d2 > d1):
            raise InputError(f"depth must satisfy 0 <= d1 < d2, got {depth!r}")
        self.depth = (d1, d2)
        self.point_col = np.full(self.n_points, -1, np.int64)
        self.point_col[self._observed] = 3 * np.arange(int(self._observed.sum()))
        self.n_vars = 3 * int(self._observed.sum())
        self.n_data = len(o)
        self._rows = None

    def rows(self) -> ResidualRows:
        if self._rows is None:
            self._rows = self._build()
        return self._rows

    def _build(self) -> ResidualRows:
        M = self.n_data
        Pc = self._cameras_lp[self.camera]
        x, y = self.obs[:, 2], self.obs[:, 3]
        p3 = Pc[:, 2]
        gx = Pc[:, 0] - x[:, None] * p3     # (M, 4): coefficients on [X; 1]
        gy = Pc[:, 1] - y[:, None] * p3
        e = self.eps
        d1, d2 = self.depth
        if self.norm == "l2":
            blocks, consts = [-p3], [-d1]
        else:
            blocks = [gx - e * p3, -gx - e * p3, gy - e * p3, -gy - e * p3, -p3]
            consts = [0.0, 0.0, 0.0, 0.0, -d1]
        if np.isfinite(d2):
            blocks.append(p3)
            consts.append(d2)
        G = np.stack(blocks, axis=1)                     # (M, r, 4)
        r = G.shape[1]
        b = (np.asarray(consts)[None, :] - G[:, :, 3]).ravel()
        rows_ = np.repeat(np.arange(M * r), 3)
        cols_ = (self.point_col[self.point][:, None, None] + np.arange(3)[None, None, :])
        cols_ = np.broadcast_to(cols_, (M, r, 3)).ravel()
        A = sp.csr_matrix((G[:, :, :3].ravel(), (rows_, cols_)), shape=(M * r, self.n_vars))
        return ResidualRows(A=A, b=b, owner=np.repeat(np.arange(M, dtype=np.int64), r))

    def cone_rows(self) -> ConeRows | None:
        """``norm="l2"``: one cone per observation (see the class docstring); None for "linf"."""
        if self.norm != "l2":
            return None
        M = self.n_data
        Pc = self._cameras_lp[self.camera]     # the LP frame, as the rows
        p3 = Pc[:, 2]
        G = np.stack([Pc[:, 0] - self.obs[:, 2:3] * p3, Pc[:, 1] - self.obs[:, 3:4] * p3], axis=1)   # (M, 2, 4)
        cols = self.point_col[self.point][:, None] + np.arange(3)                                      # (M, 3)
        F = sp.csr_matrix((G[:, :, :3].ravel(), (np.repeat(np.arange(2 * M), 3), np.repeat(cols, 2, axis=0).ravel())),
                          shape=(2 * M, self.n_vars))
        h = sp.csr_matrix(((self.eps * p3[:, :3]).ravel(), (np.repeat(np.arange(M), 3), cols.ravel())),
                          shape=(M, self.n_vars))
        return ConeRows(F=F, g=G[:, :, 3].ravel(), start=2 * np.arange(M + 1, dtype=np.int64), h=h,
                        k=self.eps * p3[:, 3], owner=np.arange(M, dtype=np.int64), power=1)

    def model_from_vector(self, w) -> TriangulationModel:
        w = np.asarray(w, dtype=np.float64)
        if w.shape != (self.n_vars,):
            raise InputError(f"w must have shape ({self.n_vars},), got {w.shape}")
        X = np.full((self.n_points, 3), np.nan)
        obs_pts = np.nonzero(self._observed)[0]
        X[obs_pts] = w[self.point_col[obs_pts][:, None] + np.arange(3)] + self._origin
        err, dep = self.reprojection(X)
        return TriangulationModel(points=X, errors=err, depths=dep)

    def vector_from_points(self, points) -> np.ndarray:
        """The LP vector ``w`` of world points (P, 3) (or (3,) for one point): the inverse of
        :meth:`model_from_vector` (points relative to the mean camera centre)."""
        X = as_float_array(points, "points", ndim=(1, 2)).reshape(-1, 3)
        if len(X) != self.n_points:
            raise InputError(f"points must hold {self.n_points} points, got {len(X)}")
        return (X[self._observed] - self._origin).ravel()

    def reprojection(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-observation reprojection error (the problem's norm) and depth for points (P, 3)."""
        Xh = np.c_[points, np.ones(len(points))][self.point]
        h = np.einsum("mij,mj->mi", self.cameras[self.camera], Xh)
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = h[:, :2] / h[:, 2:3]
        return reprojection_error(uv - self.obs[:, 2:4], self.norm), h[:, 2]

    def residuals(self, model: TriangulationModel) -> np.ndarray:
        d1, d2 = self.depth
        tol = DEPTH_RTOL * (d2 if np.isfinite(d2) else max(1.0, d1))
        ok = (model.depths >= d1 - tol) & (model.depths <= d2 + tol) & (model.depths > 0)
        return np.where(ok, model.errors, np.inf)

    def dependent_removals(self, alive: np.ndarray) -> np.ndarray:
        """The last alive observation of every point left with exactly one."""
        alive = np.asarray(alive, bool)
        counts = np.bincount(self.point[alive], minlength=self.n_points)
        return np.nonzero(alive & (counts == 1)[self.point])[0].astype(np.int64)
