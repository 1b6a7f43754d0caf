"""Deterministic proposals drawn from a labelling for PEARL's restarts
(:func:`fitmatch.algorithms.pearl.pearl`, ``cluster_splits=True``).

A model that has absorbed two objects moving differently is one label over two image regions.
:func:`cluster_proposals` cuts each model's matches into two spatial clusters (:func:`two_means`)
and fits a model on each; the restart's expansion decides which ones to use.
"""

from __future__ import annotations

import numpy as np

from fitmatch.models.base import Model


def two_means(points: np.ndarray, iterations: int = 10) -> np.ndarray:
    """Bool mask of one of two spatial clusters of ``points`` (k-means, k = 2, started at the point
    farthest from the centroid and the point farthest from that one; deterministic).

    Examples
    --------
    >>> import numpy as np
    >>> p = np.r_[np.zeros((5, 2)), np.full((4, 2), 10.0)] + np.arange(9)[:, None] * 0.01
    >>> two_means(p).astype(int).tolist()
    [1, 1, 1, 1, 1, 0, 0, 0, 0]
    """
    p = np.asarray(points, np.float64)
    a = p[np.argmax(((p - p.mean(axis=0)) ** 2).sum(axis=1))]
    b = p[np.argmax(((p - a) ** 2).sum(axis=1))]
    side = np.zeros(len(p), np.bool_)
    for _ in range(iterations):
        new = ((p - b) ** 2).sum(axis=1) < ((p - a) ** 2).sum(axis=1)
        if new.all() or not new.any() or np.array_equal(new, side):
            break
        side = new
        a, b = p[~side].mean(axis=0), p[side].mean(axis=0)
    return side


def cluster_proposals(model: Model, src: np.ndarray, dst: np.ndarray, labels: np.ndarray, models: list,
                      threshold: float, radius: float = 2.0, iterations: int = 2, max_nfev: int = 50,
                      min_size: int | None = None) -> list[np.ndarray]:
    """Split proposals: each model's matches cut into two spatial clusters (:func:`two_means` on the
    ``src`` points), a model fitted on each cluster (``model.polish`` with every cluster match an
    inlier), then polished on the cluster and the outliers within ``radius * threshold`` and
    refined on the matches below ``threshold``.

    A model that has absorbed two objects moving differently is split along the image, where the
    objects lie apart; each stage's model is a proposal.

    Parameters
    ----------
    model : Model
    src, dst : ndarray (N, 2)
    labels : ndarray (N,) int
        Index into ``models``, -1 for outliers.
    models : list of (3, 3) arrays
    threshold : float
        The outlier cost T.
    radius : float
        The polish radius, a multiple of T.
    iterations : int
        Polish rounds.
    max_nfev : int
        Iteration budget of the refinement.
    min_size : int, optional
        Smallest cluster fitted; default twice the model's sample size.

    Returns
    -------
    list of (3, 3) ndarrays

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.datasets.synthetic import planted_motions
    >>> from fitmatch.models import get_model
    >>> src, dst, truth, Fs = planted_motions(seed=1, n_motions=2, per_motion=40, n_outliers=0)
    >>> M = get_model("fundamental")
    >>> props = cluster_proposals(M, src, dst, np.zeros(len(src), int), [Fs[0]], 5.0)
    >>> len(props) > 0
    True
    """
    labels = np.asarray(labels)
    T = float(threshold)
    min_size = 2 * model.sample_size if min_size is None else int(min_size)
    outl = labels < 0
    out: list[np.ndarray] = []
    for k, F0 in enumerate(models):
        members = np.flatnonzero(labels == k)
        if len(members) < 2 * min_size:
            continue
        side = two_means(src[members])
        for part in (members[side], members[~side]):
            if len(part) < min_size:
                continue
            G = model.polish([F0], src[part], dst[part], np.inf, iterations=1)[0]
            stages = [G]
            pts = outl.copy()
            pts[part] = True
            a, b = src[pts], dst[pts]
            G = model.polish([G], a, b, radius * T, iterations=iterations)[0]
            stages.append(G)
            inl = model.costs([G], a, b)[:, 0] < T
            if inl.sum() >= model.min_matches:
                stages.append(model.refine(G, a[inl], b[inl], max_nfev=max_nfev))
            for G in stages:
                G = np.asarray(G, np.float64)
                if np.all(np.isfinite(G)) and not any(np.array_equal(G, H) for H in out):
                    out.append(G)
    return out
