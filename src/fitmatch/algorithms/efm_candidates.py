"""Candidate matches and matching costs of the fit-&-match energies (Isack & Boykov, eqs. 1-2).

For a homography ``H`` (image 1 -> image 2) the matching score of left feature ``p`` and right
feature ``q`` is

    D_pq(H) = ||H p - q|| + ||H^-1 q - p|| + Q(p, q)                                    (2)

with the appearance penalty ``Q = 0`` when the angle between the (unit) descriptors is below
``pi/4`` and ``inf`` otherwise (:func:`fitmatch.features.appearance_ok`). Because every pair can
also go to the outlier model at cost ``T``, a pair with ``D_pq >= T`` is never better than the
outlier model; only pairs with ``D_pq < T`` need to be stored. Since ``D_pq >= ||H p - q||`` all
such pairs lie within distance ``T`` of ``H p``: they are found exactly with a k-d tree on the
right features (no approximation is involved unless ``max_per_left`` is set).

The sparse layout produced here is the one the assignment engine consumes
(:mod:`fitmatch.assignment`): for each model ``h`` three aligned 1-D arrays
``(left_idx, right_idx, cost)`` sorted by ``(left_idx, right_idx)``.

Examples
--------
>>> import numpy as np
>>> from fitmatch.algorithms.efm_candidates import model_candidates
>>> xy1 = np.array([[0., 0.], [10., 0.], [0., 10.]])
>>> xy2 = xy1 + [5., 0.]
>>> d = np.eye(3, 4)                        # unit descriptors, all mutually orthogonal
>>> H = np.array([[1., 0, 5], [0, 1, 0], [0, 0, 1]])
>>> l, r, c = model_candidates(H, xy1, xy2, d, d, threshold=2.0)
>>> l.tolist(), r.tolist(), c.round(6).tolist()
([0, 1, 2], [0, 1, 2], [0.0, 0.0, 0.0])
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from fitmatch.assignment import SparseAssignment
from fitmatch.geometry.homography import apply_homography
from fitmatch.geometry.ste_refine import refine_homography_ste

_EMPTY_I = np.zeros(0, np.int64)
_EMPTY_F = np.zeros(0, np.float64)


def pair_costs(H: np.ndarray, xy1: np.ndarray, xy2: np.ndarray, desc1: np.ndarray, desc2: np.ndarray,
               left_idx: np.ndarray, right_idx: np.ndarray, max_angle: float = np.pi / 4) -> np.ndarray:
    """``D_pq(H)`` (eq. 2, with Q) for the given pairs; ``inf`` where Q is infinite or H is singular.

    Examples
    --------
    >>> import numpy as np
    >>> xy = np.array([[0., 0.], [3., 4.]]); d = np.array([[1., 0.], [0., 1.]])
    >>> pair_costs(np.eye(3), xy, xy, d, d, np.array([0, 0]), np.array([0, 1])).tolist()
    [0.0, inf]
    """
    left_idx = np.asarray(left_idx, np.int64)
    right_idx = np.asarray(right_idx, np.int64)
    if len(left_idx) == 0:
        return _EMPTY_F.copy()
    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return np.full(len(left_idx), np.inf)
    p, q = xy1[left_idx], xy2[right_idx]
    fwd = np.linalg.norm(apply_homography(H, p) - q, axis=1)
    bwd = np.linalg.norm(apply_homography(Hinv, q) - p, axis=1)
    d = fwd + bwd
    cos = np.einsum("ij,ij->i", np.asarray(desc1[left_idx], np.float64), np.asarray(desc2[right_idx], np.float64))
    d[~(cos > np.cos(max_angle))] = np.inf
    d[~np.isfinite(d)] = np.inf
    return d


def model_candidates(H: np.ndarray, xy1: np.ndarray, xy2: np.ndarray, desc1: np.ndarray, desc2: np.ndarray,
                     threshold: float, *, tree2: cKDTree | None = None, max_per_left: int = 0,
                     left_subset: np.ndarray | None = None,
                     max_angle: float = np.pi / 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All pairs ``(p, q)`` with ``D_pq(H) < threshold`` (eq. 2 with Q).

    Parameters
    ----------
    H : ndarray (3, 3)
        Homography image 1 -> image 2.
    xy1, xy2 : ndarray (n1, 2), (n2, 2)
        Feature positions in pixels.
    desc1, desc2 : ndarray (n1, d), (n2, d)
        Unit descriptors.
    threshold : float
        The outlier cost ``T``; only pairs cheaper than it are returned.
    tree2 : scipy.spatial.cKDTree, optional
        A tree on ``xy2`` (built here when absent; pass one to reuse it across models).
    max_per_left : int, default 0
        Keep at most this many cheapest candidates per left feature (0: all). A candidate limit
        for very large images; it makes the candidate set (and the matching) an approximation.
    left_subset : ndarray of int, optional
        Only consider these left features (spatial gating); indices stay in the caller's order.
    max_angle : float, default pi/4
        Appearance gate of Q.

    Returns
    -------
    left_idx, right_idx : ndarray (k,) int64
    cost : ndarray (k,) float64
        Sorted by ``(left_idx, right_idx)``.

    Examples
    --------
    >>> import numpy as np
    >>> xy = np.array([[0., 0.], [1., 0.]]); d = np.array([[1., 0.], [1., 0.]])
    >>> l, r, c = model_candidates(np.eye(3), xy, xy, d, d, threshold=2.5)
    >>> list(zip(l.tolist(), r.tolist(), c.tolist()))
    [(0, 0, 0.0), (0, 1, 2.0), (1, 0, 2.0), (1, 1, 0.0)]
    """
    n1 = len(xy1)
    if n1 == 0 or len(xy2) == 0:
        return _EMPTY_I.copy(), _EMPTY_I.copy(), _EMPTY_F.copy()
    if tree2 is None:
        tree2 = cKDTree(xy2)
    rows = np.arange(n1) if left_subset is None else np.asarray(left_subset, np.int64)
    hp = apply_homography(H, xy1[rows])
    ok = np.isfinite(hp).all(axis=1) & (np.abs(hp) < 1e12).all(axis=1)
    rows, hp = rows[ok], hp[ok]
    if len(rows) == 0:
        return _EMPTY_I.copy(), _EMPTY_I.copy(), _EMPTY_F.copy()
    tree1 = cKDTree(hp)
    sdm = tree1.sparse_distance_matrix(tree2, float(threshold), output_type="ndarray")
    li = rows[sdm["i"].astype(np.int64)]
    ri = sdm["j"].astype(np.int64)
    c = pair_costs(H, xy1, xy2, desc1, desc2, li, ri, max_angle)
    keep = c < threshold
    return _sorted_capped(li[keep], ri[keep], c[keep], max_per_left)


def _sorted_capped(li, ri, c, max_per_left):
    """Candidates sorted by (left, right), at most ``max_per_left`` cheapest per left feature (0: all)."""
    if max_per_left and len(li):
        order = np.lexsort((c, li))
        li, ri, c = li[order], ri[order], c[order]
        start = np.r_[0, np.flatnonzero(np.diff(li)) + 1]
        rank = np.arange(len(li)) - np.repeat(start, np.diff(np.r_[start, len(li)]))
        sel = rank < max_per_left
        li, ri, c = li[sel], ri[sel], c[sel]
    order = np.lexsort((ri, li))
    return li[order], ri[order], c[order]


def all_model_candidates(models, xy1, xy2, desc1, desc2, threshold, *, max_per_left: int = 0,
                         left_subset=None, tree2: cKDTree | None = None):
    """:func:`model_candidates` for every model: list of ``(left_idx, right_idx, cost)``.

    Examples
    --------
    >>> import numpy as np
    >>> xy = np.array([[0., 0.], [5., 5.]]); d = np.eye(2)
    >>> out = all_model_candidates([np.eye(3)], xy, xy, d, d, 1.0)
    >>> [a.tolist() for a in out[0]]
    [[0, 1], [0, 1], [0.0, 0.0]]
    """
    if tree2 is None and len(xy2):
        tree2 = cKDTree(xy2)
    return [model_candidates(H, xy1, xy2, desc1, desc2, threshold, tree2=tree2,
                             max_per_left=max_per_left, left_subset=left_subset) for H in models]


def best_model_costs(per_model, n_models: int | None = None):
    """The LAP reduction of GAP (section 3.1.2): for each pair keep the cheapest model.

    Parameters
    ----------
    per_model : list of (left_idx, right_idx, cost)

    Returns
    -------
    left_idx, right_idx : ndarray int64
    cost : ndarray float64
    model : ndarray int64
        Index into ``per_model`` of the cheapest model of each pair (lowest index on ties).

    Examples
    --------
    >>> import numpy as np
    >>> a = (np.array([0, 1]), np.array([0, 1]), np.array([1.0, 0.5]))
    >>> b = (np.array([0]), np.array([0]), np.array([0.2]))
    >>> l, r, c, m = best_model_costs([a, b])
    >>> l.tolist(), r.tolist(), c.tolist(), m.tolist()
    ([0, 1], [0, 1], [0.2, 0.5], [1, 0])
    """
    if not per_model:
        return _EMPTY_I.copy(), _EMPTY_I.copy(), _EMPTY_F.copy(), _EMPTY_I.copy()
    li = np.concatenate([np.asarray(t[0], np.int64) for t in per_model])
    ri = np.concatenate([np.asarray(t[1], np.int64) for t in per_model])
    c = np.concatenate([np.asarray(t[2], np.float64) for t in per_model])
    m = np.concatenate([np.full(len(t[0]), h, np.int64) for h, t in enumerate(per_model)])
    if len(li) == 0:
        return li, ri, c, m
    order = np.lexsort((m, c, ri, li))
    li, ri, c, m = li[order], ri[order], c[order], m[order]
    first = np.r_[True, (np.diff(li) != 0) | (np.diff(ri) != 0)]
    return li[first], ri[first], c[first], m[first]


def single_model_refine(H0, xy1, xy2, desc1, desc2, threshold, max_iterations: int = 30, tree2=None,
                        max_nfev: int = 200):
    """Alternate the optimal one-model matching (balanced assignment with dummies and the outlier
    model at ``threshold``, :class:`fitmatch.assignment.SparseAssignment`) and an STE refit of the
    model on its matches, until the assignment objective stops decreasing.

    This is the section-4 ground-truth iteration, and block coordinate descent on E1 with one model.
    ``max_nfev`` bounds each LM refit (:func:`fitmatch.geometry.ste_refine.refine_homography_ste`).

    Returns
    -------
    objective : float
        Lowest balanced assignment cost reached.
    H : ndarray (3, 3)
        The model that gives it.
    left, right : ndarray of int
        Its matching.

    Examples
    --------
    >>> import numpy as np
    >>> xy = np.array([[0., 0.], [50., 0.], [0., 50.], [50., 50.], [25., 10.]])
    >>> d = np.eye(5)
    >>> obj, H, l, r = single_model_refine(np.eye(3), xy, xy + [0.4, 0.], d, d, 2.0)
    >>> l.tolist() == r.tolist() == [0, 1, 2, 3, 4]
    True
    """
    if tree2 is None:
        tree2 = cKDTree(xy2)
    H = np.asarray(H0, np.float64)
    best = None
    for _ in range(max_iterations):
        li, ri, c = model_candidates(H, xy1, xy2, desc1, desc2, threshold, tree2=tree2)
        a = SparseAssignment(len(xy1), len(xy2), li, ri, c, outlier_cost=threshold)
        obj = float(a.solve())
        if best is not None and obj >= best[0] - 1e-9 * max(1.0, abs(best[0])):
            break
        ml = np.asarray(a.match_left)
        p = np.flatnonzero(ml >= 0)
        best = (obj, H, p, ml[p])
        if len(p) < 4:
            break
        H_new = refine_homography_ste(H, xy1[p], xy2[ml[p]], max_nfev=max_nfev)
        if H_new is H:
            break
        H = H_new
    return best


# --------------------------------------------------------------------------------------------
# other model classes (fitmatch.models): their candidate search, with the appearance gate
# --------------------------------------------------------------------------------------------
def efm_pair_costs(model, theta: np.ndarray, xy1, xy2, desc1, desc2, left_idx, right_idx,
                   max_angle: float = np.pi / 4) -> np.ndarray:
    """``D_pq(θ)`` = the model class's cost of the pairs (px) + Q (``inf`` where Q is infinite).

    ``model`` is a :class:`fitmatch.models.base.Model`; homographies use :func:`pair_costs`
    (eq. 2), other classes their ``costs`` (fundamental matrices: the Sampson distance).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.models import get_model
    >>> F = np.array([[0., 0, 0], [0, 0, -1], [0, 1, 0]])        # y1 = y2
    >>> xy = np.array([[0., 0.], [9., 1.]]); d = np.array([[1., 0.], [0., 1.]])
    >>> efm_pair_costs(get_model("fundamental"), F, xy, xy, d, d, [0, 0], [0, 1]).round(4).tolist()
    [0.0, inf]
    """
    left_idx = np.asarray(left_idx, np.int64)
    right_idx = np.asarray(right_idx, np.int64)
    if model.name == "homography":
        return pair_costs(theta, xy1, xy2, desc1, desc2, left_idx, right_idx, max_angle)
    if len(left_idx) == 0:
        return _EMPTY_F.copy()
    d = np.asarray(model.costs([theta], xy1[left_idx], xy2[right_idx]), np.float64)[:, 0].copy()
    cos = np.einsum("ij,ij->i", np.asarray(desc1[left_idx], np.float64), np.asarray(desc2[right_idx], np.float64))
    d[~(cos > np.cos(max_angle))] = np.inf
    d[~np.isfinite(d)] = np.inf
    return d


def efm_model_candidates(model, models, xy1, xy2, desc1, desc2, threshold, *, max_per_left: int = 0,
                         tree2: cKDTree | None = None, stats: dict | None = None, max_angle: float = np.pi / 4):
    """Per model of ``models``: all pairs with ``D_pq < threshold`` as ``(left_idx, right_idx, cost)``.

    Homographies: :func:`all_model_candidates` (k-d tree around ``H p``). Other classes: the model
    class's ``candidates`` search (a superset of the pairs with cost below ``threshold``, e.g. the
    epipolar bands of :meth:`fitmatch.models.fundamental.FundamentalModel.candidates`), then the
    exact cost and the appearance gate. ``stats`` accumulates ``searched`` (pairs the search
    returned) and ``kept`` (candidates returned).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.models import get_model
    >>> F = np.array([[0., 0, 0], [0, 0, -1], [0, 1, 0]])        # y1 = y2
    >>> xy1 = np.array([[0., 0.], [5., 10.]]); xy2 = np.array([[40., 0.5], [7., 30.]])
    >>> d = np.ones((2, 4)) / 2
    >>> [(l.tolist(), r.tolist(), c.round(4).tolist()) for l, r, c in
    ...  efm_model_candidates(get_model("fundamental"), [F], xy1, xy2, d, d, 2.0)]
    [([0], [0], [0.3536])]
    """
    if model.name == "homography":
        out = all_model_candidates(models, xy1, xy2, desc1, desc2, threshold, max_per_left=max_per_left, tree2=tree2)
        if stats is not None:
            stats["kept"] = stats.get("kept", 0) + sum(len(t[0]) for t in out)
        return out
    out = []
    for theta in models:
        li, ri = model.candidates(theta, xy1, xy2, threshold)
        c = efm_pair_costs(model, theta, xy1, xy2, desc1, desc2, li, ri, max_angle)
        keep = c < threshold
        if stats is not None:
            stats["searched"] = stats.get("searched", 0) + len(li)
            stats["kept"] = stats.get("kept", 0) + int(keep.sum())
        out.append(_sorted_capped(li[keep], ri[keep], c[keep], max_per_left))
    return out
