"""The polish stage of EFM1: proposals from the SBR matches polished on all features."""

from __future__ import annotations

import numpy as np

from fitmatch.algorithms.efm.problem import Problem
from fitmatch.geometry.graph import delaunay_edges
from fitmatch.algorithms.efm_candidates import candidate_left_count, model_candidates, single_model_refine
from fitmatch.geometry.homography import apply_homography, symmetric_transfer_error
from fitmatch.models.homography import inlier_dlt_refine, refit_homography, sample_homographies, transfer_cost_matrix


def polish_schedule(T: float, radius: float, start_radius: float | None = None) -> list:
    """The outlier-cost radii (px) of the polish stage's graduated re-fitting, loosest first.

    Without ``start_radius`` (or when it is not above ``radius``): ``[radius, T]`` (``[T]`` if
    ``radius <= T``), the single loose stage. Otherwise the radii halve from ``start_radius``
    while they stay above ``radius``, then ``radius`` and ``T``: a proposal a few pixels off a
    plane over most of its extent is first pulled onto the plane with a wide radius, then
    tightened step by step (graduated, like a continuation in the threshold).

    Examples
    --------
    >>> polish_schedule(1.0, 2.0)
    [2.0, 1.0]
    >>> polish_schedule(1.0, 2.0, start_radius=8.0)
    [8.0, 4.0, 2.0, 1.0]
    >>> polish_schedule(2.0, 4.0, start_radius=8.0), polish_schedule(3.0, 6.0, start_radius=8.0)
    ([8.0, 4.0, 2.0], [8.0, 6.0, 3.0])
    >>> polish_schedule(5.0, 10.0, start_radius=8.0)
    [10.0, 5.0]
    """
    radii = []
    if start_radius is not None and start_radius > radius:
        r = float(start_radius)
        while r > radius * (1 + 1e-9):
            radii.append(r)
            r /= 2.0
    if radius > T:
        radii.append(float(radius))
    radii.append(float(T))
    return radii


def polished_proposals(P: Problem, src: np.ndarray, dst: np.ndarray, n_samples: int, n_keep: int,
                       radius: float, rng: np.random.Generator, n_score: int = 30, loose_iterations: int = 10,
                       refine_iterations: int = 10, max_nfev: int = 20, *, start_radius: float | None = None,
                       exclusive: bool = False, sample_threshold: float | None = None) -> list:
    """Proposals for LS-GAP's label set, polished on all features (the "seed" stage of EFM1).

    1. ``n_samples`` random minimal samples of the SBR matches ``src -> dst`` (local sampling on
       their Delaunay graph, as PEARL), each polished by 2 rounds of inlier DLT at ``T``;
    2. the ``n_score`` proposals with most SBR matches within ``radius`` (STE, px) are scored by
       the number of *all* left features with a candidate ``D < radius`` (appearance gate
       included); the ``n_keep`` best (distinct, in score order) are kept;
    3. each is polished by the section-4 alternation of re-matching (one-model balanced assignment
       over all features with dummies) and re-fitting (LM on the symmetric transfer error),
       :func:`single_model_refine`, with the outlier costs of :func:`polish_schedule`: by
       default first ``radius`` (at most ``loose_iterations`` rounds), then ``T`` (at most
       ``refine_iterations``); with ``start_radius`` the loose stage is graduated
       (``start_radius``, halved while above ``radius``, then ``radius``; each at most
       ``loose_iterations`` rounds). Each LM refit is bounded by ``max_nfev`` (the outer
       alternation continues the descent).
       A ranked proposal that maps the SBR left points to within ``radius`` (median) of a model
       already polished is skipped (it would polish to the same plane), so the stage polishes
       at most ``n_keep`` distinct planes and usually far fewer proposals than ``n_score``.

    With ``exclusive`` the ranking is sequential (a RANSAC cascade): after each polished model,
    the SBR matches within ``radius`` (STE) of it and the left features with a candidate within
    ``radius`` of it no longer count in the two supports of step 2, and the remaining proposals
    are ranked again, so the next polished proposal is on a plane the kept ones do not explain.
    Polishing itself still uses all features.

    The result only enlarges the label set searched by LS-GAP; the energy is always evaluated
    at the user's ``T`` and ``β``, so this stage cannot raise E1.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.efm import Problem, polished_proposals, synthetic_pair
    >>> from fitmatch.features import match_ratio
    >>> from fitmatch.geometry.homography import transfer_error
    >>> f1, f2, H, gt = synthetic_pair(n=150, seed=4, noise=0.2)
    >>> P = Problem(f1, f2, 1.0, 20.0, 0.0, 0)     # T = 1 px, β = 20
    >>> m = match_ratio(f1, f2, 0.8)
    >>> out = polished_proposals(P, f1.xy[m[:, 0]], f2.xy[m[:, 1]], 60, 2, 2.0, np.random.default_rng(0),
    ...                          start_radius=8.0, exclusive=True)
    >>> len(out) >= 1, bool(np.median(transfer_error(out[0], f1.xy[gt[:, 0]], f2.xy[gt[:, 1]])) < 0.3)
    (True, True)
    """
    if n_keep <= 0 or len(src) < 4:
        return []
    props = sample_homographies(src, dst, n_samples, rng, edges=delaunay_edges(src, duplicates="qhull"))
    if not props:
        return []
    props = inlier_dlt_refine(props, src, dst, P.T if sample_threshold is None else sample_threshold, iterations=2)
    D = transfer_cost_matrix(props, src, dst, cap=10.0 * radius)
    sbr_in = D < radius                      # (m SBR matches, k proposals)
    radii = polish_schedule(P.T, radius, start_radius)
    explained_sbr = np.zeros(len(src), bool)
    explained = np.zeros(P.n1, bool)
    left_of: dict = {}                       # proposal -> left features (their number) with a candidate D < radius
    tried: set = set()
    out: list = []

    def ranking():
        sbr_support = (sbr_in & ~explained_sbr[:, None]).sum(axis=0) if exclusive else sbr_in.sum(axis=0)
        order = [h for h in np.argsort(-sbr_support, kind="stable") if h not in tried][:n_score]
        full = []
        for h in order:
            if not exclusive:  # only the number of left features with a candidate is needed
                if h not in left_of:
                    left_of[h] = candidate_left_count(props[h], P.xy1, P.xy2, P.d1, P.d2, radius, tree2=P.tree2,
                                                      max_per_left=P.max_candidates)
                full.append(left_of[h])
                continue
            if h not in left_of:
                li, _, _ = model_candidates(props[h], P.xy1, P.xy2, P.d1, P.d2, radius, tree2=P.tree2,
                                            max_per_left=P.max_candidates)
                left_of[h] = np.unique(li)
            full.append(np.count_nonzero(~explained[left_of[h]]))
        return [order[i] for i in np.argsort(-np.asarray(full), kind="stable")]

    ranked = ranking()
    while len(out) < n_keep and ranked:
        h = ranked.pop(0)
        tried.add(h)
        H = props[h]
        # a proposal that maps the SBR left points to within `radius` of an already polished
        # model (median) would polish to the same plane: skip it instead of polishing it again
        if out and min(median_map_distance(H, G, src) for G in out) < radius:
            continue
        H = polish_model(P, H, radii, loose_iterations=loose_iterations, refine_iterations=refine_iterations,
                         max_nfev=max_nfev)
        if any(np.allclose(H, G, rtol=1e-6, atol=1e-6) for G in out):
            continue
        out.append(H)
        if exclusive and len(out) < n_keep:
            li, _, _ = model_candidates(H, P.xy1, P.xy2, P.d1, P.d2, radius, tree2=P.tree2,
                                        max_per_left=P.max_candidates)
            explained[li] = True
            with np.errstate(all="ignore"):
                explained_sbr |= symmetric_transfer_error(H, src, dst) < radius
            ranked = ranking()
    return out


def polish_model(P: Problem, H: np.ndarray, radii, *, loose_iterations: int = 10, refine_iterations: int = 10,
                 max_nfev: int = 20) -> np.ndarray:
    """One proposal polished on all features: :func:`single_model_refine` at each outlier cost of
    ``radii`` (loosest first; at most ``loose_iterations`` rounds each, ``refine_iterations`` at
    the last), normalised to ``H[2, 2] = 1``. Deterministic."""
    for r in radii:
        H = single_model_refine(H, P.xy1, P.xy2, P.d1, P.d2, r, tree2=P.tree2, max_nfev=max_nfev,
                                max_iterations=refine_iterations if r == radii[-1] else loose_iterations)[1]
    return np.asarray(H, float) / H[2, 2]


def wide_refit(P: Problem, H: np.ndarray, radius: float, max_nfev: int = 200) -> np.ndarray:
    """``H`` re-estimated from a wider one-model matching (the final refit of :func:`fitmatch.efm`).

    The one-model re-matching of :func:`single_model_refine` from ``H`` at outlier cost ``radius``
    (optimal one-to-one assignment over all features alternated with summed-STE refits), then a
    least-squares refit (:func:`refit_homography`, squared symmetric transfer error) on its
    matches. Deterministic; ``H`` itself when fewer than 4 matches are found. Normalised to
    ``H[2, 2] = 1``.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.efm.problem import Problem
    >>> from fitmatch.datasets.synthetic import synthetic_pair
    >>> from fitmatch.geometry.homography import apply_homography
    >>> f1, f2, H, gt = synthetic_pair(n=150, seed=2, noise=0.8)
    >>> P = Problem(f1, f2, 2.0, 20.0, 0.0, 0)
    >>> start = np.array([[1., 0, 1.5], [0, 1, -1.0], [0, 0, 1]]) @ H      # 1.8 px off
    >>> p = f1.xy[gt[:, 0]]
    >>> bool(np.median(np.linalg.norm(apply_homography(wide_refit(P, start, 4.0), p) - apply_homography(H, p), axis=1)) < 0.3)
    True
    """
    r = single_model_refine(H, P.xy1, P.xy2, P.d1, P.d2, radius, tree2=P.tree2)
    if r is None or len(r[2]) < 4:
        return np.asarray(H, float) / H[2, 2]
    _, Hk, li, ri = r
    G = refit_homography(np.asarray(Hk, float), P.xy1[li], P.xy2[ri], max_nfev=max_nfev)
    return np.asarray(G, float) / G[2, 2]


def overlap_points(P: Problem, G: np.ndarray) -> np.ndarray:
    """The left features that ``G`` maps into the bounding box of the right features (all of them
    if fewer than 4 do): where two models of image 1 -> image 2 can be compared."""
    with np.errstate(all="ignore"):
        q = apply_homography(G, P.xy1)
    lo, hi = P.xy2.min(axis=0), P.xy2.max(axis=0)
    inside = np.all((q >= lo) & (q <= hi), axis=1)
    return P.xy1[inside] if np.count_nonzero(inside) >= 4 else P.xy1


def median_map_distance(H: np.ndarray, G: np.ndarray, pts: np.ndarray) -> float:
    """Median over ``pts`` of ``||H p - G p||`` (px; ``inf`` where a point maps to infinity)."""
    with np.errstate(all="ignore"):
        d = np.linalg.norm(apply_homography(H, pts) - apply_homography(G, pts), axis=1)
    d[~np.isfinite(d)] = np.inf
    return float(np.median(d))
