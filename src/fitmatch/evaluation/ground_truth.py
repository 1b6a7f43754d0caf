"""Ground-truth matching of Isack & Boykov, section 4.

For each pair of corresponding regions (the whole images for a single plane) and a starting
homography, the optimal one-to-one matching of the features inside the regions is the assignment
problem (14) with the matching score ``D_pq`` of eq. (2) (geometric error + appearance penalty Q),
balanced with dummy features of cost ``T`` and made robust with an occlusion model of cost ``T``
(Fig. 4): exactly the problem :class:`fitmatch.assignment.SparseAssignment` solves. The
homography is then re-estimated on the matched features (summed symmetric transfer error,
:func:`fitmatch.geometry.ste_refine.refine_homography_ste`) and the two steps alternate until
the objective stops decreasing. The procedure is repeated from several perturbed starts and the
run with the lowest objective is kept.

Examples
--------
>>> import numpy as np
>>> from fitmatch.features import Features
>>> from fitmatch.evaluation.ground_truth import ground_truth
>>> rng = np.random.default_rng(1)
>>> xy1 = rng.uniform(0, 300, (60, 2)); H = np.array([[1., 0.02, 4.], [0.01, 1., -3.], [0., 0., 1.]])
>>> from fitmatch.geometry.homography import apply_homography
>>> xy2 = apply_homography(H, xy1) + rng.normal(0, 0.2, (60, 2))
>>> d = rng.normal(size=(60, 16)); d /= np.linalg.norm(d, axis=1, keepdims=True)
>>> H0 = H + [[0, 0, 0.4], [0, 0, -0.3], [0, 0, 0]]     # a start 0.5 px off
>>> gt = ground_truth(Features(xy1, d), Features(xy2, d), [H0], threshold=2.0, n_restarts=3)
>>> len(gt.matches), bool(np.all(gt.matches[:, 0] == gt.matches[:, 1]))
(60, True)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fitmatch.algorithms.efm_candidates import single_model_refine
from fitmatch.errors import InputError
from fitmatch.geometry.homography import apply_homography, dlt_homography
from fitmatch.validation import positive_float, positive_int


@dataclass(frozen=True)
class GroundTruth:
    """Ground-truth matching and models.

    Attributes
    ----------
    matches : ndarray (P, 2) int64
        ``(p, q)`` indices into the left / right features, sorted by p.
    labels : ndarray (P,) int64
        Region (model) of each match.
    models : list of ndarray (3, 3)
        The refined homography of each region (image 1 -> image 2).
    objective : list of float
        Lowest objective of (14) (with dummies and the occlusion model) per region.
    restart_objectives : list of list of float
        The final objective of every restart, per region.
    """

    matches: np.ndarray
    labels: np.ndarray
    models: list
    objective: list
    restart_objectives: list = field(default_factory=list)


def _perturbed_start(H: np.ndarray, xy1: np.ndarray, sigma: float, rng) -> np.ndarray:
    """H moved by shifting the images of the region's bounding-box corners by N(0, sigma^2) px."""
    lo, hi = xy1.min(axis=0), xy1.max(axis=0)
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    moved = apply_homography(H, corners) + rng.normal(0.0, sigma, (4, 2))
    try:
        return dlt_homography(corners, moved)
    except InputError:
        return H


def _solve_region(H0, xy1, xy2, d1, d2, T, max_iterations):
    return single_model_refine(H0, xy1, xy2, d1, d2, T, max_iterations)


def ground_truth(f1, f2, initial_models, threshold: float = 2.0, regions=None, n_restarts: int = 5,
                 seed: int = 0, max_iterations: int = 30, start_sigma=None) -> GroundTruth:
    """Ground-truth matching by the section-4 procedure.

    Parameters
    ----------
    f1, f2 : Features
        All features of the left and right image.
    initial_models : list of ndarray (3, 3)
        One starting homography per region (e.g. Oxford Graffiti's ``H1toNp``).
    threshold : float, default 2.0
        ``T``: the dummy / occlusion cost, and the largest accepted matching score.
    regions : list of (mask1, mask2), optional
        Boolean masks over f1 / f2 selecting each region's features; ``None``: one region, the
        whole images.
    n_restarts : int, default 5
        Runs per region; the first starts from the given model, the others from perturbed ones.
    seed : int, default 0
        Seeds the perturbations.
    max_iterations : int, default 30
        Re-matching / re-fitting rounds per run.
    start_sigma : float or sequence of float, optional
        Perturbation (pixels, applied to the images of the region's corners); default ``T / 2``.
        A sequence is cycled over the perturbed restarts (restart ``r >= 1`` uses
        ``start_sigma[(r - 1) % len(start_sigma)]``): wider starts from the same given model.

    Returns
    -------
    GroundTruth

    Examples
    --------
    >>> from fitmatch.algorithms.efm import synthetic_pair
    >>> f1, f2, H, gt = synthetic_pair(n=60, seed=0)          # 50 true matches
    >>> g = ground_truth(f1, f2, [H], threshold=2.0, n_restarts=2)
    >>> sorted(map(tuple, g.matches.tolist())) == sorted(map(tuple, gt.tolist())), len(g.models)
    (True, 1)
    """
    T = positive_float(threshold, "threshold")
    positive_int(n_restarts, "n_restarts")
    positive_int(max_iterations, "max_iterations")
    if f1.descriptors.shape[1] != f2.descriptors.shape[1]:
        raise InputError(f"descriptor sizes differ: {f1.descriptors.shape[1]} and {f2.descriptors.shape[1]}")
    models0 = [np.asarray(H, np.float64) for H in initial_models]
    if any(H.shape != (3, 3) or not np.all(np.isfinite(H)) for H in models0):
        raise InputError("initial_models must be finite 3x3 arrays")
    if regions is None:
        if len(models0) != 1:
            raise InputError(f"without regions exactly one initial model is needed, got {len(models0)}")
        regions = [(np.ones(len(f1), bool), np.ones(len(f2), bool))]
    if len(regions) != len(models0):
        raise InputError(f"regions ({len(regions)}) and initial_models ({len(models0)}) differ in number")
    if start_sigma is None:
        sigmas = [0.5 * T]
    elif np.ndim(start_sigma) == 0:
        sigmas = [positive_float(start_sigma, "start_sigma")]
    else:
        sigmas = [positive_float(x, "start_sigma") for x in start_sigma]
        if not sigmas:
            raise InputError("start_sigma must not be an empty sequence")
    rng = np.random.default_rng(seed)
    all_p, all_q, all_lab, all_cost, models, objs, restart_objs = [], [], [], [], [], [], []
    for k, ((m1, m2), H0) in enumerate(zip(regions, models0)):
        i1 = np.flatnonzero(np.asarray(m1, bool))
        i2 = np.flatnonzero(np.asarray(m2, bool))
        xy1, xy2 = f1.xy[i1], f2.xy[i2]
        d1, d2 = f1.descriptors[i1], f2.descriptors[i2]
        runs = []
        for r in range(n_restarts):
            start = H0 if r == 0 else _perturbed_start(H0, xy1 if len(xy1) else np.zeros((1, 2)),
                                                       sigmas[(r - 1) % len(sigmas)], rng)
            if len(xy1) == 0 or len(xy2) == 0:
                runs.append((T * max(len(xy1), len(xy2)), H0, np.zeros(0, int), np.zeros(0, int)))
                continue
            runs.append(_solve_region(start, xy1, xy2, d1, d2, T, max_iterations))
        restart_objs.append([float(rr[0]) for rr in runs])
        obj, H, p, q = min(runs, key=lambda rr: rr[0])
        models.append(H)
        objs.append(float(obj))
        gp, gq_ = i1[p], i2[q]
        from fitmatch.geometry.homography import symmetric_transfer_error
        all_cost.append(symmetric_transfer_error(H, f1.xy[gp], f2.xy[gq_]) if len(gp) else np.zeros(0))
        all_p.append(gp)
        all_q.append(gq_)
        all_lab.append(np.full(len(gp), k, np.int64))
    p = np.concatenate(all_p).astype(np.int64)
    q = np.concatenate(all_q).astype(np.int64)
    lab = np.concatenate(all_lab).astype(np.int64)
    cost = np.concatenate(all_cost)
    # overlapping regions: one match per feature, the cheapest kept
    order = np.argsort(cost, kind="stable")
    seen_l, seen_r, keep = set(), set(), []
    for i in order:
        if p[i] in seen_l or q[i] in seen_r:
            continue
        seen_l.add(p[i]); seen_r.add(q[i]); keep.append(i)
    keep = np.array(sorted(keep, key=lambda i: p[i]), dtype=np.int64)
    matches = np.stack([p[keep], q[keep]], axis=1) if len(keep) else np.zeros((0, 2), np.int64)
    return GroundTruth(matches=matches, labels=lab[keep] if len(keep) else np.zeros(0, np.int64),
                       models=models, objective=objs, restart_objectives=restart_objs)
