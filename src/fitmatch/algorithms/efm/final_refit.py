"""The final refit of EFM's returned models: ``res.refined_models`` (``efm(..., final_refit=k, final_fit=...)``).

EFM's matches of a model are those whose symmetric transfer error (STE) is below ``T``: a sample
of the plane's error truncated at ``T``, and its models minimise the summed (unsquared) STE of
that sample. After the energy minimisation, each returned model can be re-estimated from a wider
one-model matching of all features (optimal one-to-one assignment at outlier cost ``radius``):

* ``"lsq"``: :func:`~fitmatch.algorithms.efm.polish.wide_refit` (the re-matching alternates with
  summed-STE refits, then one least-squares refit of the squared STE);
* ``"ml"``: the Gold Standard (maximum-likelihood under Gaussian noise in both images, Sampson
  approximation) fit on the matching at ``radius``, re-matched from each new fit until the matching
  repeats (:func:`ml_refit`);
* ``"ml-trim"``: the same, with the matches re-selected by a robust noise scale: those beyond
  ``sqrt(CHI2_2_Q99)`` (3.03) times ``sigma`` in Sampson distance are dropped before each fit
  (:func:`fitmatch.geometry.homography_ml.ml_homography`);
* ``"sigma"``: MAGSAC++'s sigma-consensus weighting of that matching (weights vanish at the
  one-way transfer error ``radius / 2``, the radius's one-image share).

Fundamental matrices have one final fit, :func:`final_fundamental`: the same re-matching in Sampson
distance, with a Levenberg–Marquardt fit of the squared Sampson error.
"""

from __future__ import annotations

import numpy as np

from fitmatch.algorithms.efm.polish import wide_refit
from fitmatch.algorithms.efm.problem import Problem
from fitmatch.algorithms.efm_candidates import efm_model_candidates, model_candidates
from fitmatch.assignment import SparseAssignment
from fitmatch.geometry.homography_ml import (
    CHI2_2_Q99,
    MAGSAC_K,
    ml_homography,
    refine_homography,
    sigma_consensus_homography,
)

#: The final fits of :func:`final_homography` (``efm(..., final_fit=...)``).
FINAL_FITS = ("lsq", "ml", "ml-trim", "sigma")
#: Chi-square (2 degrees of freedom) 0.99 bound on the Sampson distance, in units of sigma.
ML_TRIM = float(np.sqrt(CHI2_2_Q99))


def model_matching(P: Problem, H: np.ndarray, radius: float):
    """The optimal one-to-one matching of all features to the one model ``H`` (fixed) at outlier cost ``radius``.

    Candidates are the pairs with cost below ``radius`` (homographies: the symmetric transfer
    error; other classes of ``P.model``: their cost, e.g. the Sampson distance) that pass the
    appearance gate and ``P``'s ``descriptor_rank`` (:func:`~fitmatch.algorithms.efm_candidates.model_candidates`); the balanced
    assignment minimises ``Σ min(D, radius)`` over one-to-one matchings.

    Returns
    -------
    left, right : ndarray of int
        The matched pairs (left feature ``left[k]`` with right feature ``right[k]``).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.efm.problem import Problem
    >>> from fitmatch.datasets.synthetic import synthetic_pair
    >>> f1, f2, H, gt = synthetic_pair(n=150, seed=2, noise=0.5)
    >>> left, right = model_matching(Problem(f1, f2, 2.0, 20.0, 0.0, 0), H, 4.0)
    >>> true = set(map(tuple, gt.tolist()))
    >>> sum((int(a), int(b)) in true for a, b in zip(left, right)) >= 0.95 * len(gt)
    True
    """
    if P.model.name == "homography":
        li, ri, c = model_candidates(np.asarray(H, np.float64), P.xy1, P.xy2, P.d1, P.d2, radius, tree2=P.tree2)
    else:  # the model class's candidate search (fundamental matrices: the epipolar bands) and its cost
        li, ri, c = efm_model_candidates(P.model, [np.asarray(H, np.float64)], P.xy1, P.xy2, P.d1, P.d2, radius)[0]
    if P.ranked is not None:
        ok = P.rank_ok(li, ri)
        li, ri, c = li[ok], ri[ok], c[ok]
    a = SparseAssignment(P.n1, P.n2, li, ri, c, outlier_cost=radius)
    a.solve()
    ml = np.asarray(a.match_left)
    left = np.flatnonzero(ml >= 0)
    return left, ml[left]


def _rematch_until_repeat(P: Problem, M: np.ndarray, radius: float, rounds, min_matches: int, fit):
    """Match all features to ``M`` (:func:`model_matching`), refit ``M = fit(src, dst, M)`` on that
    matching, and repeat until the matching repeats, fewer than ``min_matches`` are matched, a fit
    is not finite, or ``rounds`` fits are done; the last finite model."""
    seen = set()
    for _ in range(max(1, int(rounds))):
        li, ri = model_matching(P, M, radius)
        key = li.tobytes() + ri.tobytes()
        if len(li) < min_matches or key in seen:
            break
        seen.add(key)
        G = fit(P.xy1[li], P.xy2[ri], M)
        if not np.all(np.isfinite(G)):
            break
        M = G
    return M


def ml_refit(P: Problem, H: np.ndarray, radius: float, *, trim: float | None = None, weighting: str = "ml",
             rounds: int = 5) -> np.ndarray:
    """``H`` re-fitted on its one-model matching at ``radius``, re-matched from each new fit.

    Each round matches all features to the current model (:func:`model_matching`) and fits on
    that matching: ``weighting="ml"`` the Gold Standard (Sampson) fit, with ``trim`` dropping the
    matches beyond ``trim`` robust sigmas (:func:`~fitmatch.geometry.homography_ml.ml_homography`);
    ``"sigma"`` MAGSAC++'s sigma-consensus weights, vanishing at one-way transfer error
    ``radius / 2``. Stops when the matching repeats (at most ``rounds`` fits). ``H`` itself when
    fewer than 4 matches are found. Normalised to ``H[2, 2] = 1``.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.efm.problem import Problem
    >>> from fitmatch.datasets.synthetic import synthetic_pair
    >>> from fitmatch.geometry.homography import apply_homography
    >>> f1, f2, H, gt = synthetic_pair(n=150, seed=2, noise=0.8)
    >>> P = Problem(f1, f2, 2.0, 20.0, 0.0, 0)
    >>> start = np.array([[1., 0, 1.5], [0, 1, -1.0], [0, 0, 1]]) @ H      # 1.8 px off
    >>> G = ml_refit(P, start, 6.0, trim=ML_TRIM)
    >>> p = f1.xy[gt[:, 0]]
    >>> bool(np.median(np.linalg.norm(apply_homography(G, p) - apply_homography(H, p), axis=1)) < 0.3)
    True
    """
    def fit(src, dst, H):
        if weighting == "sigma":
            G = sigma_consensus_homography(src, dst, H, 0.5 * radius / MAGSAC_K, cost="transfer")
        elif trim is None:
            G = refine_homography(src, dst, H, cost="sampson")
        else:
            G = ml_homography(src, dst, H, trim=trim)[0]
        return np.asarray(G, float) / G[2, 2]

    return _rematch_until_repeat(P, np.asarray(H, float) / H[2, 2], radius, rounds, 4, fit)


def final_homography(P: Problem, H: np.ndarray, radius: float, fit: str = "lsq") -> np.ndarray:
    """One returned model's final refit from its one-model matching at ``radius`` (px, STE).

    ``fit`` is one of :data:`FINAL_FITS` (see the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.efm.problem import Problem
    >>> from fitmatch.datasets.synthetic import synthetic_pair
    >>> f1, f2, H, gt = synthetic_pair(n=150, seed=2, noise=0.5)
    >>> from fitmatch.geometry.homography import apply_homography
    >>> P, p = Problem(f1, f2, 2.0, 20.0, 0.0, 0), f1.xy[gt[:, 0]]
    >>> def off(G):                                     # median distance to the true mapping (px)
    ...     return np.median(np.linalg.norm(apply_homography(G, p) - apply_homography(H, p), axis=1))
    >>> [bool(off(final_homography(P, H, 4.0, f)) < 0.2) for f in FINAL_FITS]
    [True, True, True, True]
    """
    if fit == "lsq":
        return wide_refit(P, H, radius)
    if fit == "ml":
        return ml_refit(P, H, radius)
    if fit == "ml-trim":
        return ml_refit(P, H, radius, trim=ML_TRIM)
    if fit == "sigma":
        return ml_refit(P, H, radius, weighting="sigma")
    raise ValueError(f"unknown final fit {fit!r}; expected one of {FINAL_FITS}")


def final_fundamental(P: Problem, F: np.ndarray, radius: float, rounds: int = 5) -> np.ndarray:
    """A fundamental matrix re-fitted on its one-model matching at ``radius`` (px, Sampson), re-matched
    from each new fit until the matching repeats (at most ``rounds`` fits).

    Each round matches all features to the current ``F`` (:func:`model_matching` with the model
    class of ``P``) and refits F on that matching by Levenberg–Marquardt on the squared Sampson
    error (:func:`fitmatch.models.fundamental.refine_fundamental`, which keeps the start unless
    the summed Sampson distance drops). ``F`` itself when fewer than 8 matches are found.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.efm.problem import Problem
    >>> from fitmatch import Features
    >>> from fitmatch.datasets.synthetic import planted_motions
    >>> from fitmatch.models.fundamental import eight_point, sampson_distance
    >>> src, dst, lab, Fs = planted_motions(seed=0, n_motions=1, per_motion=80, n_outliers=20, noise=0.3)
    >>> d = np.abs(np.random.default_rng(0).normal(size=(len(src), 16)))
    >>> d /= np.linalg.norm(d, axis=1, keepdims=True)        # true pairs share a descriptor
    >>> P = Problem(Features(src, d), Features(dst, d), 1.5, 20.0, 0.0, 0, model="fundamental")
    >>> p, q = src[lab == 1][:20], dst[lab == 1][:20]
    >>> start = eight_point(p, q + np.random.default_rng(1).normal(0, 6.0, (20, 2)))   # 1.2 px off
    >>> def med(F):
    ...     return np.median(sampson_distance([F], src[lab == 1], dst[lab == 1]))
    >>> bool(med(start) > 1.0), bool(med(final_fundamental(P, start, 6.0)) < 0.5)
    (True, True)
    """
    return _rematch_until_repeat(P, np.asarray(F, float), radius, rounds, 8,
                                 lambda src, dst, F: np.asarray(P.model.refine(F, src, dst), float))
