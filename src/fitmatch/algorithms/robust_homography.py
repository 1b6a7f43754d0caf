"""A robust homography estimator: pre-filter, consensus search with local optimisation, least-squares fit.

:func:`find_homography` is OpenCV-shaped (``H`` maps ``src`` to ``dst``, pixels, OpenCV's
array layouts and mask) and runs these stages, each also callable on its own:

1. :func:`prefilter` -- a crude consensus step (OpenCV's USAC) at a *loose* threshold,
   ``prefilter_factor * eps``, that only removes gross outliers.
2. :func:`kslack_stage` (optional, ``k=...``; off by default) -- K-slack
   (:func:`fitmatch.kslack` on :class:`fitmatch.Homography`) on the survivors. Section 2.3 of
   the K-slack paper: K-slack is best used after such a filter.
3. :func:`search_stage` -- the model of lowest truncated-quadratic (MSAC) cost among the
   stage-1/2 models and normalised-DLT fits of random samples of the survivors, each new
   best one locally optimised (DLT on its inliers at eps, while the cost drops); compiled.
4. :func:`restore` -- re-admit every original match within ``eps`` of that model and fit
   again on that set: by default least squares of the symmetric transfer error; also the
   maximum-likelihood (Gold Standard, Sampson) homography under Gaussian noise in both
   images (:mod:`fitmatch.geometry.homography_ml`, compiled Levenberg-Marquardt), MAGSAC++'s
   sigma-consensus polish, a Cauchy-robust fit, the L-infinity optimal model.
5. Optionally (``fallback_ratio > 0``) a consensus check: the same restoration from USAC's
   model at eps, returned instead when the main path ends with far fewer inliers.

Inlier test (``inlier_test``): by default OpenCV's, the one-way reprojection error
``||H src - dst|| <= eps``; ``"kslack"`` uses the K-slack residual (13) of the paper,
``max(|x' - x|, |y' - y|)`` with cheirality (:meth:`fitmatch.Homography.residuals`).

Examples
--------
>>> import numpy as np
>>> import fitmatch
>>> from fitmatch.algorithms.robust_homography import synthetic_pair
>>> src, dst, H_true, is_in = synthetic_pair(200, outlier_fraction=0.4, seed=1)
>>> H, mask, info = fitmatch.find_homography(src, dst, eps=2.0)
>>> H.shape, mask.dtype.name, bool(mask[is_in].mean() > 0.9), bool(mask[~is_in].mean() < 0.05)
((3, 3), 'bool', True, True)
>>> bool(info.max_residual <= 2.0)
True
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from fitmatch.algorithms.kslack import kslack, resolve_k
from fitmatch.engines.lp import KSlackLP
from fitmatch.engines.small_lp import OPTIMAL, minmax_lp
from fitmatch.errors import InputError, SolverError
from fitmatch.geometry.homography import (
    apply_homography,
    dlt_homography,
    is_degenerate_sample,
    normalize_scale,
    normalizing_transform,
    transfer_error,
)
from fitmatch.datasets.synthetic import planted_homography as synthetic_pair  # the test data of its examples
from fitmatch.geometry.homography_ml import (
    MAGSAC_K,
    consensus_search,
    msac_score,
    readmit_refit,
    refine_homography,
    robust_sigma,
    sampson_distances,
    sigma_consensus_homography,
)
from fitmatch.problems.homography import Homography
from fitmatch.results import Result
from fitmatch.validation import (as_float_array, as_points, check_seed, positive_float, positive_int, real_in_range,
                                 same_length)

#: Defaults of :func:`find_homography`, chosen by leave-pairs-out cross-validation in
#: ``benchmarks/robust_homography.py --cv``.
DEFAULT_K = None
DEFAULT_PREFILTER_FACTOR = 2.0
DEFAULT_SEARCH_HYPOTHESES = 300
DEFAULT_SEARCH_SAMPLE = 16
DEFAULT_SEARCH_THRESHOLD = 0.5
DEFAULT_SEARCH_KEEP = 1
DEFAULT_SEARCH_LO = 3
DEFAULT_REFINE = "symmetric"
DEFAULT_RESTORE_ROUNDS = 3
#: Cauchy scale of ``refine="robust-lsq"`` as a fraction of eps.
DEFAULT_CAUCHY_SCALE = 0.125
#: ``refine="sigma"``: residual (fraction of eps) where MAGSAC++ weights vanish.
DEFAULT_SIGMA_CUT = 0.5
#: find_homography's consensus check (see its ``fallback_ratio``); 0 = off.
DEFAULT_FALLBACK_RATIO = 0.0
DEFAULT_INLIER_TEST = "reprojection"
PREFILTER_METHODS = ("magsac", "accurate", "default")
REFINE_METHODS = ("ml", "symmetric", "sigma", "robust-lsq", "lsq", "linf", "linf+lsq", "none")
INLIER_TESTS = ("reprojection", "kslack")
#: Final fits whose restoration loop is compiled, with their refine_homography cost.
_COMPILED_REFITS = {"ml": "sampson", "symmetric": "symmetric"}


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class StageInfo(Result):
    """What one stage did.

    Attributes
    ----------
    name : str
        ``"prefilter"``, ``"kslack"``, ``"search"``, ``"restore"`` or ``"check"``.
    n_in, n_out : int
        Matches the stage received and kept.
    seconds : float
    n_lps : int
        LPs solved in the stage.
    note : str
        Why the stage was skipped or fell back, if it was ("" otherwise).
    """

    name: str
    n_in: int
    n_out: int
    seconds: float
    n_lps: int = 0
    note: str = ""


@dataclass(frozen=True)
class RobustHomographyInfo(Result):
    """The third return value of :func:`find_homography`.

    Attributes
    ----------
    stages : tuple of StageInfo
        ``prefilter``, ``kslack`` (``note`` "not run (k=None)" when skipped), ``search``,
        ``restore`` and, with ``fallback_ratio > 0``, ``check`` (USAC at eps and the
        restoration from its model), in order.
    n_lps : int
        LPs solved in all stages.
    n_inliers : int
    max_residual : float
        Largest inlier-test residual (px) over the returned inliers; ``<= eps`` by construction.
    rms_residual : float
        RMS one-way transfer error ``||H src - dst||`` (px) over the returned inliers.
    seconds : float
        Total wall time.
    path : str
        Where the restored model came from: ``"search"`` a sample of the consensus search,
        ``"prefilter"`` the pre-filter's model, ``"kslack"`` the K-slack model, ``"usac"``
        USAC's model at eps (the consensus check of ``fallback_ratio`` chose it).
    sigma : float
        Robust noise scale (px): ``sqrt(median(d^2) / (2 ln 2))`` over the inliers' Sampson
        distances ``d`` to H (:func:`fitmatch.geometry.homography_ml.robust_sigma`).
    params : dict
        The parameters used (eps, k, prefilter_factor, refine, ...).
    """

    stages: tuple
    n_lps: int
    n_inliers: int
    max_residual: float
    rms_residual: float
    seconds: float
    path: str = "search"
    sigma: float = float("nan")
    params: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """Plain-Python dict (JSON-ready)."""
        d = asdict(self)
        d["stages"] = [asdict(s) for s in self.stages]
        return d


@dataclass(frozen=True)
class StageResult(Result):
    """Result of one stage called on its own.

    Attributes
    ----------
    H : ndarray (3, 3) or None
        The stage's model (``H[2, 2] == 1``), None if it could not produce one.
    mask : ndarray of bool, shape (N,)
        Matches the stage keeps, over the caller's original data.
    info : StageInfo
    candidates : tuple of (H, origin)
        :func:`search_stage` only: its ``n_best`` models, best first, with where each came
        from (index into its ``starts``, -1 for a sample).
    """

    H: np.ndarray | None
    mask: np.ndarray
    info: StageInfo
    candidates: tuple = ()


# --------------------------------------------------------------------------- helpers
def homography_residuals(H: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The K-slack residual (13) ``max(|x'-x|, |y'-y|)`` (px) of :class:`fitmatch.Homography`.

    ``inf`` where cheirality fails: the point is not on the same side of H's vanishing
    line as the centroid of ``src`` (the problem's own convention).

    Examples
    --------
    >>> import numpy as np
    >>> H = np.array([[1., 0, 1], [0, 1, 0], [0, 0, 1]])
    >>> homography_residuals(H, np.array([[0., 0], [1, 1]]), np.array([[1., 0.5], [2, 1]]))
    array([0.5, 0. ])
    """
    depth = src @ H[2, :2] + H[2, 2]
    ref = src.mean(axis=0) @ H[2, :2] + H[2, 2]
    r = np.abs(apply_homography(H, src) - dst).max(axis=1)
    r[~(depth * np.sign(ref) > 0)] = np.inf
    return r


def _check_pairs(src, dst, eps):
    src = as_points(src, "src")
    dst = as_points(dst, "dst")
    same_length(src, dst, "src", "dst")
    eps = positive_float(eps, "eps")
    if len(src) < 4:
        raise InputError(f"src/dst need at least 4 correspondences for a homography, got {len(src)}")
    if is_degenerate_sample(src):
        raise InputError("src points are degenerate (all collinear or coincident): no homography is determined")
    if is_degenerate_sample(dst):
        raise InputError("dst points are degenerate (all collinear or coincident): no homography is determined")
    return src, dst, eps


def _check_mask(mask, n, name="mask"):
    if mask is None:
        return np.ones(n, bool)
    m = np.asarray(mask)
    if m.dtype != bool or m.shape != (n,):
        raise InputError(f"{name} must be a bool array of shape ({n},), got dtype {m.dtype} shape {m.shape}")
    return m.copy()


def _check_H(H, name="H", src=None, dst=None):
    H = as_float_array(H, name, shape=(3, 3))
    # conditioning in the data's normalised frames when given (translation and scale invariant)
    Hc = H if src is None else normalizing_transform(dst) @ H @ np.linalg.inv(normalizing_transform(src))
    if not np.linalg.cond(Hc) < 1e15:
        raise InputError(f"{name} is singular (condition number {np.linalg.cond(Hc):.3g})")
    return normalize_scale(H)


def _choice(value, name, allowed):
    if value not in allowed:
        raise InputError(f"{name} must be one of {allowed}, got {value!r}")
    return value


def _centroid(p: np.ndarray) -> np.ndarray:
    """The mean point, correctly rounded (the same for the points in any order)."""
    return np.array([math.fsum(p[:, 0]), math.fsum(p[:, 1])]) / len(p)


def _rms(H, src, dst):
    if len(src) == 0:
        return float("nan")
    d = np.linalg.norm(apply_homography(H, src) - dst, axis=1)
    return float(np.sqrt(np.mean(d ** 2)))


# --------------------------------------------------------------------------- stage 1
# OpenCV's USAC presets (score, local optimisation, LO iterations, LO sample size, final
# polisher, polisher iterations), as cv2.USAC_MAGSAC / USAC_ACCURATE / USAC_DEFAULT set them.
_USAC_PRESETS = {
    "magsac": ("SCORE_METHOD_MAGSAC", "LOCAL_OPTIM_SIGMA", 10, 50, "MAGSAC", 10),
    "accurate": ("SCORE_METHOD_MSAC", "LOCAL_OPTIM_GC", 10, 20, "LSQ_POLISHER", 3),
    "default": ("SCORE_METHOD_MSAC", "LOCAL_OPTIM_INNER_AND_ITER_LO", 10, 14, "LSQ_POLISHER", 3),
}


def _usac_params(method: str, threshold: float, seed: int, max_iters: int, confidence: float):
    import cv2

    p = cv2.UsacParams()
    p.threshold = float(threshold)
    p.randomGeneratorState = int(seed) % (2 ** 31)
    p.maxIterations = int(max_iters)
    p.confidence = float(confidence)
    p.sampler = cv2.SAMPLING_UNIFORM
    p.isParallel = False
    score, lo, lo_iters, lo_size, polisher, pol_iters = _USAC_PRESETS.get(method, _USAC_PRESETS["default"])
    p.score = getattr(cv2, score)
    p.loMethod = getattr(cv2, lo)
    p.loIterations = lo_iters
    p.loSampleSize = lo_size
    p.final_polisher = getattr(cv2, polisher)
    p.final_polisher_iterations = pol_iters
    return p


def prefilter(src, dst, eps: float = 2.0, *, factor: float = DEFAULT_PREFILTER_FACTOR, method: str = "magsac",
              seed: int = 0, max_iters: int = 10000, confidence: float = 0.999, validate: bool = True) -> StageResult:
    """Stage 1: remove gross outliers with OpenCV's USAC at the loose threshold ``factor * eps``.

    Parameters
    ----------
    src, dst : array_like, shape (N, 2)
        Matched pixel positions in image 1 and image 2.
    eps : float, default 2.0
        The final inlier tolerance (px); the filter keeps matches within ``factor * eps``.
    factor : float, default 2.0
        Looseness of the filter.
    method : {"magsac", "accurate", "default"}, default "magsac"
        USAC configuration (as ``cv2.USAC_MAGSAC`` / ``USAC_ACCURATE`` / ``USAC_DEFAULT``).
    seed : int, default 0
        USAC's random generator state: same seed, same result.
    max_iters : int, default 10000
    confidence : float, default 0.999
    validate : bool, default True
        False skips the input checks (for callers that have checked them already).

    Returns
    -------
    StageResult
        ``mask``: matches whose K-slack residual under USAC's model is ``<= factor * eps``
        (our own test, not OpenCV's mask); all True with ``H = None`` when USAC finds no model.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.robust_homography import prefilter, synthetic_pair
    >>> src, dst, H, is_in = synthetic_pair(150, outlier_fraction=0.5, seed=0)
    >>> r = prefilter(src, dst, eps=2.0)
    >>> bool(r.mask[is_in].all()), int(r.mask[~is_in].sum()) < 10
    (True, True)
    """
    import cv2

    if validate:
        src, dst, eps = _check_pairs(src, dst, eps)
        factor = positive_float(factor, "factor")
        _choice(method, "method", PREFILTER_METHODS)
        seed = check_seed(seed)
        max_iters = positive_int(max_iters, "max_iters")
        confidence = real_in_range(confidence, "confidence", low=0.0, high=1.0, low_open=True, high_open=True)
    thr = factor * eps
    t0 = time.perf_counter()
    params = _usac_params(method, thr, int(seed), max_iters, confidence)
    H, _ = cv2.findHomography(src.reshape(-1, 1, 2), dst.reshape(-1, 1, 2), params)
    note = ""
    if H is None or not np.all(np.isfinite(H)) or not np.linalg.cond(H) < 1e15:
        H, mask, note = None, np.ones(len(src), bool), "USAC found no model; all matches kept"
    else:
        H = normalize_scale(H)
        mask = homography_residuals(H, src, dst) <= thr
    info = StageInfo("prefilter", len(src), int(mask.sum()), time.perf_counter() - t0, 0, note)
    return StageResult(H, mask, info)


# --------------------------------------------------------------------------- stage 2
def kslack_stage(src, dst, eps: float = 2.0, *, k=DEFAULT_K, mask=None) -> StageResult:
    """Stage 2: K-slack (Algorithm 1) on the matches selected by ``mask``.

    Parameters
    ----------
    src, dst : array_like, shape (N, 2)
    eps : float, default 2.0
    k : float in (0, 1], int >= 1 or "all", default 0.1
        As for :func:`fitmatch.kslack`; a fraction refers to the number of selected matches.
    mask : bool array (N,), optional
        Matches to run on (default all), e.g. ``prefilter(...).mask``.

    Returns
    -------
    StageResult
        ``mask`` over the caller's N matches (False outside the input mask), ``H`` the
        model of the last LP: every kept match is within eps of it.

    Examples
    --------
    >>> from fitmatch.algorithms.robust_homography import kslack_stage, synthetic_pair
    >>> src, dst, H, is_in = synthetic_pair(60, outlier_fraction=0.1, seed=2)
    >>> r = kslack_stage(src, dst, eps=2.0, k=0.1)
    >>> bool(r.mask[is_in].mean() > 0.8), r.info.n_lps >= 1
    (True, True)
    """
    src, dst, eps = _check_pairs(src, dst, eps)
    sel = _check_mask(mask, len(src))
    idx = np.flatnonzero(sel)
    if isinstance(k, (int, np.integer)) and not isinstance(k, bool) and k > len(idx) >= 1:
        k = len(idx)  # an absolute K larger than the survivors: all of them (L1)
    t0 = time.perf_counter()
    res = kslack(Homography(src[idx], dst[idx], eps), k=k)
    out = np.zeros(len(src), bool)
    out[idx[np.asarray(res.inliers, bool)]] = True
    info = StageInfo("kslack", len(idx), int(out.sum()), time.perf_counter() - t0, int(res.n_lps))
    return StageResult(normalize_scale(np.asarray(res.model, float)), out, info)


# --------------------------------------------------------------------------- stage 3
def _one_slack_lp(src, dst, t):
    """One 1-slack LP (problem (10) with K = 1) of :class:`fitmatch.Homography` at tolerance t.

    Returns ``(objective, H)``; objective 0 <=> some H fits every datum within t. With K = 1
    the LP is ``min_w max(0, max_r A_r w - b_r)``: solved by the compiled min-max LP
    (:func:`fitmatch.engines.small_lp.minmax_lp`, 8 unknowns), whose certified optimum ``z``
    gives the objective ``max(0, z)``; the general K-slack LP engine only when it cannot
    certify one.
    """
    prob = Homography(src, dst, t)
    rows = prob.rows()
    x, z, status, _ = minmax_lp(rows.A.toarray(), rows.b, np.array([0, len(rows.b)]))
    if status[0] == OPTIMAL:
        obj, w = max(0.0, float(z[0])), x[0]
    else:
        lb, ub = prob.var_bounds()
        sol = KSlackLP(rows.A, rows.b, rows.owner, prob.n_data, k=1, lb=lb, ub=ub, threads=1).solve()
        obj, w = float(sol.objective), sol.w
    try:
        H = prob.model_from_vector(w)
    except InputError:
        H = None
    return obj, H


def linf_homography(src, dst, H0=None, *, tol: float = 1e-3, max_lps: int = 40):
    """The L-infinity optimal homography: minimise the largest K-slack residual (13).

    Bisection on the tolerance t (the residual is quasi-convex; Kahl & Hartley): t is
    achievable exactly when the 1-slack LP with tolerance t has optimum 0.

    Parameters
    ----------
    src, dst : array_like, shape (n, 2), n >= 4
    H0 : ndarray (3, 3), optional
        A starting model; its largest residual is the initial upper bound.
    tol : float, default 1e-3
        Stop when the bracket is narrower than ``tol`` px.
    max_lps : int, default 40

    Returns
    -------
    H : ndarray (3, 3)
        Model whose largest residual is within ``tol`` of the optimum.
    t : float
        Its largest residual (px).
    n_lps : int

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.robust_homography import linf_homography, homography_residuals
    >>> rng = np.random.default_rng(0)
    >>> src = rng.uniform(0, 500, (30, 2)); dst = src + [10, -5] + rng.uniform(-1, 1, (30, 2))
    >>> H, t, n = linf_homography(src, dst)
    >>> bool(t <= 1.0 + 1e-9), bool(abs(homography_residuals(H, src, dst).max() - t) < 1e-6)
    (True, True)
    """
    src, dst, _ = _check_pairs(src, dst, 1.0)
    tol = positive_float(tol, "tol")
    if H0 is None:
        H0 = dlt_homography(src, dst)
    H0 = _check_H(H0, "H0", src, dst)
    best_H, hi = H0, float(homography_residuals(H0, src, dst).max())
    lo, n_lps = 0.0, 0
    if not np.isfinite(hi):
        raise InputError("H0 violates cheirality on some matches: give a starting model that fits them")
    while hi - lo > tol and n_lps < max_lps:
        t = 0.5 * (lo + hi)
        obj, H = _one_slack_lp(src, dst, t)
        n_lps += 1
        if obj <= 1e-9 and H is not None:        # feasible at t
            r = float(homography_residuals(H, src, dst).max())
            if r < hi:                            # the LP's model may already beat t
                best_H, hi = H, r
            else:
                hi = t
        else:
            lo = t
    return best_H, float(homography_residuals(best_H, src, dst).max()), n_lps


def lsq_homography(src, dst, H0=None, *, loss: str = "linear", f_scale: float = 1.0,
                   max_nfev: int = 200) -> np.ndarray:
    """Least-squares polish of H on the symmetric transfer error.

    Minimises ``sum_i ||H p_i - q_i||^2 + ||H^-1 q_i - p_i||^2`` (px^2) over the 8 free
    entries of H (in Hartley-normalised coordinates, ``Hn[2, 2] = 1``) with
    ``scipy.optimize.least_squares`` (Levenberg-Marquardt), from ``H0`` (default: DLT).
    With ``loss="cauchy"`` (or ``"huber"``, ``"soft_l1"``) each residual coordinate r
    counts as ``f_scale^2 log(1 + (r / f_scale)^2)`` (or scipy's form of that loss),
    minimised by scipy's trust-region reflective solver. This cost is not convex: the
    start ``H0`` matters (a K-slack model is a better start than the plain least-squares fit).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.robust_homography import lsq_homography
    >>> rng = np.random.default_rng(0)
    >>> H = np.array([[1.1, 0.05, 3], [-0.02, 0.95, -4], [1e-4, 2e-4, 1]])
    >>> src = rng.uniform(0, 400, (50, 2))
    >>> dst = src @ H[:2, :2].T + H[:2, 2]; dst /= (src @ H[2, :2] + 1)[:, None]
    >>> bool(np.allclose(lsq_homography(src, dst), H, atol=1e-6))
    True
    """
    from scipy.optimize import least_squares

    src, dst, _ = _check_pairs(src, dst, 1.0)
    _choice(loss, "loss", ("linear", "cauchy", "huber", "soft_l1"))
    f_scale = positive_float(f_scale, "f_scale")
    H0 = dlt_homography(src, dst) if H0 is None else _check_H(H0, "H0", src, dst)
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    T1i, T2i = np.linalg.inv(T1), np.linalg.inv(T2)
    Hn0 = T2 @ H0 @ T1i
    if abs(Hn0[2, 2]) < 1e-8 * np.abs(Hn0).max():
        return H0
    Hn0 = Hn0 / Hn0[2, 2]

    def to_H(x):
        return T2i @ np.append(x, 1.0).reshape(3, 3) @ T1

    def fun(x):
        H = to_H(x)
        try:
            Hi = np.linalg.inv(H)
        except np.linalg.LinAlgError:
            return np.full(4 * len(src), 1e6)
        r = np.concatenate([(apply_homography(H, src) - dst).ravel(), (apply_homography(Hi, dst) - src).ravel()])
        r[~np.isfinite(r)] = 1e6
        return r

    x = Hn0.ravel()[:8]
    if loss == "linear":
        sol = least_squares(fun, x, method="lm", max_nfev=max_nfev * 9)
        x = sol.x
    else:
        sol = least_squares(fun, x, method="trf", loss=loss, f_scale=f_scale, max_nfev=max_nfev)
        x = sol.x
    H = normalize_scale(to_H(x))
    return H if np.all(np.isfinite(H)) else H0


def inlier_residuals(H: np.ndarray, src: np.ndarray, dst: np.ndarray, test: str = DEFAULT_INLIER_TEST) -> np.ndarray:
    """The residual an inlier test compares with eps (px).

    ``test="reprojection"``: OpenCV's, the one-way reprojection error ``||H src - dst||``
    (``inf`` where H sends a point to infinity). ``test="kslack"``: the K-slack residual (13)
    with cheirality, :func:`homography_residuals`.

    Examples
    --------
    >>> import numpy as np
    >>> H = np.array([[1., 0, 1], [0, 1, 0], [0, 0, 1]])
    >>> src, dst = np.array([[0., 0], [1, 1]]), np.array([[1.6, 0.8], [2, 1]])
    >>> inlier_residuals(H, src, dst).tolist(), inlier_residuals(H, src, dst, "kslack").tolist()
    ([1.0, 0.0], [0.8, 0.0])
    """
    _choice(test, "inlier_test", INLIER_TESTS)
    if test == "kslack":
        return homography_residuals(H, src, dst)
    return transfer_error(H, src, dst)


def _fit(src, dst, H, refine, eps, cauchy_scale, sigma_cut):
    """One refit of H on the inlier set (src, dst); returns (H, n_lps)."""
    n_lps = 0
    if "linf" in refine:
        H, _, n_lps = linf_homography(src, dst, H)
    if refine == "ml":
        H = refine_homography(src, dst, H, cost="sampson")
    elif refine == "symmetric":
        H = refine_homography(src, dst, H, cost="symmetric")
    elif refine == "sigma":
        H = sigma_consensus_homography(src, dst, H, sigma_cut * eps / MAGSAC_K, cost="transfer")
    elif refine == "robust-lsq":
        H = lsq_homography(src, dst, H, loss="cauchy", f_scale=cauchy_scale * eps)
    elif "lsq" in refine:
        H = lsq_homography(src, dst, H)
    return H, n_lps


def restore(src, dst, H, eps: float = 2.0, *, refine: str = DEFAULT_REFINE, rounds: int = DEFAULT_RESTORE_ROUNDS,
            cauchy_scale: float = DEFAULT_CAUCHY_SCALE, sigma_cut: float = DEFAULT_SIGMA_CUT,
            inlier_test: str = DEFAULT_INLIER_TEST, validate: bool = True) -> StageResult:
    """Stage 3: re-admit every match within ``eps`` of ``H``, fit on that set, report its inliers.

    Parameters
    ----------
    src, dst : array_like, shape (N, 2)
        All original matches.
    H : ndarray (3, 3)
        A model, e.g. from :func:`search_stage` or :func:`kslack_stage`.
    eps : float, default 2.0
    refine : {"ml", "symmetric", "sigma", "robust-lsq", "lsq", "linf", "linf+lsq", "none"}, default "symmetric"
        The final fit on the re-admitted set: ``"ml"`` the maximum-likelihood (Gold Standard)
        homography under Gaussian noise in both images, by the Sampson approximation
        (:func:`fitmatch.geometry.homography_ml.refine_homography`); ``"symmetric"`` least
        squares of the symmetric transfer error by the same compiled solver; ``"sigma"`` MAGSAC++'s
        sigma-consensus polish (weights vanish at ``sigma_cut * eps``;
        :func:`~fitmatch.geometry.homography_ml.sigma_consensus_homography`); ``"lsq"`` least
        squares of the symmetric transfer error (:func:`lsq_homography`); ``"robust-lsq"`` the
        same with a Cauchy loss of scale ``cauchy_scale * eps``; ``"linf"`` the L-infinity
        optimal model by the 1-slack LP (:func:`linf_homography`); ``"linf+lsq"`` the first
        then the polish; ``"none"`` no refit (``H`` kept).
    rounds : int, default 3
        Re-admit + fit rounds (each re-admits within eps of the previous fit); stops
        earlier when the re-admitted set repeats.
    cauchy_scale : float, default 0.125
        Scale of the Cauchy loss of ``"robust-lsq"``, as a fraction of eps.
    sigma_cut : float, default 0.5
        ``"sigma"``: residual (as a fraction of eps) beyond which MAGSAC++ weights are 0.
    inlier_test : {"reprojection", "kslack"}, default "reprojection"
        See :func:`inlier_residuals`.
    validate : bool, default True
        False skips the input checks (for callers that have checked src, dst, H and the
        options already, as :func:`find_homography` does).

    Returns
    -------
    StageResult
        ``H`` the final fit, ``mask`` the matches within eps of it (so every reported
        inlier fits the returned H). For ``"ml"`` and ``"symmetric"`` the whole loop runs
        compiled (:func:`fitmatch.geometry.homography_ml.readmit_refit`).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.robust_homography import restore, synthetic_pair
    >>> src, dst, H_true, is_in = synthetic_pair(100, outlier_fraction=0.3, seed=3)
    >>> r = restore(src, dst, H_true + 1e-6, eps=2.0)
    >>> bool(r.mask[is_in].mean() > 0.95), int(r.mask[~is_in].sum()) <= 2
    (True, True)
    """
    if validate:
        src, dst, eps = _check_pairs(src, dst, eps)
        H = _check_H(H, "H", src, dst)
        _choice(refine, "refine", REFINE_METHODS)
        _choice(inlier_test, "inlier_test", INLIER_TESTS)
        rounds = positive_int(rounds, "rounds")
        cauchy_scale = positive_float(cauchy_scale, "cauchy_scale")
        sigma_cut = positive_float(sigma_cut, "sigma_cut")
    t0 = time.perf_counter()
    if refine in _COMPILED_REFITS:  # the whole loop compiled (same rounds, tests and stopping rule)
        H, mask, _, ok = readmit_refit(src, dst, H, eps, rounds=rounds, cost=_COMPILED_REFITS[refine],
                                       inlier_test=inlier_test)
        note = "" if ok else f"only {int(mask.sum())} (or degenerate) matches within eps: no refit"
        return StageResult(H, mask, StageInfo("restore", len(src), int(mask.sum()), time.perf_counter() - t0, 0, note))
    mask = inlier_residuals(H, src, dst, inlier_test) <= eps
    n_lps, note = 0, ""
    seen = set()
    for _ in range(rounds if refine != "none" else 0):
        if mask.sum() < 4 or is_degenerate_sample(src[mask]) or is_degenerate_sample(dst[mask]):
            note = f"only {int(mask.sum())} (or degenerate) matches within eps: no refit"
            break
        seen.add(mask.tobytes())
        H, n = _fit(src[mask], dst[mask], H, refine, eps, cauchy_scale, sigma_cut)
        n_lps += n
        mask = inlier_residuals(H, src, dst, inlier_test) <= eps
        if mask.tobytes() in seen:
            break
    info = StageInfo("restore", len(src), int(mask.sum()), time.perf_counter() - t0, n_lps, note)
    return StageResult(H, mask, info)


def search_stage(src, dst, eps: float = 2.0, *, starts=(), pool=None, threshold: float = DEFAULT_SEARCH_THRESHOLD,
                 n_hypotheses: int = DEFAULT_SEARCH_HYPOTHESES, sample_size: int = DEFAULT_SEARCH_SAMPLE,
                 n_best: int = DEFAULT_SEARCH_KEEP, seed: int = 0, inlier_test: str = DEFAULT_INLIER_TEST,
                 lo_rounds: int = DEFAULT_SEARCH_LO, validate: bool = True) -> StageResult:
    """Local consensus search: the model of lowest MSAC cost among ``starts`` and DLT fits of samples of ``pool``.

    The truncated quadratic cost ``sum_i min(r_i^2, (threshold * eps)^2)`` (``r_i`` the
    reprojection error) is the negative log-likelihood of a Gaussian-inlier / uniform-outlier
    model up to constants; its minimiser is sought among the given models (e.g. USAC's) and
    ``n_hypotheses`` normalised-DLT fits of random ``sample_size``-subsets of ``pool`` (e.g. the
    pre-filter's survivors, mostly inliers). See
    :func:`fitmatch.geometry.homography_ml.consensus_search` (compiled).

    With ``lo_rounds > 0`` each sample model that beats the best so far is locally optimised
    first: refitted by the normalised DLT on every datum within ``eps`` of it, at most
    ``lo_rounds`` times, while its MSAC cost drops. ``validate=False`` skips the input checks
    (for callers that have checked them already).

    Returns
    -------
    StageResult
        ``H`` the winner, ``mask`` the matches within eps of it; ``info.note`` says whether a
        start (``"start i"``) or a sample won; ``candidates`` the ``n_best`` best models.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.robust_homography import search_stage, synthetic_pair
    >>> src, dst, H_true, is_in = synthetic_pair(150, outlier_fraction=0.3, seed=1)
    >>> r = search_stage(src, dst, 2.0, starts=[np.eye(3)])
    >>> bool(r.mask[is_in].mean() > 0.9), r.info.note
    (True, 'a sample won')
    """
    if validate:
        src, dst, eps = _check_pairs(src, dst, eps)
        threshold = positive_float(threshold, "threshold")
        n_hypotheses = positive_int(n_hypotheses, "n_hypotheses", minimum=0)
        sample_size = positive_int(sample_size, "sample_size", minimum=4)
        n_best = positive_int(n_best, "n_best")
        lo_rounds = positive_int(lo_rounds, "lo_rounds", minimum=0)
        sel = _check_mask(pool, len(src), "pool")
        starts = [_check_H(h, "starts") for h in starts]
    else:
        sel = np.ones(len(src), bool) if pool is None else pool
    t0 = time.perf_counter()
    Hs, _, origins = consensus_search(src, dst, threshold * eps, pool=sel,
                                      starts=starts, n_hypotheses=n_hypotheses,
                                      sample_size=sample_size, seed=seed, n_best=max(2, n_best),
                                      lo_rounds=lo_rounds, lo_threshold=eps)
    Hs, origins = Hs[:n_best], origins[:n_best]
    if not Hs:
        H, mask, note = None, np.zeros(len(src), bool), "no model"
    else:
        H = Hs[0]
        mask = inlier_residuals(H, src, dst, inlier_test) <= eps
        note = "a sample won" if origins[0] == -1 else f"start {origins[0]}"
    info = StageInfo("search", int(sel.sum()), int(mask.sum()), time.perf_counter() - t0, 0, note)
    return StageResult(H, mask, info, tuple(zip(Hs, origins)))


# --------------------------------------------------------------------------- all stages
def _opencv_layout(a) -> bool:
    return isinstance(a, np.ndarray) and a.ndim == 3 and a.shape[1:] == (1, 2)


def _flatten_points(a):
    """OpenCV's (N, 1, 2) layout (array or nested list) to (N, 2); anything else unchanged."""
    try:
        arr = np.asarray(a)
    except (TypeError, ValueError):
        return a
    return arr.reshape(-1, 2) if arr.ndim == 3 and arr.shape[1:] == (1, 2) else a


def find_homography(src, dst, eps: float = 2.0, *, k=DEFAULT_K, prefilter_factor: float = DEFAULT_PREFILTER_FACTOR,
                    prefilter_method: str = "magsac", search_hypotheses: int = DEFAULT_SEARCH_HYPOTHESES,
                    search_sample: int = DEFAULT_SEARCH_SAMPLE, search_threshold: float = DEFAULT_SEARCH_THRESHOLD,
                    search_keep: int = DEFAULT_SEARCH_KEEP, search_lo: int = DEFAULT_SEARCH_LO, refine: str = DEFAULT_REFINE, cauchy_scale: float = DEFAULT_CAUCHY_SCALE,
                    sigma_cut: float = DEFAULT_SIGMA_CUT, seed: int = 0, restore_rounds: int = DEFAULT_RESTORE_ROUNDS,
                    fallback_ratio: float = DEFAULT_FALLBACK_RATIO, inlier_test: str = DEFAULT_INLIER_TEST):
    """Robust homography from putative matches: USAC pre-filter, consensus search, least-squares fit.

    Parameters
    ----------
    src, dst : array_like, shape (N, 2) or (N, 1, 2)
        Matched pixel positions in image 1 and image 2 (N >= 4), any real dtype, arrays or
        nested lists (OpenCV's ``(N, 1, 2)`` layout too); not modified.
    eps : float, default 2.0
        Inlier tolerance (px); what it bounds is set by ``inlier_test``.
    k : float in (0, 1], int, "all" or None, default None
        K of the optional K-slack stage (a fraction of the matches that survive the
        pre-filter); None skips it (its model then is no candidate of the search).
    prefilter_factor : float, default 2.0
        The pre-filter keeps matches within ``prefilter_factor * eps`` of USAC's model.
    prefilter_method : {"magsac", "accurate", "default"}, default "magsac"
    search_hypotheses : int, default 300
        Random samples of the pre-filter's survivors tried by the consensus search
        (:func:`search_stage`); 0 scores the pre-filter's (and K-slack's) model only.
    search_sample : int, default 16
        Size of each sample (normalised DLT fit).
    search_threshold : float, default 0.5
        Truncation of the search's MSAC cost, as a multiple of eps.
    search_keep : int, default 1
        The search's best models that are each restored and refitted; the refitted model of
        lowest MSAC cost is returned.
    search_lo : int, default 3
        Local optimisation inside the search: each sample model that beats the best so far is
        refitted (normalised DLT) on every match within eps of it, at most ``search_lo`` times,
        while its MSAC cost drops (as LO-RANSAC); 0 scores the sample models as they are.
    refine : {"ml", "symmetric", "sigma", "robust-lsq", "lsq", "linf", "linf+lsq", "none"}, default "symmetric"
        The final fit on the restored inliers (see :func:`restore`): ``"symmetric"`` least
        squares of the symmetric transfer error, ``"ml"`` the Gold Standard (Sampson) fit.
    cauchy_scale : float, default 0.125
        Cauchy scale of ``"robust-lsq"`` as a fraction of eps.
    sigma_cut : float, default 0.5
        ``"sigma"``: where MAGSAC++ weights vanish, as a fraction of eps.
    seed : int, default 0
        Seeds the pre-filter's and the search's samplers; the result is a deterministic
        function of the inputs and the seed.
    restore_rounds : int, default 3
        Re-admit + fit rounds of the restoration (see :func:`restore`).
    fallback_ratio : float in [0, 1], default 0
        Consensus check (K-slack paper, sec. 2.3): the restoration is also run from USAC's
        model at the tight threshold ``eps``, and that result is returned instead when the main
        path ends with fewer than ``fallback_ratio`` times its inliers (``info.path ==
        "usac"``). 0 disables the check.
    inlier_test : {"reprojection", "kslack"}, default "reprojection"
        ``"reprojection"``: OpenCV's mask, one-way reprojection error ``||H src - dst|| <=
        eps``; ``"kslack"``: the K-slack residual (13) ``max(|dx|, |dy|) <= eps`` with
        cheirality (:func:`homography_residuals`). Used by every stage after the pre-filter.

    Returns
    -------
    H : ndarray (3, 3)
        Maps src to dst, ``H[2, 2] == 1``.
    mask : ndarray
        Inliers (original order): residual under ``H`` (``inlier_test``) ``<= eps``. Shape
        ``(N, 1)`` uint8 (1 = inlier) like ``cv2.findHomography`` when ``src`` came in OpenCV's
        ``(N, 1, 2)`` layout, else ``(N,)`` bool. May hold fewer than 4 (even 0) matches when
        nothing fits: check ``info.n_inliers``.
        Every stage runs on coordinates centred on each image's centroid, so a translation of
        the input changes nothing but ``H``'s translation; the mask is that of the returned
        ``H`` in the caller's pixels (a datum at a residual of exactly eps may flip by rounding).
    info : RobustHomographyInfo
        Per-stage counts, seconds and LPs, final max and RMS residual, noise scale.

    Raises
    ------
    InputError
        Malformed src/dst (shape, non-finite, fewer than 4, collinear), bad eps or options.

    Examples
    --------
    >>> import fitmatch
    >>> from fitmatch.algorithms.robust_homography import synthetic_pair
    >>> src, dst, H_true, is_in = synthetic_pair(120, outlier_fraction=0.6, seed=4)
    >>> H, mask, info = fitmatch.find_homography(src, dst)
    >>> [s.name for s in info.stages], info.path in ("search", "prefilter")
    (['prefilter', 'kslack', 'search', 'restore'], True)
    >>> bool((mask == is_in).mean() > 0.95), 0.3 < info.sigma < 0.6
    (True, True)
    >>> H2, mask2, _ = fitmatch.find_homography(src.reshape(-1, 1, 2).astype("float32"), dst.reshape(-1, 1, 2))
    >>> mask2.shape, mask2.dtype.name
    ((120, 1), 'uint8')
    """
    t0 = time.perf_counter()
    cv_layout = _opencv_layout(src)
    src, dst, eps = _check_pairs(_flatten_points(src), _flatten_points(dst), eps)
    _choice(refine, "refine", REFINE_METHODS)
    # every argument checked here under the caller's name (the stages name theirs differently)
    positive_float(prefilter_factor, "prefilter_factor")
    _choice(prefilter_method, "prefilter_method", PREFILTER_METHODS)
    seed = check_seed(seed)
    positive_int(restore_rounds, "restore_rounds")
    positive_float(cauchy_scale, "cauchy_scale")
    positive_float(sigma_cut, "sigma_cut")
    _choice(inlier_test, "inlier_test", INLIER_TESTS)
    fallback_ratio = positive_float(fallback_ratio, "fallback_ratio", allow_zero=True)
    if fallback_ratio > 1:
        raise InputError(f"fallback_ratio must be in [0, 1], got {fallback_ratio!r}")
    if k is not None:
        resolve_k(k, len(src))  # validate k now (a fraction refers to the pre-filter's survivors)
    search_hypotheses = positive_int(search_hypotheses, "search_hypotheses", minimum=0)
    search_sample = positive_int(search_sample, "search_sample", minimum=4)
    search_threshold = positive_float(search_threshold, "search_threshold")
    search_keep = positive_int(search_keep, "search_keep")
    search_lo = positive_int(search_lo, "search_lo", minimum=0)
    stages = []
    # every stage runs on centred coordinates (USAC works in float32: 8 px steps at 1e8 px);
    # the returned H is moved back to the caller's pixels (a translation changes nothing else)
    c1, c2 = _centroid(src), _centroid(dst)
    src0, dst0 = src, dst
    src, dst = src - c1, dst - c2

    s1 = prefilter(src, dst, eps, factor=prefilter_factor, method=prefilter_method, seed=seed, validate=False)
    stages.append(s1.info)

    survivors = s1.mask
    H2, note = None, ""
    if k is None:
        stages.append(StageInfo("kslack", int(survivors.sum()), 0, 0.0, 0, "not run (k=None)"))
    elif survivors.sum() >= 4 and not is_degenerate_sample(src[survivors]) and not is_degenerate_sample(dst[survivors]):
        try:
            s2 = kslack_stage(src, dst, eps, k=k, mask=survivors)
            stages.append(s2.info)
            if s2.mask.sum() >= 4:
                H2 = s2.H
            else:
                note = f"K-slack kept {int(s2.mask.sum())} matches"
        except SolverError as exc:  # the LP solver failed, or K-slack removed everything
            note = f"K-slack failed: {exc}"
            stages.append(StageInfo("kslack", int(survivors.sum()), 0, 0.0, 0, note))
    else:
        note = f"{int(survivors.sum())} (or degenerate) survivors: K-slack not run"
        stages.append(StageInfo("kslack", int(survivors.sum()), 0, 0.0, 0, note))

    starts = [h for h in (H2, s1.H) if h is not None]
    names = ["kslack", "prefilter"] if H2 is not None else ["prefilter"]
    if not starts:
        raise InputError("no homography found: the pre-filter found no model and K-slack could not run")
    s_search = search_stage(src, dst, eps, starts=starts, pool=survivors, threshold=search_threshold,
                            n_hypotheses=search_hypotheses, sample_size=search_sample, n_best=search_keep,
                            seed=seed, inlier_test=inlier_test, lo_rounds=search_lo, validate=False)
    stages.append(s_search.info)
    cands = list(s_search.candidates) or [(starts[0], 0)]
    # local optimisation of the best hypotheses: restore + refit each, keep the lowest MSAC cost
    t3 = time.perf_counter()
    best, lps = None, 0
    for j, (Hc, origin) in enumerate(cands):
        r = restore(src, dst, Hc, eps, refine=refine, rounds=restore_rounds, cauchy_scale=cauchy_scale,
                    sigma_cut=sigma_cut, inlier_test=inlier_test, validate=False)
        lps += r.info.n_lps
        cost = msac_score(r.H, src, dst, search_threshold * eps)
        if best is None or cost < best[0]:
            best = (cost, j, origin, r)
    _, j, origin, s3 = best
    path = "search" if origin == -1 else names[origin]
    info3 = StageInfo("restore", len(src), s3.info.n_out, time.perf_counter() - t3,
                      lps,
                      "; ".join(x for x in (s3.info.note, f"{len(cands)} candidates refitted, #{j} kept" if len(cands) > 1 else "",
                                            f"K-slack gave no model ({note})" if note else "") if x))
    stages.append(info3)

    H, mask = s3.H, s3.mask
    if fallback_ratio > 0:
        # the alternative: USAC at the tight threshold eps itself, then the same restoration
        t4 = time.perf_counter()
        s0 = prefilter(src, dst, eps, factor=1.0, method=prefilter_method, seed=seed)
        H0 = s0.H if s0.H is not None else s1.H
        if H0 is not None:
            s4 = restore(src, dst, H0, eps, refine=refine, rounds=restore_rounds, cauchy_scale=cauchy_scale,
                         sigma_cut=sigma_cut, inlier_test=inlier_test)
            take = s3.mask.sum() < fallback_ratio * s4.mask.sum()
            why = f"main path kept {int(s3.mask.sum())} < {fallback_ratio:g} x {int(s4.mask.sum())}"
            stages.append(StageInfo("check", len(src), s4.info.n_out, time.perf_counter() - t4, s4.info.n_lps,
                                    f"{why}: the restoration from USAC at eps is returned" if take else ""))
            if take:
                H, mask, path = s4.H, s4.mask, "usac"
    H = normalize_scale(np.array([[1.0, 0.0, c2[0]], [0.0, 1.0, c2[1]], [0.0, 0.0, 1.0]]) @ H
                        @ np.array([[1.0, 0.0, -c1[0]], [0.0, 1.0, -c1[1]], [0.0, 0.0, 1.0]]))
    # the mask and residuals of the returned pixel H (a datum exactly at eps can flip by rounding)
    src, dst = src0, dst0
    res = inlier_residuals(H, src, dst, inlier_test)
    mask = res <= eps
    sigma = robust_sigma(sampson_distances(H, src[mask], dst[mask])) if mask.sum() else float("nan")
    info = RobustHomographyInfo(
        stages=tuple(stages),
        n_lps=int(sum(s.n_lps for s in stages)),
        n_inliers=int(mask.sum()),
        max_residual=float(res[mask].max()) if mask.any() else float("nan"),
        rms_residual=_rms(H, src[mask], dst[mask]),
        seconds=time.perf_counter() - t0,
        path=path,
        sigma=sigma,
        params={"eps": eps, "k": k, "prefilter_factor": prefilter_factor, "prefilter_method": prefilter_method,
                "search_hypotheses": search_hypotheses, "search_sample": search_sample,
                "search_threshold": search_threshold, "search_keep": search_keep, "search_lo": search_lo, "refine": refine, "cauchy_scale": cauchy_scale,
                "sigma_cut": sigma_cut, "seed": seed, "restore_rounds": restore_rounds,
                "fallback_ratio": fallback_ratio, "inlier_test": inlier_test},
    )
    if cv_layout:
        return H, mask.astype(np.uint8).reshape(-1, 1), info
    return H, mask, info
