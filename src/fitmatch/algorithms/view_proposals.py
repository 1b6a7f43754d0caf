"""Homography proposals from affine view simulation (ASIFT-style), for wide viewpoints.

SIFT is invariant to similarity transforms only. Past ≈ 50° of viewpoint change (Oxford
Graffiti 1→5 / 1→6) too few of its matches are correct for any sampler to land near the plane.
Simulating the tilts of a camera before detection (Morel & Yu's
ASIFT, here OpenCV's ``cv2.AffineFeature`` around SIFT) gives features that match across such
changes; a sequential robust fit of their ratio matches gives a few homographies.

These homographies are *proposals* only: :func:`fitmatch.efm` (``proposals=``) polishes them on
the ordinary SIFT features (one-model assignment and STE refits, as its other polished
proposals) and LS-GAP adds one only where it lowers E1 at the user's threshold and label cost.
So the features that are matched, the energy and the ground truth of the evaluation stay those
of plain SIFT; view simulation only widens the search.

Examples
--------
>>> import numpy as np
>>> from fitmatch.algorithms.view_proposals import view_proposals
>>> from fitmatch.datasets.synthetic import textured_plane_pair
>>> img1, img2, H = textured_plane_pair(seed=0)
>>> vp = view_proposals(img1, img2, max_tilt=1.0)
>>> len(vp.models) >= 1
True
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from fitmatch.errors import InputError
from fitmatch.features import Features, features_from_keypoints, load_gray, match_ratio, sift_params
from fitmatch.geometry.homography import apply_homography
from fitmatch.results import Result
from fitmatch.validation import check_seed, check_work, fraction, positive_float, positive_int, real_in_range


@dataclass
class ViewProposals(Result):
    """Result of :func:`view_proposals`.

    Attributes
    ----------
    models : list of ndarray (3, 3)
        Homographies image 1 -> image 2 (``H[2, 2] = 1``), strongest first.
    inliers : list of int
        Ratio matches of the simulated-view features within the fitting threshold of each
        model (removed before the next model is fitted).
    n_features : tuple of int
        Simulated-view features of image 1 and image 2.
    n_matches : int
        Their ratio matches.
    degenerate : int
        1 if the sequence stopped at a singular fit (not returned), else 0.
    timings : dict
        Seconds spent in ``"detect"``, ``"match"`` and ``"fit"``.
    """

    models: list = field(default_factory=list)
    inliers: list = field(default_factory=list)
    n_features: tuple = (0, 0)
    n_matches: int = 0
    degenerate: int = 0
    timings: dict = field(default_factory=dict)


def detect_affine(image, max_tilt: float = 2.0, rotate_step: float = 72.0, max_features: int = 0,
                  contrast_threshold: float = 0.04, above_tilt: float = 0.0) -> Features:
    """SIFT on simulated affine views of an image (``cv2.AffineFeature``), in original pixels.

    The views are the tilts ``t = 1, √2, 2, …, max_tilt`` (``t = 1/cos`` of the simulated
    latitude) at longitudes in steps of ``rotate_step / t`` degrees; their keypoints are mapped
    back to the original image. The same point is usually found in several views, so positions
    repeat. Sorted by position (then descriptor) so that the result does not depend on the
    order OpenCV's parallel loop returns the views in.

    Parameters
    ----------
    image : path or ndarray
        As :func:`fitmatch.detect`.
    max_tilt : float in [1, 16], default 2.0
        Largest simulated tilt (below √2: no simulation, plain SIFT). Tilt 2 simulates a
        60° latitude. The views number ``1 + Σ_t ceil(180 t / rotate_step)`` over the tilts
        (10 at 2, 18 at 2√2), and the time and feature count grow about with them. Tilts above
        a quarter of the image's shorter side are not simulated (those views would be a few
        pixels wide).
    rotate_step : float in (0, 180], default 72.0
        Longitude step at tilt 1 (degrees), OpenCV's ``rotateStepBase``. Together with
        ``max_tilt`` it sets the number of views, at most ``MAX_VIEWS`` (128): a call asking
        for more is refused up front.
    max_features : int >= 0, default 0
        SIFT's ``nfeatures`` per view (0: all).
    contrast_threshold : float in [0, 1], default 0.04
    above_tilt : float in [0, 16], default 0
        Simulate only the views of tilt above ``above_tilt`` (0: all views, including the image
        itself). Each view is detected on its own, so the views up to a tilt ``t`` and those
        above it, joined by :func:`join_features`, are the features of all views:
        ``join_features(detect_affine(im, 2), detect_affine(im, 4, above_tilt=2))`` equals
        ``detect_affine(im, 4)`` without simulating the first views twice.

    Returns
    -------
    Features
        L2-normalised descriptors, as :func:`fitmatch.detect`.

    Raises
    ------
    InputError
        A bad image (as :func:`fitmatch.detect`), a parameter out of its range, or more than
        ``MAX_VIEWS`` views.

    Examples
    --------
    >>> from fitmatch.datasets.synthetic import textured_plane_pair
    >>> img1, _, _ = textured_plane_pair(seed=0, shape=(120, 160))
    >>> f = detect_affine(img1, max_tilt=2.0, max_features=50)
    >>> f.descriptors.shape[1], bool(len(f) > 50), bool(np.all(f.xy >= -1) and np.all(f.xy[:, 0] <= 161))
    (128, True, True)
    """
    import cv2

    max_tilt, rotate_step = check_view_params(max_tilt, rotate_step)
    above_tilt = real_in_range(above_tilt, "above_tilt", low=0.0, high=MAX_TILT)
    nfeatures, contrast = sift_params(max_features, contrast_threshold)
    gray = load_gray(image)
    sift = cv2.SIFT_create(nfeatures=nfeatures, contrastThreshold=contrast)
    max_tilt = min(max_tilt, min(gray.shape) / 4.0)
    tilts, rolls = _view_params(max_tilt, rotate_step)
    keep = [k for k, t in enumerate(tilts) if t > above_tilt * (1 + 1e-9)]
    if not keep:
        return Features(np.zeros((0, 2)), np.zeros((0, 128), np.float32), gray.shape[:2])
    if len(tilts) == 1:   # no tilted view: plain SIFT
        kps, desc = sift.detectAndCompute(gray, None)
    else:
        af = cv2.AffineFeature_create(sift)
        af.setViewParams([tilts[k] for k in keep], [rolls[k] for k in keep])
        kps, desc = af.detectAndCompute(gray, None)
    return join_features(features_from_keypoints(kps, desc, gray.shape[:2]))


def join_features(*features: Features) -> Features:
    """The features of several :func:`detect_affine` calls on one image as one set, in its order
    (by position, then descriptor), so that the result does not depend on the order of the views."""
    xy = np.concatenate([f.xy for f in features])
    desc = np.concatenate([f.descriptors for f in features])
    order = np.lexsort(tuple(desc.T[::-1]) + (xy[:, 1], xy[:, 0]))
    return Features(np.ascontiguousarray(xy[order]), np.ascontiguousarray(desc[order]), features[0].image_shape)


#: Most simulated views :func:`detect_affine` accepts (ASIFT's own setting, tilts up to 4√2 at
#: a 72° step, has 42; the time grows about linearly with the views).
MAX_VIEWS = 128
#: Largest ``max_tilt`` accepted (an 86° latitude).
MAX_TILT = 16.0


def check_view_params(max_tilt, rotate_step) -> tuple[float, float]:
    """Validated ``(max_tilt, rotate_step)``; refuses a view count above ``MAX_VIEWS``."""
    max_tilt = real_in_range(max_tilt, "max_tilt", low=1.0, high=MAX_TILT)
    rotate_step = real_in_range(rotate_step, "rotate_step", low=0.0, high=180.0, low_open=True)
    n_views = 1.0
    t = np.sqrt(2.0)
    while t <= max_tilt * (1 + 1e-9):
        n_views += np.ceil(180.0 * t / rotate_step - 1e-9)
        t *= np.sqrt(2.0)
    check_work(n_views, MAX_VIEWS, "the number of simulated views (set by max_tilt and rotate_step)",
               "raise rotate_step or lower max_tilt")
    return max_tilt, rotate_step


def _view_params(max_tilt: float, rotate_step: float):
    """(tilts, rolls) of every simulated view, as ``AffineFeature.setViewParams`` takes them."""
    tilts, rolls = [1.0], [0.0]
    k = 1
    while np.sqrt(2.0) ** k <= max_tilt * (1 + 1e-9):
        t = float(np.sqrt(2.0) ** k)
        step = rotate_step / t
        for j in range(int(np.ceil(180.0 / step - 1e-9))):
            tilts.append(t)
            rolls.append(float(j * step))
        k += 1
    return tilts, rolls


def view_proposals(image1, image2, threshold: float = 2.0, *, max_tilt: float = 2.0, sbr: float = 0.8,
                   max_models: int = 3, min_inliers: int = 25, fit_threshold: float | None = None,
                   seed: int = 0, max_features: int = 0) -> ViewProposals:
    """Up to ``max_models`` homographies from the ratio matches of simulated-view features.

    Both images are detected with :func:`detect_affine`; their ratio (``sbr``) matches are
    fitted sequentially with OpenCV's ``USAC_MAGSAC`` at ``fit_threshold`` (default ``2·T``):
    after each model its inliers, and every match within 3 times that threshold of it, are
    removed and the next is fitted on the rest, until a model has fewer than ``min_inliers``
    inliers.

    Parameters
    ----------
    image1, image2 : path or ndarray
    threshold : float > 0, default 2.0
        EFM's T (px); sets the default fitting threshold.
    max_tilt : float in [1, 16], default 2.0
        See :func:`detect_affine` (at most ``MAX_VIEWS`` views).
    sbr : float in (0, 1], default 0.8
    max_models : int >= 0, default 3
    min_inliers : int >= 4, default 25
        A model with fewer simulated-view inliers ends the sequence.
    fit_threshold : float, optional
        MAGSAC's threshold (px), default ``2 · threshold``.
    seed : int, default 0
        Seeds MAGSAC's sampling.
    max_features : int, default 0
        SIFT's ``nfeatures`` per view.

    Returns
    -------
    ViewProposals
        Possibly without models (too few matches, e.g. on tiny or blank images).

    Raises
    ------
    InputError
        A bad image (as :func:`fitmatch.detect`, naming ``image1`` / ``image2``) or a parameter
        out of its range, before any detection.

    Examples
    --------
    >>> from fitmatch.datasets.synthetic import textured_plane_pair
    >>> img1, img2, H = textured_plane_pair(seed=0, shape=(240, 320), tilt_deg=40)
    >>> vp = view_proposals(img1, img2, max_features=300)
    >>> len(vp.models) >= 1, vp.models[0].shape
    (True, (3, 3))
    """
    check_view_params(max_tilt, 72.0)
    sift_params(max_features, 0.04)
    _check_fit_args(threshold, sbr, max_models, min_inliers, fit_threshold, 3.0, seed)
    timings = {}
    t0 = time.perf_counter()
    g1, g2 = load_gray(image1, "image1"), load_gray(image2, "image2")
    a1 = detect_affine(g1, max_tilt, max_features=max_features)
    a2 = detect_affine(g2, max_tilt, max_features=max_features)
    timings["detect"] = time.perf_counter() - t0
    out = fit_view_proposals(a1, a2, threshold, sbr=sbr, max_models=max_models, min_inliers=min_inliers,
                             fit_threshold=fit_threshold, seed=seed)
    out.timings = {**timings, **out.timings}
    return out


def _check_fit_args(threshold, sbr, max_models, min_inliers, fit_threshold, clear_factor, seed):
    """Validated (fit threshold, sbr, max_models, min_inliers, clear_factor, seed)."""
    T = positive_float(threshold, "threshold")
    thr = 2.0 * T if fit_threshold is None else positive_float(fit_threshold, "fit_threshold")
    return (thr, fraction(sbr, "sbr"), positive_int(max_models, "max_models", minimum=0),
            positive_int(min_inliers, "min_inliers", minimum=4), positive_float(clear_factor, "clear_factor"),
            check_seed(seed))


def fit_view_proposals(a1: Features, a2: Features, threshold: float = 2.0, *, sbr: float = 0.8, max_models: int = 3,
                       min_inliers: int = 25, fit_threshold: float | None = None, clear_factor: float = 3.0,
                       seed: int = 0) -> ViewProposals:
    """The matching and sequential fitting of :func:`view_proposals`, on features already detected
    (:func:`detect_affine`), e.g. to fit with several seeds after one detection."""
    import cv2

    for f, nm in ((a1, "a1"), (a2, "a2")):
        if not isinstance(f, Features):
            raise InputError(f"{nm} must be a Features (detect_affine's result), got {type(f).__name__}")
    thr, sbr, max_models, min_inliers, clear_factor, seed = _check_fit_args(
        threshold, sbr, max_models, min_inliers, fit_threshold, clear_factor, seed)
    timings = {}
    t0 = time.perf_counter()
    m = match_ratio(a1, a2, sbr) if len(a1) and len(a2) >= 2 else np.zeros((0, 2), np.int64)
    timings["match"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = ViewProposals(n_features=(len(a1), len(a2)), n_matches=len(m), timings=timings)
    src = a1.xy[m[:, 0]].astype(np.float32)
    dst = a2.xy[m[:, 1]].astype(np.float32)
    params = cv2.UsacParams()
    params.sampler = cv2.SAMPLING_UNIFORM
    params.score = cv2.SCORE_METHOD_MAGSAC
    params.loMethod = cv2.LOCAL_OPTIM_SIGMA
    params.threshold = float(thr)
    params.confidence = 0.999
    params.maxIterations = 10000
    params.randomGeneratorState = seed % (2 ** 31)
    while len(out.models) < max_models and len(src) >= max(min_inliers, 4):
        H, mask = cv2.findHomography(src, dst, params=params)
        if H is None or mask is None:
            break
        inl = mask.ravel().astype(bool)
        if inl.sum() < min_inliers or not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
            break
        sv = np.linalg.svd(H / H[2, 2], compute_uv=False)
        if sv[-1] < 1e-8 * sv[0]:  # a degenerate fit (measured: CMP LePoint1's second model): stop here
            out.degenerate += 1
            break
        out.models.append(np.asarray(H, np.float64) / H[2, 2])
        out.inliers.append(int(inl.sum()))
        # remove the plane's matches out to `clear_factor` times the threshold: the ones just outside
        # it (a tilted plane's simulated-view matches are a few px off) would otherwise be fitted
        # next as a near-copy of this plane
        with np.errstate(all="ignore"):
            err = np.linalg.norm(apply_homography(out.models[-1], src.astype(np.float64)) - dst, axis=1)
        keep = ~inl & ~(err < clear_factor * thr)
        src, dst = src[keep], dst[keep]
    timings["fit"] = time.perf_counter() - t0
    return out
