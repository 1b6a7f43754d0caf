"""The SfM path: K-slack on a known-rotation problem, then optional inlier restoration and
least-squares refinement, with the figures of the paper's Table 2.

This is only glue over :func:`fitmatch.kslack` (unchanged), :func:`restore_inliers` and
:func:`fitmatch.problems.sfm.refine`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fitmatch.algorithms.kslack import kslack
from fitmatch.algorithms.restoration import Restoration, pixel_residuals, restore_inliers, rms
from fitmatch.errors import InputError
from fitmatch.problems.sfm import KnownRotationSfM, SfMModel, refine as refine_model
from fitmatch.results import Result
from fitmatch.validation import check_bool, optional_callable

__all__ = ["SfMRun", "kslack_sfm", "DEFAULT_SFM_BACKEND"]

#: Backend used on SfM LPs unless told otherwise: the cold HiGHS dual simplex did not finish the
#: first Dinosaur LP in 600 s, HiGHS IPM took 142 s, Clarabel 31-63 s (docs/log/sfm.md).
DEFAULT_SFM_BACKEND = "clarabel"


@dataclass(frozen=True)
class SfMRun(Result):
    """Result of :func:`kslack_sfm`.

    Attributes
    ----------
    result : KSlackResult
        What :func:`fitmatch.kslack` returned.
    inliers : ndarray bool (M,)
        Final inliers (after restoration when requested).
    model : SfMModel
        Final model (restored, then refined when requested).
    lp_model : SfMModel
        The last LP's model.
    removed_obs, removed_points : int
        Removed by K-slack (before restoration); points = points left with no observation.
    rms_lp : float
        RMS Euclidean reprojection (px) of the last LP's model on its inliers.
    rms_refined : float or None
        RMS after refinement on the final inliers.
    restoration : Restoration or None
    seconds : float
        K-slack wall time (LPs and bookkeeping), excluding restoration/refinement.
    extra_seconds : float
        Restoration plus refinement time.
    backend : str
    """

    result: Any
    inliers: np.ndarray
    model: SfMModel
    lp_model: SfMModel
    removed_obs: int
    removed_points: int
    rms_lp: float
    rms_refined: float | None
    restoration: Restoration | None
    seconds: float
    extra_seconds: float
    backend: str

    def summary(self) -> dict:
        out = {"lps": self.result.n_lps, "k": self.result.k, "removed_obs": self.removed_obs,
               "removed_points": self.removed_points, "seconds": self.seconds, "rms_lp": self.rms_lp,
               "rms_refined": self.rms_refined, "backend": self.backend,
               "max_inlier_error": self.result.max_inlier_residual, "extra_seconds": self.extra_seconds,
               "certified_without_lp": bool(getattr(self.result, "certified", False)),
               "lp_seconds": [float(r.seconds) for r in self.result.rounds]}
        if self.restoration is not None:
            r = self.restoration
            out["restoration"] = {k: getattr(r, k) for k in (
                "restored_obs_kept_points", "restored_obs_removed_points", "restored_points",
                "removed_obs_before", "removed_points_before", "removed_obs_after", "removed_points_after",
                "rms_before", "rms_after")}
        return out


def kslack_sfm(problem: KnownRotationSfM, k=0.1, *, restore: bool = False, refine: bool = False,
               backend: str = DEFAULT_SFM_BACKEND, stage_progress=None, **kslack_kwargs) -> SfMRun:
    """K-slack on ``problem``, then optionally restore inliers and refine.

    ``kslack_kwargs`` go to :func:`fitmatch.kslack` (``progress``, ``max_rounds``, ``tol``, ...).
    ``stage_progress``, when given, reports the steps after K-slack: it is called as
    ``stage_progress(stage, done, total, message)`` with ``stage`` ``"restore"`` (see the
    ``progress`` of :func:`~fitmatch.algorithms.restoration.restore_inliers`) or ``"refine"``
    (``done`` residual evaluations of at most ``total``), and once more with ``done == total``
    when a stage ends.

    Examples
    --------
    >>> import numpy as np, fitmatch
    >>> from fitmatch.datasets.sfm import synthetic_scene
    >>> scene, out = synthetic_scene(4, 25, noise=0.3, outlier_fraction=0.1, seed=4)
    >>> run = kslack_sfm(fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0), k=0.1,
    ...                  restore=True, refine=True, backend="highs-simplex")
    >>> bool(np.all(~run.inliers[out & (scene.reprojection_errors() > 10)]))
    True
    """
    import inspect
    import time

    if not isinstance(problem, KnownRotationSfM):
        raise InputError(f"problem must be a KnownRotationSfM, got {type(problem).__name__}")
    restore, refine = check_bool(restore, "restore"), check_bool(refine, "refine")
    stage_progress = optional_callable(stage_progress, "stage_progress")
    unknown = sorted(set(kslack_kwargs) - (set(inspect.signature(kslack).parameters) - {"problem", "k", "backend"}))
    if unknown:
        raise InputError(f"kslack_kwargs: unknown kslack() keyword(s) {unknown}")
    res = kslack(problem, k=k, backend=backend, **kslack_kwargs)
    inl = res.inliers.copy()
    lp_model = res.model
    rms_lp = rms(pixel_residuals(problem, lp_model.points, lp_model.translations)[inl])
    removed_obs = int((~inl).sum())
    removed_pts = int(len(problem.removed_points(inl)))
    t0 = time.perf_counter()
    restoration = None
    model = lp_model
    say = stage_progress
    if restore:
        cb = None if say is None else (lambda done, total, msg: say("restore", done, total, msg))
        restoration = restore_inliers(problem, lp_model, inl, progress=cb)
        inl = restoration.inliers
        model = restoration.model
        if say is not None:
            n_back = int(restoration.inliers.sum() - res.inliers.sum())
            say("restore", 1, 1, f"restored {n_back} observations, {restoration.restored_points} points")
    rms_ref = None
    if refine:
        cb = None if say is None else (lambda done, total, r: say("refine", done, total, f"RMS {r:.3f} px"))
        model = refine_model(problem, model, inl, progress=cb)
        rms_ref = rms(pixel_residuals(problem, model.points, model.translations)[inl])
        if say is not None:
            say("refine", 1, 1, f"RMS {rms_ref:.3f} px")
    used = sorted({r.backend for r in res.rounds})
    return SfMRun(result=res, inliers=inl, model=model, lp_model=lp_model, removed_obs=removed_obs,
                  removed_points=removed_pts, rms_lp=rms_lp, rms_refined=rms_ref, restoration=restoration,
                  seconds=res.seconds, extra_seconds=time.perf_counter() - t0, backend="+".join(used))
