"""Multi-view tracks with known cameras for structure from motion with known rotations.

Every loader returns one :class:`SfMData`: calibrations ``K`` (``K[2, 2] == 1``), rotations
``R`` (orthonormal, det +1) and reference translations ``t`` of each camera, so that a
world point X projects to the pixel ``x ~ K (R X + t)`` with positive depth
``(R X + t)[2]``; observations as rows ``(point, camera, x, y)`` (0-based indices, pixels of
the source's image coordinates); and reference 3-D points where the source has them.
Rotations always come from the source's cameras (RQ decomposition of its 3x4 matrices, or
its ``inv(KK) @ A`` for Alcatraz), never from an estimate of ours.

VGG's Dinosaur and Model House frames are left-handed (det of every ``P[:, :3]`` is negative
while the points are in front of the cameras). Since ``P`` and ``-P`` are the same camera, the
only way to a rotation with det +1 and positive depths is to mirror the world, ``X -> -X``:
those two loaders return cameras (and points) in the mirrored frame, which reproject exactly
as the source does. Where a mirror was applied, ``SfMData.mirrored`` is True.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import scipy.io as sio
import scipy.linalg as sla

from fitmatch.datasets import require
from fitmatch.errors import DataNotFoundError, InputError
from fitmatch.validation import positive_float, positive_int

__all__ = ["SfMData", "dinosaur", "model_house", "merton_college_1", "lund_door", "alcatraz",
           "load", "perturb", "synthetic_scene", "cameras_from_projections", "LOADERS"]


@dataclass(frozen=True)
class SfMData:
    """Cameras, observations and reference structure of one multi-view data set.

    Attributes
    ----------
    name : str
    K : ndarray (C, 3, 3)
        Upper-triangular calibrations with positive diagonal and ``K[2, 2] == 1``.
    R : ndarray (C, 3, 3)
        Rotations (orthonormal, det +1).
    t : ndarray (C, 3)
        Reference translations of the source's reconstruction (``x ~ K (R X + t)``).
    obs : ndarray (M, 4)
        Rows ``(point, camera, x, y)``; indices are 0-based integers stored as floats.
    points : ndarray (P, 3) or None
        Reference 3-D points of the source (None when it ships none, e.g. the Dinosaur).
    n_points : int
        Number of points (``max(obs[:, 0]) + 1`` for the loaders here).
    image_size : tuple (width, height) or None
    mirrored : bool
        True when the source frame was mirrored (``X -> -X``) to make det R = +1.
    """

    name: str
    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    obs: np.ndarray
    points: np.ndarray | None
    n_points: int
    image_size: tuple[int, int] | None = None
    mirrored: bool = False

    @property
    def n_cameras(self) -> int:
        return int(self.K.shape[0])

    @property
    def n_obs(self) -> int:
        return int(self.obs.shape[0])

    def project(self, points: np.ndarray | None = None, t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Predicted pixels (M, 2) and depths (M,) of every observation.

        Uses the reference points / translations unless others are given.
        """
        X = self.points if points is None else np.asarray(points, float)
        if X is None:
            raise InputError("points: this data set has no reference points; pass points=")
        T = self.t if t is None else np.asarray(t, float)
        p = self.obs[:, 0].astype(np.int64)
        c = self.obs[:, 1].astype(np.int64)
        cam = np.einsum("mij,mj->mi", self.R[c], X[p]) + T[c]
        h = np.einsum("mij,mj->mi", self.K[c], cam)
        return h[:, :2] / h[:, 2:3], cam[:, 2]

    def reprojection_errors(self, points: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
        """Per-observation ``max(|dx|, |dy|)`` in pixels (the paper's V)."""
        uv, _ = self.project(points, t)
        return np.max(np.abs(uv - self.obs[:, 2:4]), axis=1)

    def projection_matrices(self) -> np.ndarray:
        """(C, 3, 4) cameras ``K [R | t]``."""
        return np.einsum("cij,cjk->cik", self.K, np.concatenate([self.R, self.t[:, :, None]], axis=2))


def _rq_camera(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K (positive diagonal, K33 = 1), R and t with P ~ K [R | t] (R may have det -1 here)."""
    K, R = sla.rq(P[:, :3])
    S = np.diag(np.sign(np.diag(K)))
    K = K @ S
    R = S @ R
    t = np.linalg.solve(K, P[:, 3])
    return K / K[2, 2], R, t


def cameras_from_projections(Ps: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Split 3x4 pixel cameras into K, R (det +1) and t, points in front.

    The overall sign of each ``P`` is chosen so that the given (reference or triangulated)
    ``points`` have positive depth in that camera; if every resulting ``P[:, :3]`` then has a
    negative determinant the world frame is mirrored (``X -> -X``, see the module docstring).

    Parameters
    ----------
    Ps : array (C, 3, 4)
    points : array (n, 3), or a sequence of C arrays (n_j, 3)
        Points seen by all cameras, or by each camera (used only for the sign of their depths).

    Returns
    -------
    K, R, t : ndarrays (C, 3, 3), (C, 3, 3), (C, 3)
    mirrored : bool

    Examples
    --------
    >>> import numpy as np
    >>> K = np.array([[500., 1., 320.], [0., 510., 240.], [0., 0., 1.]])
    >>> P = -2.0 * K @ np.c_[np.eye(3), [0.1, 0.2, 5.0]]   # a negative overall scale
    >>> K2, R2, t2, mirrored = cameras_from_projections(P[None], np.zeros((1, 3)))
    >>> bool(np.allclose(K2[0], K)), bool(np.allclose(R2[0], np.eye(3))), mirrored
    (True, True, False)
    """
    Ps = np.asarray(Ps, float)
    C = Ps.shape[0]
    shared = isinstance(points, np.ndarray) and points.ndim == 2
    Ps_signed = Ps.copy()
    for j in range(C):
        X = np.asarray(points if shared else points[j], float)
        w = Ps[j, 2] @ np.c_[X, np.ones(len(X))].T
        if np.median(w) < 0:
            Ps_signed[j] = -Ps[j]
    dets = np.linalg.det(Ps_signed[:, :, :3])
    if np.all(dets < 0):
        mirrored = True
        Ps_signed[:, :, :3] = -Ps_signed[:, :, :3]
    elif np.all(dets > 0):
        mirrored = False
    else:
        raise InputError(f"Ps: cameras disagree on the handedness of the frame (det signs {np.sign(dets)})")
    Ks, Rs, ts = np.empty((C, 3, 3)), np.empty((C, 3, 3)), np.empty((C, 3))
    for j in range(C):
        Ks[j], Rs[j], ts[j] = _rq_camera(Ps_signed[j])
        # RQ with positive diag K on a matrix of positive det gives det R = +1 and K33 > 0,
        # so the depth R X + t has the sign of P[2] @ [X; 1], positive by construction above.
    return Ks, Rs, ts, mirrored


def _dlt(Ps: np.ndarray, uv: np.ndarray) -> np.ndarray:
    A = np.concatenate([uv[:, :1] * Ps[:, 2] - Ps[:, 0], uv[:, 1:2] * Ps[:, 2] - Ps[:, 1]])
    _, _, Vt = np.linalg.svd(A)
    X = Vt[-1]
    return X[:3] / X[3]


def _obs_from_visibility(x: np.ndarray, y: np.ndarray, vis: np.ndarray) -> np.ndarray:
    p, c = np.nonzero(vis)  # point-major order
    return np.column_stack([p, c, x[p, c], y[p, c]]).astype(np.float64)


def dinosaur() -> SfMData:
    """VGG Dinosaur: 36 cameras, 4983 points, 16432 observations; no reference points.

    K, R from the RQ decomposition of ``dino_Ps.mat`` (frame mirrored, see module docstring;
    the K has skew); reference t from the same matrices. Image 720x576.

    Examples
    --------
    >>> data = dinosaur()                         # needs FITMATCH_DATA  # doctest: +SKIP
    >>> data.n_cameras, data.n_points, data.n_obs   # doctest: +SKIP
    (36, 4983, 16432)
    """
    d = require("vgg_dinosaur")
    tracks = np.loadtxt(d / "viff.xy")
    x, y = tracks[:, 0::2], tracks[:, 1::2]
    vis = x != -1
    Ps = np.array([np.asarray(p, float) for p in sio.loadmat(d / "dino_Ps.mat")["P"][0]])
    obs = _obs_from_visibility(x, y, vis)
    # depth signs only: linear triangulation of a subsample of tracks
    seen = []
    for i in range(0, len(tracks), 25):
        cams = np.nonzero(vis[i])[0]
        seen.append((cams, _dlt(Ps[cams], np.c_[x[i, cams], y[i, cams]])))
    per_cam = [np.array([X for cams, X in seen if j in cams]) for j in range(len(Ps))]
    K, R, t, mirrored = cameras_from_projections(Ps, per_cam)
    return SfMData("dinosaur", K, R, t, obs, None, int(len(tracks)), (720, 576), mirrored)


def _vgg_nview(corner_files, nview_file, P_files, p3d_file, name, size) -> SfMData:
    idx = np.array([[-1 if tok == "*" else int(tok) for tok in line.split()]
                    for line in open(nview_file) if line.strip()])
    corners = [np.loadtxt(f) for f in corner_files]
    n_pts, n_cam = idx.shape
    if n_cam != len(corners):
        raise DataNotFoundError(f"{nview_file}: {n_cam} columns but {len(corners)} corner files")
    x = np.full(idx.shape, np.nan)
    y = np.full(idx.shape, np.nan)
    for j in range(n_cam):
        ok = idx[:, j] >= 0
        x[ok, j] = corners[j][idx[ok, j], 0]
        y[ok, j] = corners[j][idx[ok, j], 1]
    obs = _obs_from_visibility(x, y, idx >= 0)
    Ps = np.array([np.loadtxt(f) for f in P_files])
    X = np.loadtxt(p3d_file)
    K, R, t, mirrored = cameras_from_projections(Ps, X)
    if mirrored:
        X = -X
    return SfMData(name, K, R, t, obs, X, n_pts, size, mirrored)


def model_house() -> SfMData:
    """VGG Model House: 10 cameras, 672 points, 2846 observations, reference points (mirrored frame).

    Examples
    --------
    >>> model_house().n_obs                       # needs FITMATCH_DATA  # doctest: +SKIP
    2846
    """
    d = require("vgg_model_house")
    return _vgg_nview([d / "2D" / f"house.{j:03d}.corners" for j in range(10)], d / "2D" / "house.nview-corners",
                      [d / "3D" / f"house.{j:03d}.P" for j in range(10)], d / "3D" / "house.p3d",
                      "model_house", (768, 576))


def merton_college_1() -> SfMData:
    """VGG Merton College I: 3 cameras, 717 points, 1675 observations, reference points.

    Examples
    --------
    >>> merton_college_1().n_cameras              # needs FITMATCH_DATA  # doctest: +SKIP
    3
    """
    d = require("vgg_merton_college") / "merton_college_I"
    return _vgg_nview([d / "2D" / f"00{j}.corners" for j in (1, 2, 3)], d / "2D" / "nview-corners",
                      [d / "2D" / f"00{j}.P" for j in (1, 2, 3)], d / "3D" / "p3d",
                      "merton_college_1", (1024, 768))


def lund_door() -> SfMData:
    """Olsson's Lund Door (``data.mat``): 12 cameras, 17650 points, 140585 observations.

    Examples
    --------
    >>> lund_door().n_points                      # needs FITMATCH_DATA  # doctest: +SKIP
    17650
    """
    d = require("olsson_lund_door")
    m = sio.loadmat(d / "data.mat")
    Ps = np.array([np.asarray(p, float) for p in m["P"][0]])
    U = np.asarray(m["U"], float)
    X = (U[:3] / U[3]).T
    u = m["u_uncalib"][0, 0]
    n_pts = int(np.asarray(u["pointnr"]).ravel()[0].ravel()[0]) if u["pointnr"].dtype == object \
        else int(np.asarray(u["pointnr"]).ravel()[0])
    rows = []
    for j in range(len(Ps)):
        pts = np.asarray(u["points"][j, 0], float)
        ind = np.asarray(u["index"][j, 0]).ravel().astype(np.int64) - 1  # 1-based -> 0-based
        uv = pts[:2] / pts[2]
        rows.append(np.column_stack([ind, np.full(len(ind), j), uv[0], uv[1]]))
    obs = np.concatenate(rows)
    obs = obs[np.lexsort((obs[:, 1], obs[:, 0]))]
    K, R, t, mirrored = cameras_from_projections(Ps, X)
    if mirrored:  # pragma: no cover - the Lund frame is right-handed
        X = -X
    return SfMData("lund_door", K, R, t, obs, X, n_pts, (1296, 1936), mirrored)


def alcatraz() -> SfMData:
    """Olsson's Alcatraz Water Tower (``vis.mat``, HDF5): 172 cameras, 14828 points, 169618 obs.

    ``R_i = inv(KK) @ A{i}`` (the source's rotations), ``t_i = inv(KK) @ PArray_i[:, 3]``.

    Examples
    --------
    >>> alcatraz().n_cameras                      # needs FITMATCH_DATA, h5py  # doctest: +SKIP
    172
    """
    import h5py

    d = require("olsson_alcatraz_water_tower")
    KK = np.asarray(sio.loadmat(d / "KK.mat")["KK"], float)
    KK = KK / KK[2, 2]
    with h5py.File(d / "vis.mat", "r") as f:
        A = np.array([f[r][()].T for r in f["A"][0]])
        PA = f["PArray"][()].T
        X = f["XArray"][()].T.T  # (N, 3)
        Img = f["Img"][()].T  # (2C, N)
    C = A.shape[0]
    R = np.linalg.solve(KK[None], A)
    # re-orthonormalise the 1e-15 noise away (nearest rotation)
    U, _, Vt = np.linalg.svd(R)
    R = U @ Vt
    t = np.linalg.solve(KK[None], PA.reshape(C, 3, 4)[:, :, 3:])[:, :, 0]
    x, y = Img[0::2].T, Img[1::2].T  # (N, C)
    obs = _obs_from_visibility(x, y, np.isfinite(x) & np.isfinite(y))
    K = np.repeat(KK[None], C, axis=0)
    return SfMData("alcatraz", K, R, t, obs, X, int(Img.shape[1]), (1936, 1296), False)


LOADERS = {"dinosaur": dinosaur, "dino": dinosaur, "model_house": model_house, "house": model_house,
           "merton_college_1": merton_college_1, "merton1": merton_college_1, "lund_door": lund_door,
           "alcatraz": alcatraz}


def load(name_or_path: str | Path) -> SfMData:
    """A loader by name (see ``LOADERS``) or an ``.npz`` file with arrays ``obs``, ``K``, ``R``
    (and optionally ``t``, ``points``).

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> scene, _ = synthetic_scene(3, 10, seed=0)
    >>> path = os.path.join(tempfile.mkdtemp(), "scene.npz")
    >>> np.savez(path, obs=scene.obs, K=scene.K, R=scene.R, t=scene.t, points=scene.points)
    >>> load(path).n_obs == scene.n_obs
    True
    """
    key = str(name_or_path)
    if key.lower() in LOADERS:
        return LOADERS[key.lower()]()
    p = Path(key)
    if p.is_file() and p.suffix == ".npz":
        with np.load(p) as z:
            for k in ("obs", "K", "R"):
                if k not in z:
                    raise InputError(f"DATASET {key!r}: .npz needs arrays obs, K, R; missing {k!r}")
            obs = np.asarray(z["obs"], float)
            K, R = np.asarray(z["K"], float), np.asarray(z["R"], float)
            t = np.asarray(z["t"], float) if "t" in z else np.full((len(K), 3), np.nan)
            pts = np.asarray(z["points"], float) if "points" in z else None
        n = int(obs[:, 0].max()) + 1 if len(obs) else 0
        return SfMData(p.stem, K, R, t, obs, pts, n)
    raise InputError(f"DATASET must be one of {sorted(LOADERS)} or an existing .npz file, got {key!r}")


def perturb(data: SfMData, fraction: float = 0.15, max_px: float = 5.0, seed: int = 0) -> tuple[SfMData, np.ndarray]:
    """Copy of ``data`` with ``round(fraction * M)`` observations moved by up to ``max_px``.

    The chosen observations get independent uniform offsets in ``[-max_px, max_px]`` on x and y
    (the paper's "15% of the observations perturbed by up to 5 pixels"). Returns the new data
    and the boolean mask of perturbed observations.

    Examples
    --------
    >>> scene, _ = synthetic_scene(3, 20, seed=1)
    >>> noisy, mask = perturb(scene, 0.25, 5.0, seed=0)
    >>> int(mask.sum()) == round(0.25 * scene.n_obs), float(abs(noisy.obs - scene.obs).max()) <= 5.0
    (True, True)
    """
    fraction = positive_float(fraction, "fraction", allow_zero=True)
    if fraction > 1:
        raise InputError(f"fraction must be in [0, 1], got {fraction!r}")
    max_px = positive_float(max_px, "max_px", allow_zero=True)
    rng = np.random.default_rng(seed)
    M = data.n_obs
    idx = rng.choice(M, size=int(round(fraction * M)), replace=False)
    obs = data.obs.copy()
    obs[idx, 2:4] += rng.uniform(-max_px, max_px, size=(len(idx), 2))
    mask = np.zeros(M, bool)
    mask[idx] = True
    return replace(data, obs=obs, name=f"{data.name}+{fraction:g}:{max_px:g}"), mask


def _random_rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    a, b, c, d = q
    return np.array([[a*a + b*b - c*c - d*d, 2*(b*c - a*d), 2*(b*d + a*c)],
                     [2*(b*c + a*d), a*a - b*b + c*c - d*d, 2*(c*d - a*b)],
                     [2*(b*d - a*c), 2*(c*d + a*b), a*a - b*b - c*c + d*d]])


def synthetic_scene(n_cameras: int, n_points: int, *, views: tuple[int, int] = (2, 5), noise: float = 0.3,
                    outlier_fraction: float = 0.0, outlier_px: tuple[float, float] = (10.0, 40.0),
                    skew: float = 0.0, seed: int = 0) -> tuple[SfMData, np.ndarray]:
    """Random known-rotation scene: cameras on a sphere of radius 10 looking at a unit box.

    Each point is seen by a random number of cameras in ``views`` (inclusive, capped at C), with uniform pixel
    noise of ``noise`` px (max-norm) on inliers; ``outlier_fraction`` of the observations are moved
    by a random offset whose max-norm is in ``outlier_px``. Cameras ``K = [[800, skew, 320],
    [0, 780, 240], [0, 0, 1]]``. Returns the scene (reference t and points are the truth, depths
    in about [8.3, 11.7]) and the mask of planted outliers.

    Examples
    --------
    >>> scene, out = synthetic_scene(4, 50, outlier_fraction=0.1, seed=0)
    >>> scene.n_cameras, scene.n_points, bool(scene.reprojection_errors()[~out].max() <= 0.3)
    (4, 50, True)
    """
    n_cameras = positive_int(n_cameras, "n_cameras", minimum=2)
    n_points = positive_int(n_points, "n_points")
    lo, hi = views[0], min(views[1], n_cameras)
    if not (2 <= lo <= hi):
        raise InputError(f"views must satisfy 2 <= lo <= hi <= n_cameras, got {views!r}")
    rng = np.random.default_rng(seed)
    K1 = np.array([[800.0, skew, 320.0], [0.0, 780.0, 240.0], [0.0, 0.0, 1.0]])
    K = np.repeat(K1[None], n_cameras, axis=0)
    R = np.empty((n_cameras, 3, 3))
    t = np.empty((n_cameras, 3))
    for j in range(n_cameras):
        v = rng.normal(size=3)
        v /= np.linalg.norm(v)
        centre = 10.0 * v
        z = -v  # looks at the origin
        tmp = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        xax = np.cross(tmp, z)
        xax /= np.linalg.norm(xax)
        yax = np.cross(z, xax)
        Rj = np.vstack([xax, yax, z])
        # small random roll about the optical axis
        a = rng.uniform(-np.pi, np.pi)
        roll = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        R[j] = roll @ Rj
        t[j] = -R[j] @ centre
    X = rng.uniform(-1.0, 1.0, size=(n_points, 3))
    rows = []
    for i in range(n_points):
        m = int(rng.integers(lo, hi + 1))
        for j in np.sort(rng.choice(n_cameras, size=m, replace=False)):
            rows.append((i, j))
    pc = np.array(rows, dtype=np.int64)
    cam = np.einsum("mij,mj->mi", R[pc[:, 1]], X[pc[:, 0]]) + t[pc[:, 1]]
    h = cam @ K1.T
    uv = h[:, :2] / h[:, 2:3] + rng.uniform(-noise, noise, size=(len(pc), 2))
    M = len(pc)
    out = np.zeros(M, bool)
    n_out = int(round(outlier_fraction * M))
    if n_out:
        idx = rng.choice(M, size=n_out, replace=False)
        out[idx] = True
        mag = rng.uniform(*outlier_px, size=n_out)
        direction = rng.uniform(-1, 1, size=(n_out, 2))
        direction /= np.max(np.abs(direction), axis=1, keepdims=True)
        uv[idx] += mag[:, None] * direction
    obs = np.column_stack([pc.astype(float), uv])
    return SfMData(f"synthetic-{n_cameras}x{n_points}", K, R, t, obs, X, n_points, (640, 480), False), out
