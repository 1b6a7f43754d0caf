"""EFM from two images with an automatic policy for the pairs where SIFT ratio matching fails.

:func:`efm_images` detects SIFT and runs :func:`fitmatch.efm`; only when a stage returns no model
does it try the next, more expensive one:

1. ``"plain"``: EFM on the SIFT features (its default call);
2. ``"views"``: homography proposals from affine view simulation
   (:func:`fitmatch.view_proposals`, tilts up to ``max_tilt``) searched by EFM in one extra run
   (``efm(..., proposals=...)``, the energy at the same T and β decides). The tilt levels
   (:func:`view_tilt_levels`: the image and tilt √2, then 2, ...) are simulated in turn, each
   joined with the lower ones, and the stage ends at the first level whose proposals give EFM a
   model. Only the proposals' run is made (``proposal_run_only``): the runs without them are
   stage 1's, whose energy it has to beat;
3. ``"view model"``: the strongest homography of a wider view simulation (tilts up to
   ``fallback_tilt``; stage 2's views and the wider ones), polished on the plain SIFT features
   (EFM's polish schedule) with its optimal one-model matching at T. This model is returned
   although its saving on the plain features is below β (the energy alone would return
   nothing): the simulated views are independent
   evidence (at least ``min_inliers`` ratio matches on the plane). ``res.policy`` says so.

Each stage's seconds are in ``res.timings``. Homographies only.

Examples
--------
>>> from fitmatch.algorithms.efm.images import efm_images
>>> from fitmatch.datasets.synthetic import textured_plane_pair
>>> img1, img2, H = textured_plane_pair(seed=0)
>>> r = efm_images(img1, img2, seed=0, restarts=1)
>>> r.policy, len(r.result.models)
('plain', 1)
"""

from __future__ import annotations

import inspect
import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from fitmatch.algorithms.efm.driver import efm
from fitmatch.algorithms.efm.final_refit import final_homography
from fitmatch.algorithms.efm.polish import polish_model, polish_schedule
from fitmatch.algorithms.efm.problem import Problem, State
from fitmatch.algorithms.efm.result import EFMResult
from fitmatch.algorithms.efm_candidates import single_model_refine
from fitmatch.algorithms.view_proposals import (MAX_TILT, ViewProposals, detect_affine, fit_view_proposals,
                                                join_features)
from fitmatch.errors import InputError
from fitmatch.features import Features, detect, load_gray
from fitmatch.validation import check_seed, positive_float, positive_int, real_in_range

POLICIES = ("auto", "never", "always")


@dataclass(frozen=True)
class ImagePairResult:
    """Result of :func:`efm_images`.

    Attributes
    ----------
    result : EFMResult
        The returned stage's result; its matches index ``f1`` / ``f2``.
    f1, f2 : Features
        The plain SIFT features of the two images.
    policy : str
        The stage that produced ``result``: ``"plain"``, ``"views"`` or ``"view model"``
        (``"none"``: no stage found a model; ``result`` is then the last EFM run's).
    view_proposals : ViewProposals or None
        The view simulation of the last stage that ran one.
    timings : dict
        Seconds per stage: ``detect``, ``plain``, ``views`` (view detection, fit and the EFM run
        with proposals), ``view_model``; ``total`` (as ``EFMResult.timings``).
    view_tilt : float or None
        The largest tilt simulated for ``view_proposals`` (None: no view stage ran).
    """

    result: EFMResult
    f1: Features
    f2: Features
    policy: str
    view_proposals: ViewProposals | None = None
    timings: dict = field(default_factory=dict)
    view_tilt: float | None = None

    @property
    def seconds(self) -> dict:
        """Deprecated alias of :attr:`timings` (``seconds`` is a float, the whole call, on the
        other results)."""
        warnings.warn("ImagePairResult.seconds is deprecated: use .timings (the same dict)", DeprecationWarning,
                      stacklevel=2)
        return self.timings

    def model_index_for(self, points) -> int | None:
        """``result.model_index_for(points, f1)``: the model whose matches are nearest the given
        points of image 1 (see :meth:`EFMResult.model_index_for`); None without models."""
        return self.result.model_index_for(points, self.f1)


def view_model_result(res: EFMResult, f1: Features, f2: Features, H: np.ndarray, polish_radius: float = 2.0,
                      polish_start: float = 8.0) -> EFMResult:
    """``res`` replaced by one homography ``H`` polished on ``f1``/``f2`` and its optimal one-model
    matching at T (``res.parameters``; stage 3 of :func:`efm_images`); ``res`` itself when that
    matching has fewer than 4 matches. The energy is E1 of that state at ``res``'s T and β."""
    T = res.parameters["threshold"]
    P = Problem(f1, f2, T, res.parameters["label_cost"], res.parameters["smoothness"], 0)
    H = polish_model(P, np.asarray(H, float), polish_schedule(T, polish_radius * T, polish_start))
    best = single_model_refine(H, P.xy1, P.xy2, P.d1, P.d2, T, tree2=P.tree2)
    if best is None or len(best[2]) < 4:
        return res
    _, H, left, right = best
    H = np.asarray(H, float) / H[2, 2]
    ml = np.full(P.n1, -1, np.int64)
    ml[left] = right
    rho = P.rho(State(ml, np.where(ml >= 0, 0, -1), [H]))
    good = np.flatnonzero((ml >= 0) & (rho < T))
    lab = np.full(P.n1, -1, np.int64)
    lab[good] = 0
    e = P.energy(State(ml, lab, [H]), False)
    matches = np.stack([good, ml[good]], axis=1).astype(np.int64)
    fit_k, fit = res.parameters.get("final_refit") or 0.0, res.parameters.get("final_fit")
    refined = [final_homography(P, H, fit_k * T, fit) if fit_k > 0 else H.copy()]
    return replace(res, models=[H], refined_models=refined, matches=matches, labels=np.zeros(len(good), np.int64),
                   energy=e["energy"], energy_trace=list(res.energy_trace) + [{**e, "step": "view model",
                                                                              "accepted": True}])


#: keyword arguments ``efm_images`` passes on to :func:`fitmatch.efm`
EFM_KEYWORDS = frozenset(inspect.signature(efm).parameters) - {"f1", "f2", "threshold", "seed", "proposals",
                                                                 "proposal_run_only"}


def efm_images(image1, image2, *, threshold: float = 2.0, seed: int = 0, max_features: int = 8000,
               views: str = "auto", max_tilt: float = 2.0, fallback_tilt: float = 4.0, view_features: int = 4000,
               min_inliers: int = 25, **efm_kwargs) -> ImagePairResult:
    """Detect SIFT in two images and run EFM, escalating to view simulation only when needed.

    Parameters
    ----------
    image1, image2 : path or ndarray
    threshold : float, default 2.0
        EFM's T (px).
    seed : int, default 0
    max_features : int, default 8000
        Strongest SIFT features kept per image (0: all), as the CLI.
    views : {"auto", "never", "always"}, default "auto"
        ``"auto"``: the stages of the module docstring, each only when the previous returned no
        model; ``"never"``: stage 1 only; ``"always"``: stage 2 without stage 1.
    max_tilt : float in [1, 16], default 2.0
        Largest simulated tilt of stage 2 (:func:`fitmatch.detect_affine`).
    fallback_tilt : 0 or float in [1, 16], default 4.0
        Largest simulated tilt of stage 3 (ASIFT's range); 0 disables stage 3.
    view_features : int, default 4000
        SIFT ``nfeatures`` per simulated view.
    min_inliers : int >= 4, default 25
        Ratio matches a view model needs (:func:`fitmatch.algorithms.view_proposals.fit_view_proposals`).
    **efm_kwargs
        Passed to :func:`fitmatch.efm` (homographies; not ``proposals``); an unknown keyword is
        an ``InputError`` (before any detection, as every argument here).

    Returns
    -------
    ImagePairResult

    Examples
    --------
    A run on a generated pair is the module's example; every argument is checked before any
    detection:

    >>> import numpy as np
    >>> efm_images(np.zeros((64, 64), np.uint8), np.zeros((64, 64), np.uint8), views="sometimes")
    Traceback (most recent call last):
    ...
    fitmatch.errors.InputError: views must be one of ('auto', 'never', 'always'), got 'sometimes'
    """
    if views not in POLICIES:
        raise InputError(f"views must be one of {POLICIES}, got {views!r}")
    if "proposals" in efm_kwargs or efm_kwargs.get("model", "homography") != "homography":
        raise InputError("efm_images fits homographies and makes its own proposals (no proposals=, model=)")
    unknown = sorted(set(efm_kwargs) - EFM_KEYWORDS)
    if unknown:
        raise InputError(f"efm_kwargs: unknown efm() keyword(s) {unknown}; known: {sorted(EFM_KEYWORDS)}")
    T = positive_float(threshold, "threshold")
    seed = check_seed(seed)
    max_features = positive_int(max_features, "max_features", minimum=0)
    max_tilt = real_in_range(max_tilt, "max_tilt", low=1.0, high=MAX_TILT)
    fallback_tilt = real_in_range(fallback_tilt, "fallback_tilt", low=0.0, high=MAX_TILT)
    if 0 < fallback_tilt < 1:
        raise InputError(f"fallback_tilt must be 0 (no stage 3) or in [1, {MAX_TILT:g}], got {fallback_tilt!r}")
    view_features = positive_int(view_features, "view_features", minimum=0)
    min_inliers = positive_int(min_inliers, "min_inliers", minimum=4)
    sec = {}
    t0 = time.perf_counter()
    g1, g2 = load_gray(image1), load_gray(image2)
    f1, f2 = detect(g1, max_features), detect(g2, max_features)
    sec["detect"] = time.perf_counter() - t0
    res, vp, policy, view_tilt = None, None, "none", None
    if views != "always":
        t = time.perf_counter()
        res = efm(f1, f2, threshold=T, seed=seed, **efm_kwargs)
        sec["plain"] = time.perf_counter() - t
        if res.models or views == "never":
            policy = "plain" if res.models else "none"
    if policy == "none" and views != "never":
        t = time.perf_counter()
        a1 = a2 = None
        done = 0.0
        for level in view_tilt_levels(max_tilt):
            # the views of this tilt level only, joined with the lower levels' (the same features as
            # simulating all views up to it at once)
            n1 = detect_affine(g1, level, max_features=view_features, above_tilt=done)
            n2 = detect_affine(g2, level, max_features=view_features, above_tilt=done)
            a1, a2 = (n1, n2) if a1 is None else (join_features(a1, n1), join_features(a2, n2))
            done, view_tilt = level, level
            vp = fit_view_proposals(a1, a2, T, seed=seed, min_inliers=min_inliers)
            if vp.models and res is not None:
                # the runs without proposals are the plain call's: only the proposals' run is made, and
                # the lower energy of the two wins (the plain one if equal), as in one call with proposals
                with_views = efm(f1, f2, threshold=T, seed=seed, proposals=vp, proposal_run_only=True,
                                 **efm_kwargs)
                if with_views.energy < res.energy:
                    res = with_views
            elif vp.models:
                res = efm(f1, f2, threshold=T, seed=seed, proposals=vp, **efm_kwargs)
            if res is not None and res.models:
                break
        sec["views"] = time.perf_counter() - t
        if res is not None and res.models:
            policy = "views"
        elif fallback_tilt > 0 and views == "auto":
            t = time.perf_counter()
            if fallback_tilt > max_tilt:  # stage 2's views and the wider ones: all views up to fallback_tilt
                a1 = join_features(a1, detect_affine(g1, fallback_tilt, max_features=view_features, above_tilt=done))
                a2 = join_features(a2, detect_affine(g2, fallback_tilt, max_features=view_features, above_tilt=done))
                vp = fit_view_proposals(a1, a2, T, seed=seed, min_inliers=min_inliers)
                view_tilt = fallback_tilt
            if vp.models:
                res = view_model_result(res, f1, f2, vp.models[0])
                if res.models:
                    policy = "view model"
            sec["view_model"] = time.perf_counter() - t
    if res is None:  # views="always" with no view model: the plain run after all
        t = time.perf_counter()
        res = efm(f1, f2, threshold=T, seed=seed, **efm_kwargs)
        sec["plain"] = time.perf_counter() - t
        policy = "plain" if res.models else "none"
    sec["total"] = time.perf_counter() - t0
    return ImagePairResult(result=res, f1=f1, f2=f2, policy=policy, view_proposals=vp, timings=sec,
                           view_tilt=view_tilt)


def view_tilt_levels(max_tilt: float) -> list:
    """The tilt levels stage 2 of :func:`efm_images` simulates in turn: ``√2, 2, 2√2, …`` up to
    ``max_tilt`` (the tilts of :func:`fitmatch.detect_affine`; the first level also holds the image
    itself), or ``[max_tilt]`` below √2 (the image alone).

    >>> [round(t, 3) for t in view_tilt_levels(2.0)], view_tilt_levels(1.0)
    ([1.414, 2.0], [1.0])
    """
    levels, t = [], float(np.sqrt(2.0))
    while t <= max_tilt * (1 + 1e-9):
        levels.append(t)
        t *= float(np.sqrt(2.0))
    return levels or [float(max_tilt)]
