"""Inlier restoration after known-rotation SfM outlier removal (last paragraph of Sec. 5.2).

Once outliers are removed all cameras are known (they are part of the model), so:

1. removed observations of *kept* points are restored when their reprojection under the
   model is within eps (and their depth within the range);
2. every *removed* point is triangulated from all its original observations (L1 K-slack on a
   :class:`~fitmatch.problems.triangulation.Triangulation` with the cameras fixed, i.e.
   Algorithm 1 with K = N on that point alone), and the observations within eps of the
   triangulated point are restored; the point comes back when >= 2 are. By default
   (``batch=True``) all removed points are triangulated by ONE L1 K-slack run on a stacked
   :class:`Triangulation` (block-diagonal LP: with the cameras fixed the L1 objective and the
   dependent removals decouple per point, so this is the per-point Algorithm 1 run side by
   side); a point that loses all its observations in the stacked run gets its own run, since
   :func:`~fitmatch.kslack`'s rule for a round that would remove every datum left acts on a
   run's last data, not on each point of a stacked run; ``batch=False`` keeps the
   one-run-per-point loop (reference; slow on Dino).

Restored observations satisfy the same bound as the inliers: error <= eps, depth in range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fitmatch.errors import SolverError
from fitmatch.problems.sfm import KnownRotationSfM, SfMModel
from fitmatch.problems.triangulation import Triangulation, undetermined_points
from fitmatch.results import Result

__all__ = ["Restoration", "restore_inliers", "rms"]


def rms(errors_xy: np.ndarray) -> float:
    """Root mean square of per-observation Euclidean pixel errors (``errors_xy``: (m, 2))."""
    e = np.asarray(errors_xy, float)
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1)))) if len(e) else float("nan")


def pixel_residuals(problem: KnownRotationSfM, points: np.ndarray, translations: np.ndarray) -> np.ndarray:
    """(M, 2) reprojection minus observation, pixels."""
    cam = np.einsum("mij,mj->mi", problem.R[problem.camera], points[problem.point]) + translations[problem.camera]
    h = np.einsum("mij,mj->mi", problem.K[problem.camera], cam)
    with np.errstate(divide="ignore", invalid="ignore"):
        return h[:, :2] / h[:, 2:3] - problem.obs[:, 2:4]


@dataclass(frozen=True)
class Restoration(Result):
    """Outcome of :func:`restore_inliers`.

    Attributes
    ----------
    inliers : ndarray bool (M,)
        Inliers after restoration (a superset of the input inliers).
    model : SfMModel
        The input model with the restored points' triangulated coordinates.
    restored_obs_kept_points : int
        Observations of kept points brought back.
    restored_obs_removed_points : int
        Observations of removed points brought back (with their points).
    restored_points : int
    removed_obs_before, removed_points_before, removed_obs_after, removed_points_after : int
    rms_before, rms_after : float
        RMS Euclidean reprojection error (px) over the inliers before / after.
    """

    inliers: np.ndarray
    model: SfMModel
    restored_obs_kept_points: int
    restored_obs_removed_points: int
    restored_points: int
    removed_obs_before: int
    removed_points_before: int
    removed_obs_after: int
    removed_points_after: int
    rms_before: float
    rms_after: float


def restore_inliers(problem: KnownRotationSfM, model: SfMModel, inliers, *, backend: str = "highs-simplex",
                    batch: bool = True, progress=None) -> Restoration:
    """Restore removed observations that the known cameras explain within eps.

    Parameters
    ----------
    problem : KnownRotationSfM
    model : SfMModel
        The model returned with ``inliers`` (e.g. ``res.model`` of :func:`fitmatch.kslack`).
    inliers : bool array (M,)
    backend : str
        LP backend for the triangulations (block-diagonal or small LPs: simplex); with
        ``problem.norm == "l2"`` the triangulations are cone programs and use Clarabel.
    batch : bool
        Triangulate all removed points in one stacked L1 run (default) instead of one run each.
    progress : callable, optional
        Called as ``progress(done, total, message)``: with ``batch``, after every LP of the
        stacked run (``total`` None: the number of LPs is not known in advance); otherwise
        after every removed point (``total`` = removed points).

    Examples
    --------
    >>> import numpy as np, fitmatch
    >>> from fitmatch.datasets.sfm import synthetic_scene
    >>> scene, out = synthetic_scene(4, 30, noise=0.3, outlier_fraction=0.1, seed=0)
    >>> prob = fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0)
    >>> res = fitmatch.kslack(prob, k=0.2)
    >>> rest = restore_inliers(prob, res.model, res.inliers)
    >>> bool(rest.inliers.sum() >= res.inliers.sum()), bool(np.all(prob.residuals(rest.model)[rest.inliers] <= 1.0 + 1e-6))
    (True, True)
    """
    from fitmatch.algorithms.kslack import kslack

    norm = getattr(problem, "norm", "linf")
    if norm == "l2":
        backend = "clarabel"
    inl = np.asarray(inliers, bool).copy()
    before = inl.copy()
    eps = problem.eps
    tol = eps * (1 + 1e-9)
    X = model.points.copy()
    T = model.translations.copy()
    rms_before = rms(pixel_residuals(problem, X, T)[before])
    kept_pts = np.bincount(problem.point[inl], minlength=problem.n_points) >= 2
    removed_pts = problem.removed_points(inl)
    n_removed_pts_before = int(len(removed_pts))
    # 1. observations of kept points
    res = problem.residuals(model)
    cand = ~inl & kept_pts[problem.point] & (res <= tol)
    inl |= cand
    n_kept = int(cand.sum())
    # 2. removed points: triangulate from all original observations, cameras fixed
    Ps = np.einsum("cij,cjk->cik", problem.K, np.concatenate([problem.R, T[:, :, None]], axis=2))
    # points whose cameras all sit at one centre in this model (e.g. a camera whose translation the
    # inliers left at the gauge's) cannot be triangulated: they stay removed
    removed_pts = np.setdiff1d(removed_pts, undetermined_points(problem.point, problem.camera, Ps))
    n_obs_rp = 0
    n_pts = 0
    order = np.argsort(problem.point, kind="stable")
    starts = np.searchsorted(problem.point[order], np.arange(problem.n_points + 1))

    def accept(i, idx, Xi, tri_res):
        nonlocal n_obs_rp, n_pts
        if not np.all(np.isfinite(Xi)):
            return
        ok = tri_res <= tol
        if ok.sum() >= 2:
            inl[idx[ok]] = True
            X[i] = Xi
            n_obs_rp += int(ok.sum())
            n_pts += 1

    def per_point(i):
        idx = order[starts[i]:starts[i + 1]]
        tri = Triangulation(problem.obs[idx, 1:], Ps, eps, problem.depth, norm=norm)
        try:
            r = kslack(tri, k="all", backend=backend, verify="off")
        except SolverError:
            return  # no two observations of this point agree within eps
        accept(i, idx, r.model.point, tri.residuals(r.model))

    if batch and len(removed_pts):
        idx_all = [order[starts[i]:starts[i + 1]] for i in removed_pts]
        lens = np.array([len(ix) for ix in idx_all])
        idx_cat = np.concatenate(idx_all)
        local_pt = np.repeat(np.arange(len(removed_pts)), lens)
        tri = Triangulation(np.column_stack([local_pt, problem.obs[idx_cat, 1:]]), Ps, eps, problem.depth, norm=norm)
        cb = None
        if progress is not None:
            def cb(rec, alive):
                progress(rec.index + 1, None, f"triangulating {len(removed_pts)} removed points: LP {rec.index + 1}, "
                                              f"{int(alive.sum())} observations left")
        try:
            r = kslack(tri, k="all", backend=backend, verify="off", progress=cb)
        except SolverError:
            r = None  # every removed point lost all its observations
        alive_cnt = np.zeros(len(removed_pts), np.int64)
        if r is not None:
            alive_cnt = np.bincount(local_pt[r.inliers], minlength=len(removed_pts))
            tri_res = tri.residuals(r.model)
            off = np.r_[0, np.cumsum(lens)]
            for j, i in enumerate(removed_pts):
                if alive_cnt[j] >= 2:  # the per-point run would have ended with this point alive
                    accept(i, idx_all[j], r.model.points[j], tri_res[off[j]:off[j + 1]])
        # a point that lost all its observations in the stacked run: its own run may still keep two
        # (kslack's all-tied rule acts on a run's last data, not per point of a stacked run)
        for i in removed_pts[alive_cnt < 2]:
            per_point(i)
    elif len(removed_pts):
        for n_done, i in enumerate(removed_pts):
            if progress is not None:
                progress(n_done, len(removed_pts), f"triangulating removed point {n_done + 1}")
            per_point(i)
    err, dep = problem.reprojection(X, T)
    new_model = SfMModel(points=X, translations=T, errors=err, depths=dep)
    rms_after = rms(pixel_residuals(problem, X, T)[inl])
    return Restoration(inliers=inl, model=new_model, restored_obs_kept_points=n_kept,
                       restored_obs_removed_points=n_obs_rp, restored_points=n_pts,
                       removed_obs_before=int((~before).sum()), removed_points_before=n_removed_pts_before,
                       removed_obs_after=int((~inl).sum()), removed_points_after=int(len(problem.removed_points(inl))),
                       rms_before=rms_before, rms_after=rms_after)
