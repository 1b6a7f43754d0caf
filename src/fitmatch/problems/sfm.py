"""Structure from motion with known rotations (Yu et al. CVPR'11, Sec. 5.2) as linear rows.

Cameras ``x ~ K_j (R_j X_i + t_j)`` with ``K_j`` and ``R_j`` known; unknowns are every 3-D
point ``X_i`` and every camera translation ``t_j``. One datum is one observation
``(point i, camera j, x, y)``. With ``K`` upper triangular and ``K[2, 2] = 1`` the depth is
``d = r_j3 . X_i + t_j3`` and the pixel error along x is ``(k_1 . (R X + t) - x d) / d``, so the
paper's linearised bound (the constraint after its eq. 17), written in pixels with the full K
(skew included), is the two absolute-value pairs::

    +-[(K R)_1 - x r_3] . X  +-  [k_1 - x e_3] . t  -  eps (r_3 . X + t_3)  <=  s
    +-[(K R)_2 - y r_3] . X  +-  [k_2 - y e_3] . t  -  eps (r_3 . X + t_3)  <=  s

plus the two depth rows of (17), ``d1 - (r_3 . X + t_3) <= s`` and ``(r_3 . X + t_3) - d2 <= s``,
all six sharing the observation's slack ``s``. With ``s = 0`` they say exactly: the reprojection
error ``max(|dx|, |dy|) <= eps`` and ``d1 <= depth <= d2``.

Normalisation: the numerators are formed from the image coordinates centred on each camera's
principal point (``cx - x``, ``cy - y``), every row is divided by ``eps`` (the reprojection rows
carry ``f_ref / f_j`` with ``row_scale="focal"``), and the unknowns are the points and
translations over ``depth_unit = sqrt(d1 d2)``. A slack of 1 is therefore ``eps`` pixels at
depth ``depth_unit`` (with the focal row scale at focal length ``f_ref``). The LP is unchanged,
bit for bit, by (1) a translation of all pixel coordinates and principal points that moves them
exactly (values on a binary grid), (2) a power-of-two scaling of the pixel coordinates, of the
first two rows of every K and of eps (``row_scale="focal"``; "pixel" weighs pixels against
depths, so only (1) and (3) hold for it), and (3) a power-of-two scaling of the depth range,
which scales the reconstruction by the same factor (tests/test_invariance.py). Other such
changes round the input itself and give the same LP up to rounding.

Gauge: the problem is invariant to ``X -> X + c, t_j -> t_j - R_j c``; the translation of the
gauge camera (by default camera 0) is fixed to ``t = 0``. The overall scale is fixed by the
depth range (only the ratio ``d2 / d1`` matters for feasibility).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fitmatch.errors import InputError
from fitmatch.problems.base import ConeRows, LinearResidualProblem, ResidualRows, check_norm, reprojection_error
from fitmatch.results import Result
from fitmatch.validation import as_float_array, check_work, positive_float, positive_int

__all__ = ["KnownRotationSfM", "SfMModel", "to_gauge", "refine", "check_cameras", "check_observations", "DEPTH_RTOL"]

#: relative tolerance on the depth range when classifying a model's observations
#: (an LP solution meets its rows to ~1e-7 absolute): depth in [d1 - tol d2, d2 (1 + tol)].
DEPTH_RTOL = 1e-6


@dataclass(frozen=True)
class SfMModel(Result):
    """A known-rotation reconstruction.

    Attributes
    ----------
    points : ndarray (P, 3)
        3-D points in the caller's point order (NaN for points without observations).
    translations : ndarray (C, 3)
        Camera translations (``x ~ K (R X + t)``); the gauge camera's is 0.
    errors : ndarray (M,)
        Reprojection error in pixels of every observation in the problem's norm
        (``max(|dx|, |dy|)`` for "linf", Euclidean for "l2"; all observations, in the
        caller's order, whether inlier or not).
    depths : ndarray (M,)
        ``(R X + t)[2]`` of every observation.
    """

    points: np.ndarray
    translations: np.ndarray
    errors: np.ndarray
    depths: np.ndarray


def to_gauge(points, translations, R, gauge: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The same scene moved so that camera ``gauge`` has ``t = 0``: ``X + c``, ``t_j - R_j c``
    with ``c = R_g^T t_g`` (projections and depths unchanged).

    Examples
    --------
    >>> import numpy as np
    >>> X, t = to_gauge(np.zeros((1, 3)), np.array([[0., 0., 5.], [1., 0., 5.]]), np.stack([np.eye(3)] * 2))
    >>> X.tolist(), t.tolist()
    ([[0.0, 0.0, 5.0]], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    """
    X = np.array(points, dtype=np.float64)
    T = np.array(translations, dtype=np.float64)
    c = R[gauge].T @ T[gauge]
    return X + c, T - np.einsum("cij,j->ci", np.asarray(R, float), c)


#: Largest number of points (largest point index + 1) an observation array may name: per-point
#: arrays of that length are allocated.
MAX_POINTS = 1e8


def first_camera(point: np.ndarray, camera: np.ndarray, n_points: int) -> np.ndarray:
    """The camera of each point's first observation (-1 for points without any).

    Examples
    --------
    >>> first_camera(np.array([1, 0, 1]), np.array([4, 5, 6]), 3).tolist()
    [5, 4, -1]
    """
    first = np.full(n_points, -1, np.int64)
    first[point[::-1]] = camera[::-1]
    return first


def check_cameras(K, R, *, name_K: str = "K", name_R: str = "R") -> tuple[np.ndarray, np.ndarray]:
    """Validated copies of (C, 3, 3) calibrations (scaled to ``K[2, 2] = 1``) and rotations."""
    K = as_float_array(K, name_K, ndim=3)
    R = as_float_array(R, name_R, ndim=3)
    if K.shape[1:] != (3, 3) or R.shape[1:] != (3, 3):
        raise InputError(f"{name_K} and {name_R} must have shape (C, 3, 3), got {K.shape} and {R.shape}")
    if K.shape[0] != R.shape[0] or K.shape[0] == 0:
        raise InputError(f"{name_K} and {name_R} must hold the same number (>= 1) of cameras, "
                         f"got {K.shape[0]} and {R.shape[0]}")
    for j in range(K.shape[0]):
        if np.any(K[j][np.tril_indices(3, -1)] != 0) or K[j, 2, 2] <= 0:
            raise InputError(f"{name_K}[{j}] must be upper triangular with K[2, 2] > 0, got {K[j].tolist()}")
        K[j] /= K[j, 2, 2]
        if K[j, 0, 0] <= 0 or K[j, 1, 1] <= 0:
            raise InputError(f"{name_K}[{j}] must have positive focal lengths, got {K[j].tolist()}")
        err = np.abs(R[j] @ R[j].T - np.eye(3)).max()
        if err > 1e-6 or np.linalg.det(R[j]) <= 0:
            raise InputError(f"{name_R}[{j}] is not a rotation (|R R^T - I| = {err:.3g}, "
                             f"det = {np.linalg.det(R[j]):.6g}): {R[j].tolist()}")
    return K, R


def check_observations(obs, n_cameras: int, n_points: int | None, name: str = "obs") -> tuple[np.ndarray, int]:
    """Validated copy of (M, 4) observations ``(point, camera, x, y)`` and the number of points."""
    obs = as_float_array(obs, name, shape=(None, 4))
    if obs.shape[0] == 0:
        raise InputError(f"{name} must hold at least one observation, got shape {obs.shape}")
    idx = obs[:, :2]
    bad = np.nonzero(np.any((idx != np.round(idx)) | (idx < 0), axis=1))[0]
    if len(bad):
        raise InputError(f"{name}[{bad[0]}] has point/camera index {obs[bad[0], :2].tolist()}: "
                         "indices must be non-negative integers")
    check_work(float(obs[:, 0].max()) + 1, MAX_POINTS, f"the number of points (largest point index + 1 in {name})",
               "number the points 0..P-1")
    cam = obs[:, 1].astype(np.int64)
    bad = np.nonzero(cam >= n_cameras)[0]
    if len(bad):
        raise InputError(f"{name}[{bad[0]}] names camera {cam[bad[0]]} but there are only {n_cameras} cameras")
    pt = obs[:, 0].astype(np.int64)
    if n_points is None:
        n_points = int(pt.max()) + 1
    else:
        if isinstance(n_points, bool) or int(n_points) != n_points or n_points < 1:
            raise InputError(f"n_points must be a positive integer, got {n_points!r}")
        n_points = int(n_points)
        bad = np.nonzero(pt >= n_points)[0]
        if len(bad):
            raise InputError(f"{name}[{bad[0]}] names point {pt[bad[0]]} but n_points = {n_points}")
    empty = np.nonzero(np.bincount(cam, minlength=n_cameras) == 0)[0]
    if len(empty):
        raise InputError(f"camera {int(empty[0])} has no observations in {name} "
                         f"({len(empty)} empty cameras); pass only cameras that are observed")
    return obs, n_points


class KnownRotationSfM(LinearResidualProblem):
    """Known-rotation SfM: points and translations from pixels, one datum per observation.

    Parameters
    ----------
    obs : array (M, 4)
        Rows ``(point, camera, x, y)``, pixel coordinates; point/camera are 0-based integers.
    K, R : arrays (C, 3, 3)
        Upper-triangular calibrations (any ``K[2, 2] > 0``; scaled to 1) and rotations.
    eps : float
        Tolerance on the reprojection error in pixels (``max(|dx|, |dy|)``, or the Euclidean
        error with ``norm="l2"``).
    depth : (float, float)
        Depth range ``d1 < d2`` of every observed point, eq. (17); ``d1 > 0``.
    norm : {"linf", "l2"}
        "linf" (default, the paper's): four linear rows per observation. "l2": the Euclidean
        error, one second-order cone per observation ``||(n_x, n_y)|| <= eps * depth + s``
        (``n`` the numerators of the linf rows; :meth:`cone_rows`); :meth:`rows` then holds
        only the two depth rows and K-slack solves an SOCP per round (Clarabel).
    n_points : int, optional
        Number of points (default ``max(obs[:, 0]) + 1``); a point without observations gets
        NaN coordinates in the model.
    gauge : int
        Camera whose translation is fixed to 0 (default 0).
    row_scale : {"focal", "pixel"}
        Relative weight of the reprojection and depth rows in the slack that K-slack sums.
        "pixel": reprojection rows in pixels x depth, depth rows in depth units. "focal"
        (default): the depth rows are multiplied by the median focal length ``f_ref`` and the
        reprojection rows of camera j by ``f_ref / f_j`` (``f_j = sqrt(fx fy)``). Since the
        world scale is free, this is the paper's formulation in normalised image coordinates
        (its rows use R, not K R) up to one global factor. Every row is then divided by eps
        and the unknowns by ``depth_unit`` (module docstring): a slack of 1 is eps pixels at
        depth ``depth_unit``, so kslack's default ``tol = 1e-7`` is at most
        ``1e-7 eps sqrt(d2 / d1)`` px at any depth in the range (6.3e-6 px for eps = 2 and
        depths [0.1, 100]). Positive row scales never change what ``s = 0`` means (the pixel
        bound with the full K).

    Raises
    ------
    InputError
        Malformed arrays, NaN/inf, an observation naming a missing camera or point, a
        non-rotation ``R``, a camera without observations, an observed point seen fewer than
        twice, ``eps <= 0`` or a bad depth range.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.datasets.sfm import synthetic_scene
    >>> scene, _ = synthetic_scene(3, 8, noise=0.0, seed=0)
    >>> prob = KnownRotationSfM(scene.obs, scene.K, scene.R, eps=1.0, depth=(1.0, 20.0))
    >>> prob.n_data, prob.n_vars, prob.rows().A.shape
    (21, 30, (126, 30))
    >>> X, t = to_gauge(scene.points, scene.t, scene.R, gauge=0)   # the truth with t_0 = 0
    >>> model = prob.model_from_vector(prob.vector_from(X, t))
    >>> bool(np.all(prob.residuals(model) <= 1e-9))
    True
    """

    def __init__(self, obs, K, R, eps, depth=(0.1, 100.0), *, n_points: int | None = None, gauge: int = 0,
                 row_scale: str = "focal", norm: str = "linf"):
        self.norm = check_norm(norm)
        self.K, self.R = check_cameras(K, R)
        C = self.K.shape[0]
        self.obs, self.n_points = check_observations(obs, C, n_points)
        self.eps = positive_float(eps, "eps")
        try:
            d1, d2 = (float(v) for v in depth)
        except (TypeError, ValueError) as exc:
            raise InputError(f"depth must be a pair (d1, d2), got {depth!r}") from exc
        if not (np.isfinite(d1) and np.isfinite(d2) and 0 < d1 < d2):
            raise InputError(f"depth must satisfy 0 < d1 < d2 < inf, got {depth!r}")
        self.depth = (d1, d2)
        #: the LP's unit of the unknowns (points and translations are ``depth_unit * w``)
        self.depth_unit = math.sqrt(d1 * d2) if math.isfinite(d1 * d2) else math.sqrt(d1) * math.sqrt(d2)
        #: a slack of 1 in the LP's rows, in the rows' pixel x depth (and depth) units
        self.slack_unit = self.eps * self.depth_unit
        self.gauge = positive_int(gauge, "gauge", minimum=0, maximum=C - 1)
        if row_scale not in ("focal", "pixel"):
            raise InputError(f"row_scale must be 'focal' or 'pixel', got {row_scale!r}")
        self.row_scale = row_scale
        self.n_cameras = C
        self.point = self.obs[:, 0].astype(np.int64)
        self.camera = self.obs[:, 1].astype(np.int64)
        counts = np.bincount(self.point, minlength=self.n_points)
        single = np.nonzero(counts == 1)[0]
        if len(single):
            raise InputError(f"point {int(single[0])} has only 1 observation in obs ({len(single)} such points); "
                             "every observed point needs >= 2")
        # a point seen from one camera only lies anywhere on its ray: not determined
        first = first_camera(self.point, self.camera, self.n_points)
        other = np.bincount(self.point, weights=self.camera != first[self.point], minlength=self.n_points)
        one_cam = np.nonzero((counts > 0) & (other == 0))[0]
        if len(one_cam):
            raise InputError(f"point {int(one_cam[0])} is observed by camera {int(first[one_cam[0]])} only "
                             f"({len(one_cam)} such points in obs): its depth is not determined; every observed "
                             "point needs observations in >= 2 cameras")
        self._observed = counts > 0
        # variable layout: 3 per observed point (in point order), then 3 per non-gauge camera
        self.point_col = np.full(self.n_points, -1, np.int64)
        self.point_col[self._observed] = 3 * np.arange(int(self._observed.sum()))
        n_pt_vars = 3 * int(self._observed.sum())
        self.cam_col = np.full(C, -1, np.int64)
        others = np.array([j for j in range(C) if j != self.gauge], dtype=np.int64)
        self.cam_col[others] = n_pt_vars + 3 * np.arange(len(others))
        self.n_vars = n_pt_vars + 3 * len(others)
        self.n_data = int(self.obs.shape[0])
        self._rows = None
        self._cones = None
        self._guess_G = self._guess_GG = None     # local_guess's per-observation constants

    # ----------------------------------------------------------------- rows
    def rows(self) -> ResidualRows:
        if self._rows is None:
            self._rows = self._build_rows()
        return self._rows

    def cone_rows(self) -> ConeRows | None:
        """``norm="l2"``: per observation the cone ``||(n_x, n_y)||_2 <= eps (r_3 . X + t_3) + s``
        with ``n_x = [(K R)_1 - x r_3] . X + [k_1 - x e_3] . t`` (and y): Euclidean error
        ``<= eps`` at ``s = 0`` (times ``f_ref / f_j`` with ``row_scale="focal"``). None for "linf"."""
        if self.norm != "l2":
            return None
        if self._cones is None:
            self._rows = self._build_rows()
        return self._cones

    def _build_rows(self) -> ResidualRows:
        M = self.n_data
        eps = self.eps
        d1, d2 = self.depth
        Rc = self.R[self.camera]
        r3 = Rc[:, 2, :]
        gx, gy, hx, hy = self._numerators()
        e3 = np.array([0.0, 0.0, 1.0])
        # six rows per observation: +x, -x, +y, -y, depth >= d1, depth <= d2
        AX = np.stack([gx - eps * r3, -gx - eps * r3, gy - eps * r3, -gy - eps * r3, -r3, r3], axis=1)
        At = np.stack([hx - eps * e3, -hx - eps * e3, hy - eps * e3, -hy - eps * e3,
                       np.broadcast_to(-e3, (M, 3)), np.broadcast_to(e3, (M, 3))], axis=1)  # (M, 6, 3)
        # the LP's units (module docstring): rows / eps, unknowns / depth_unit
        b = np.tile(np.array([0.0, 0.0, 0.0, 0.0, -d1, d2]) / self.depth_unit, M)
        sc = self.focal_row_scales().reshape(M, 6) if self.row_scale == "focal" else np.ones((M, 6))
        sc = sc / eps
        AX = AX * sc[:, :, None]
        At = At * sc[:, :, None]
        b = b * sc.ravel()
        if self.norm == "l2":
            self._cones = self._build_cones(np.stack([gx, gy], axis=1), np.stack([hx, hy], axis=1), r3, sc[:, 0])
            AX, At, b = AX[:, 4:], At[:, 4:], b.reshape(M, 6)[:, 4:].ravel()
        nr = AX.shape[1]
        A = self._point_camera_matrix(AX, At)
        owner = np.repeat(np.arange(M, dtype=np.int64), nr)
        return ResidualRows(A=A, b=b, owner=owner)

    def _numerators(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Coefficients of the pixel numerators ``gx . X + hx . t`` and ``gy . X + hy . t`` per
        observation ((M, 3) each), with the image coordinates centred on each camera's principal
        point first: ``gx = fx r_1 + s r_2 + (cx - x) r_3``, ``hx = (fx, s, cx - x)``, and in y
        ``gy = fy r_2 + (cy - y) r_3``, ``hy = (0, fy, cy - y)`` (``= (K R)_1 - x r_3`` etc.)."""
        Kc = self.K[self.camera]
        Rc = self.R[self.camera]
        a = Kc[:, 0, 2] - self.obs[:, 2]
        c = Kc[:, 1, 2] - self.obs[:, 3]
        gx = Kc[:, 0, 0:1] * Rc[:, 0, :] + Kc[:, 0, 1:2] * Rc[:, 1, :] + a[:, None] * Rc[:, 2, :]
        gy = Kc[:, 1, 1:2] * Rc[:, 1, :] + c[:, None] * Rc[:, 2, :]
        hx = np.c_[Kc[:, 0, 0], Kc[:, 0, 1], a]
        hy = np.c_[np.zeros(len(a)), Kc[:, 1, 1], c]
        return gx, gy, hx, hy

    def _point_camera_matrix(self, AX: np.ndarray, At: np.ndarray) -> sp.csr_matrix:
        """Sparse (M r, n_vars) matrix of per-observation rows with point coefficients ``AX``
        and translation coefficients ``At`` (both (M, r, 3))."""
        M, nr = AX.shape[:2]
        row = np.arange(nr * M).reshape(M, nr)
        pc = self.point_col[self.point]
        cc = self.cam_col[self.camera]
        rX = np.repeat(row[:, :, None], 3, axis=2)
        cX = np.broadcast_to((pc[:, None] + np.arange(3))[:, None, :], (M, nr, 3))
        has_t = cc >= 0
        rt = rX[has_t]
        ct = np.broadcast_to((cc[has_t, None] + np.arange(3))[:, None, :], (int(has_t.sum()), nr, 3))
        rows_ = np.concatenate([rX.ravel(), rt.ravel()])
        cols_ = np.concatenate([cX.ravel(), ct.ravel()])
        vals = np.concatenate([AX.ravel(), At[has_t].ravel()])
        keep = vals != 0
        return sp.csr_matrix((vals[keep], (rows_[keep], cols_[keep])), shape=(nr * M, self.n_vars))

    def _build_cones(self, GX: np.ndarray, Ht: np.ndarray, r3: np.ndarray, sc: np.ndarray) -> ConeRows:
        """One cone per observation: numerator rows ``GX . X + Ht . t`` ((M, 2, 3) each) against
        ``eps`` x depth, all scaled by ``sc`` (M,)."""
        M = self.n_data
        e3 = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (M, 3))
        F = self._point_camera_matrix(GX * sc[:, None, None], Ht * sc[:, None, None])
        h = self._point_camera_matrix((self.eps * sc[:, None] * r3)[:, None, :], (self.eps * sc[:, None] * e3)[:, None, :])
        # sc includes 1 / eps: eps * sc is 1 up to rounding
        return ConeRows(F=F, g=np.zeros(2 * M), start=2 * np.arange(M + 1, dtype=np.int64), h=h, k=np.zeros(M),
                        owner=np.arange(M, dtype=np.int64), power=1)

    def focal_row_scales(self) -> np.ndarray:
        """Per-row factors of ``row_scale="focal"`` (6 per observation): ``f_ref / f_j`` on the
        four reprojection rows and ``f_ref`` on the two depth rows, with ``f_j = sqrt(fx fy)`` of
        the observation's camera and ``f_ref`` the median of the ``f_j`` over cameras."""
        f = np.sqrt(self.K[:, 0, 0] * self.K[:, 1, 1])
        f_ref = float(np.median(f))
        fj = f[self.camera]
        return np.c_[np.repeat((f_ref / fj)[:, None], 4, axis=1), np.full((len(fj), 2), f_ref)].ravel()

    # ---------------------------------------------------------------- model
    def vector_from(self, points, translations) -> np.ndarray:
        """The solution vector ``w`` of given points (P, 3) and translations (C, 3).

        The gauge camera's translation must be 0 (shift the scene first otherwise).
        """
        X = as_float_array(points, "points", shape=(self.n_points, 3), finite=False)
        T = as_float_array(translations, "translations", shape=(self.n_cameras, 3))
        if np.any(np.abs(T[self.gauge]) > 1e-12 * max(1.0, np.abs(T).max())):
            raise InputError(f"translations[{self.gauge}] (the gauge camera) must be 0, got {T[self.gauge].tolist()}")
        w = np.zeros(self.n_vars)
        obs_pts = np.nonzero(self._observed)[0]
        if not np.all(np.isfinite(X[obs_pts])):
            raise InputError("points: observed points must be finite")
        w[(self.point_col[obs_pts][:, None] + np.arange(3)).ravel()] = X[obs_pts].ravel()
        others = np.nonzero(self.cam_col >= 0)[0]
        w[(self.cam_col[others][:, None] + np.arange(3)).ravel()] = T[others].ravel()
        return w / self.depth_unit

    def model_from_vector(self, w: np.ndarray) -> SfMModel:
        w = np.asarray(w, dtype=np.float64)
        if w.shape != (self.n_vars,):
            raise InputError(f"w must have shape ({self.n_vars},), got {w.shape}")
        w = w * self.depth_unit
        X = np.full((self.n_points, 3), np.nan)
        obs_pts = np.nonzero(self._observed)[0]
        X[obs_pts] = w[(self.point_col[obs_pts][:, None] + np.arange(3))]
        T = np.zeros((self.n_cameras, 3))
        others = np.nonzero(self.cam_col >= 0)[0]
        T[others] = w[(self.cam_col[others][:, None] + np.arange(3))]
        errors, depths = self.reprojection(X, T)
        return SfMModel(points=X, translations=T, errors=errors, depths=depths)

    def reprojection(self, points: np.ndarray, translations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-observation reprojection error (px, the problem's norm) and depth for given
        points and translations."""
        cam = np.einsum("mij,mj->mi", self.R[self.camera], points[self.point]) + translations[self.camera]
        Kc = self.K[self.camera]
        # relative to the principal point (no rounding of large pixel coordinates in the projection)
        h = np.einsum("mij,mj->mi", Kc[:, :2, :2], cam[:, :2])
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = h / cam[:, 2:3]
        return reprojection_error(uv - (self.obs[:, 2:4] - Kc[:, :2, 2]), self.norm), cam[:, 2]

    def residuals(self, model: SfMModel) -> np.ndarray:
        """``model.errors``, with ``inf`` where the depth leaves ``[d1, d2]`` (rel. tol DEPTH_RTOL)."""
        d1, d2 = self.depth
        tol = DEPTH_RTOL * d2
        ok = (model.depths >= d1 - tol) & (model.depths <= d2 + tol)
        return np.where(ok, model.errors, np.inf)

    def local_blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """Point blocks for the engine's block working set: ``var_block`` gives each point
        coordinate its point's index and each translation -1 (global); ``data_block`` is the
        point of each observation.

        Examples
        --------
        >>> from fitmatch.datasets.sfm import synthetic_scene
        >>> scene, _ = synthetic_scene(3, 4, views=(2, 2), seed=0)
        >>> vb, db = KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0).local_blocks()
        >>> vb.tolist(), db.tolist()
        ([0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3, -1, -1, -1, -1, -1, -1], [0, 0, 1, 1, 2, 2, 3, 3])
        """
        vb = np.full(self.n_vars, -1, np.int64)
        pts = np.nonzero(self._observed)[0]
        vb[(self.point_col[pts][:, None] + np.arange(3)).ravel()] = np.repeat(pts, 3)
        return vb, self.point.copy()

    def local_guess(self, w: np.ndarray, blocks: np.ndarray, alive: np.ndarray | None = None) -> np.ndarray:
        """``w`` with the points ``blocks`` linearly triangulated from their (``alive``)
        observations, translations taken from ``w``: least squares on
        ``((K R)_1 - x r_3) X = -(k_1 - x e_3) t`` and the same in y (the numerators of the
        reprojection rows). A cheap starting completion for the engine's block working set
        (it is checked there, and replaced by the exact min-max completion LP when it fails).
        """
        w = np.array(w, dtype=np.float64)
        pts = np.asarray(blocks, dtype=np.int64)
        pmask = np.zeros(self.n_points, dtype=bool)
        pmask[pts] = True
        sel = pmask[self.point]
        if alive is not None:
            sel &= np.asarray(alive, bool)
        o = np.flatnonzero(sel)
        if len(o) == 0:
            return w
        T = np.zeros((self.n_cameras, 3))
        others = np.nonzero(self.cam_col >= 0)[0]
        T[others] = w[(self.cam_col[others][:, None] + np.arange(3))]
        if self._guess_G is None:
            # per observation, independent of w: the numerators' X-coefficients G (M, 2, 3)
            # and G^T G (M, 9)
            Kc, Rc = self.K[self.camera], self.R[self.camera]
            Q = np.einsum("mij,mjk->mik", Kc, Rc)
            x, y = self.obs[:, 2], self.obs[:, 3]
            G = np.stack([Q[:, 0] - x[:, None] * Rc[:, 2], Q[:, 1] - y[:, None] * Rc[:, 2]], axis=1)
            self._guess_G = G
            self._guess_GG = np.einsum("mri,mrj->mij", G, G).reshape(len(G), 9)
        c = self.camera[o]
        Kc = self.K[c]
        x, y = self.obs[o, 2], self.obs[o, 3]
        G = self._guess_G[o]                                                                     # (m, 2, 3)
        kt = np.einsum("mij,mj->mi", Kc, T[c])
        rhs = -np.stack([kt[:, 0] - x * T[c, 2], kt[:, 1] - y * T[c, 2]], axis=1)               # (m, 2)
        up, pos = np.unique(self.point[o], return_inverse=True)
        n = len(up)
        GG = self._guess_GG[o]
        Gr = np.einsum("mri,mr->mi", G, rhs)
        N = np.stack([np.bincount(pos, GG[:, j], minlength=n) for j in range(9)], axis=1).reshape(n, 3, 3)
        v = np.stack([np.bincount(pos, Gr[:, j], minlength=n) for j in range(3)], axis=1)
        N += 1e-12 * np.trace(N, axis1=1, axis2=2)[:, None, None] * np.eye(3)
        X = np.linalg.solve(N, v[:, :, None])[:, :, 0]
        ok = self.point_col[up] >= 0
        w[(self.point_col[up[ok]][:, None] + np.arange(3)).ravel()] = X[ok].ravel()
        return w

    def dependent_removals(self, alive: np.ndarray) -> np.ndarray:
        """The last alive observation of every point left with exactly one."""
        alive = np.asarray(alive, bool)
        counts = np.bincount(self.point[alive], minlength=self.n_points)
        lonely = counts == 1
        return np.nonzero(alive & lonely[self.point])[0].astype(np.int64)

    def removed_points(self, alive: np.ndarray) -> np.ndarray:
        """Points (caller's indices) that had observations and have none left in ``alive``."""
        counts = np.bincount(self.point[np.asarray(alive, bool)], minlength=self.n_points)
        return np.nonzero(self._observed & (counts == 0))[0]


def refine(problem: KnownRotationSfM, model: SfMModel, inliers, *, max_nfev: int = 50,
           progress=None) -> SfMModel:
    """Least squares on the pixel reprojection error of the ``inliers`` over points and
    translations, rotations and calibrations fixed (the model a user would keep).

    ``progress``, when given, is called after every residual evaluation as
    ``progress(n_evaluations, max_nfev, rms_px)``.

    Starts from ``model``; the gauge camera keeps ``t = 0``; points or cameras without inlier
    observations keep their values. Uses scipy's ``least_squares`` (trust region, LSMR) with the
    analytic sparse Jacobian. The result is no longer bound by eps or the depth range.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.datasets.sfm import synthetic_scene
    >>> scene, _ = synthetic_scene(3, 20, noise=0.5, seed=0)
    >>> prob = KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0)
    >>> X, t = to_gauge(scene.points, scene.t, scene.R)
    >>> start = prob.model_from_vector(prob.vector_from(X + 0.01, t))
    >>> ref = refine(prob, start, np.ones(prob.n_data, bool))
    >>> rms = lambda m: float(np.sqrt(np.mean(m.errors ** 2)))
    >>> bool(rms(ref) < rms(start))
    True
    """
    from scipy.optimize import least_squares

    inl = np.asarray(inliers, bool)
    if inl.shape != (problem.n_data,):
        raise InputError(f"inliers must have shape ({problem.n_data},), got {inl.shape}")
    if not inl.any():
        return model
    p = problem.point[inl]
    c = problem.camera[inl]
    uv = problem.obs[inl, 2:4]
    pts = np.unique(p)
    cams = np.unique(c[c != problem.gauge])
    pcol = np.full(problem.n_points, -1, np.int64)
    pcol[pts] = 3 * np.arange(len(pts))
    ccol = np.full(problem.n_cameras, -1, np.int64)
    ccol[cams] = 3 * len(pts) + 3 * np.arange(len(cams))
    n = 3 * len(pts) + 3 * len(cams)
    X0 = model.points.copy()
    T0 = model.translations.copy()
    z0 = np.r_[X0[pts].ravel(), T0[cams].ravel()]
    Rm = problem.R[c]
    Km = problem.K[c]
    m = len(p)
    has_t = ccol[c] >= 0

    def unpack(z):
        X = X0.copy()
        T = T0.copy()
        X[pts] = z[: 3 * len(pts)].reshape(-1, 3)
        T[cams] = z[3 * len(pts):].reshape(-1, 3)
        return X, T

    n_eval = [0]

    def fun(z):
        X, T = unpack(z)
        cam = np.einsum("mij,mj->mi", Rm, X[p]) + T[c]
        h = np.einsum("mij,mj->mi", Km, cam)
        r = (h[:, :2] / h[:, 2:3] - uv).ravel()
        if progress is not None:
            n_eval[0] += 1
            progress(n_eval[0], max_nfev, float(np.sqrt(2 * np.mean(r ** 2))))
        return r

    def jac(z):
        X, T = unpack(z)
        cam = np.einsum("mij,mj->mi", Rm, X[p]) + T[c]
        h = np.einsum("mij,mj->mi", Km, cam)
        d = cam[:, 2]
        u = h[:, :2] / d[:, None]
        # d(u)/d(cam) = (K[0] - u e3) / d,  d(v)/d(cam) = (K[1] - v e3) / d
        Ju = (Km[:, 0, :] - u[:, 0:1] * np.array([0, 0, 1.0])) / d[:, None]
        Jv = (Km[:, 1, :] - u[:, 1:2] * np.array([0, 0, 1.0])) / d[:, None]
        Jc = np.stack([Ju, Jv], axis=1)                       # (m, 2, 3) w.r.t. cam
        JX = np.einsum("mrk,mkj->mrj", Jc, Rm)               # w.r.t. X
        rows = np.repeat(np.arange(2 * m).reshape(m, 2)[:, :, None], 3, axis=2)
        colsX = np.broadcast_to((pcol[p][:, None] + np.arange(3))[:, None, :], (m, 2, 3))
        colsT = np.broadcast_to((ccol[c][:, None] + np.arange(3))[:, None, :], (m, 2, 3))
        r_ = np.r_[rows.ravel(), rows[has_t].ravel()]
        c_ = np.r_[colsX.ravel(), colsT[has_t].ravel()]
        v_ = np.r_[JX.ravel(), Jc[has_t].ravel()]
        return sp.csr_matrix((v_, (r_, c_)), shape=(2 * m, n))

    sol = least_squares(fun, z0, jac=jac, method="trf", tr_solver="lsmr", x_scale="jac", max_nfev=max_nfev)
    X, T = unpack(sol.x)
    err, dep = problem.reprojection(X, T)
    return SfMModel(points=X, translations=T, errors=err, depths=dep)
