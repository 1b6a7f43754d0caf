"""Initial homographies for EFM: the user's, and random minimal samples of all possible matches."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from fitmatch.errors import InputError
from fitmatch.features import Features, appearance_ok, nearest_descriptors
from fitmatch.geometry.homography import dlt_homography, is_degenerate_sample


def check_proposals(proposals) -> list:
    """The user's initial homographies as a list of finite 3x3 arrays (InputError otherwise)."""
    if proposals is None:
        return []
    if hasattr(proposals, "models") and not isinstance(proposals, np.ndarray):  # a ViewProposals
        proposals = proposals.models
    arr = [np.asarray(H, dtype=float) for H in (proposals if not isinstance(proposals, np.ndarray) or
                                                 proposals.ndim == 3 else [proposals])]
    out = []
    for k, H in enumerate(arr):
        if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12 or \
                abs(np.linalg.det(H / H[2, 2])) < 1e-12:
            raise InputError(f"proposals[{k}] must be a finite, invertible 3x3 homography with H[2, 2] != 0, "
                             f"got shape {H.shape}")
        out.append(H / H[2, 2])
    return out


def random_match_proposals(f1: Features, f2: Features, n_proposals: int, seed: int = 0, k_appearance: int = 3,
                           neighbourhood: int = 12) -> list:
    """Homographies from random minimal samples of all possible matches (no SIFT pre-matching).

    "All possible matches" are bounded by a documented candidate limit: each left feature may
    pair with its ``k_appearance`` nearest right descriptors that pass the Q gate (not the
    ratio test). A sample takes a random left feature, 3 more among its ``neighbourhood``
    nearest left features, and a random allowed partner for each; degenerate samples are
    skipped.

    Examples
    --------
    >>> from fitmatch.algorithms.efm import synthetic_pair
    >>> f1, f2, H, _ = synthetic_pair(n=60, seed=1)
    >>> len(random_match_proposals(f1, f2, 20, seed=0)) > 0
    True
    """
    rng = np.random.default_rng(seed)
    d1, d2 = f1.descriptors.astype(np.float32), f2.descriptors.astype(np.float32)
    k = min(k_appearance, len(f2))
    nn, _ = nearest_descriptors(d1, d2, k)     # exact, blocked matrix products
    ok = np.stack([appearance_ok(d1, d2[nn[:, j]]) for j in range(k)], axis=1)
    usable = np.flatnonzero(ok.any(axis=1))
    if len(usable) < 4:
        return []
    tree1 = cKDTree(f1.xy[usable])
    kk = min(neighbourhood, len(usable))
    props = []
    tries = 0
    while len(props) < n_proposals and tries < 20 * n_proposals:
        tries += 1
        a = rng.integers(len(usable))
        _, nb = tree1.query(f1.xy[usable[a]], k=kk)
        nb = np.atleast_1d(nb)
        pick = np.r_[a, rng.choice(nb[nb != a], size=3, replace=False)] if len(nb) > 3 else None
        if pick is None:
            break
        ps = usable[pick]
        qs = np.array([nn[p][rng.choice(np.flatnonzero(ok[p]))] for p in ps])
        src, dst = f1.xy[ps], f2.xy[qs]
        if is_degenerate_sample(src, 1e-3) or is_degenerate_sample(dst, 1e-3):
            continue
        try:
            props.append(dlt_homography(src, dst))
        except InputError:
            continue
    return props


def residual_proposals(model, src: np.ndarray, dst: np.ndarray, current, threshold: float, n_models: int,
                       rng: np.random.Generator, samples: int = 200, min_support: int = 15,
                       hops: int = 3) -> list:
    """Models of the matches that the current models do not explain: a greedy cascade of
    locally sampled, locally optimised minimal-sample fits (one proposal per cascade step).

    The pool is the matches ``(src, dst)`` (e.g. EFM's SBR matching) whose cost under every
    model of ``current`` is at least ``threshold``. Each step draws ``samples`` minimal samples
    of the pool (spatially local: :func:`fitmatch.models.base.sample_models` on the pool's
    Delaunay graph), keeps the hypothesis with most pool matches below ``threshold``,
    re-estimates it on them (``model.polish`` at ``threshold``, then ``model.refine`` on its
    inliers; the refit is kept only if it does not lose inliers), removes its inliers from the
    pool and repeats, at most ``n_models`` times and while the best hypothesis has at least
    ``min_support`` inliers. A motion whose SBR support is too small for a random sample of the
    whole matching to hit it (the other motions' matches dominate) is so still proposed.

    Parameters
    ----------
    model : fitmatch.models.base.Model
    src, dst : ndarray (N, 2)
        Matches (pixels).
    current : list of (3, 3) ndarrays
        Models whose matches are left out of the pool.
    threshold : float
        Inlier threshold in the model's cost unit (px).
    n_models : int
        Most proposals returned.
    rng : numpy Generator
    samples, min_support, hops : int
        Minimal samples per step, fewest pool inliers of a proposal, local-sampling radius.

    Returns
    -------
    list of (3, 3) ndarrays (possibly empty)

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.datasets.synthetic import planted_motions
    >>> from fitmatch.models import get_model
    >>> src, dst, gt, Fs = planted_motions(seed=0)
    >>> M = get_model("fundamental")
    >>> props = residual_proposals(M, src, dst, [Fs[0]], 1.0, 3, np.random.default_rng(0))
    >>> 1 <= len(props) <= 3
    True
    """
    from fitmatch.geometry.graph import delaunay_edges
    from fitmatch.models.base import sample_models

    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    out: list = []
    if len(src) == 0 or n_models <= 0:
        return out
    pool = np.ones(len(src), bool)
    if current:
        pool &= model.costs(list(current), src, dst).min(axis=1) >= threshold
    need = max(int(min_support), model.min_matches)
    while len(out) < n_models:
        idx = np.flatnonzero(pool)
        if len(idx) < need:
            break
        s, d = src[idx], dst[idx]
        edges = delaunay_edges(s, duplicates="qhull")
        hyps = sample_models(model, s, d, samples, rng, edges=edges, local=True, hops=hops)
        if not hyps:
            break
        support = (model.costs(hyps, s, d) < threshold).sum(axis=0)
        best = int(np.argmax(support))
        if support[best] < need:
            break
        F = model.polish([hyps[best]], s, d, threshold)[0]
        inl = model.costs([F], s, d)[:, 0] < threshold
        if inl.sum() >= model.min_matches:
            G = model.refine(F, s[inl], d[inl])
            if (model.costs([G], s, d)[:, 0] < threshold).sum() >= inl.sum():
                F = G
        inl = model.costs([F], s, d)[:, 0] < threshold
        out.append(np.asarray(F, np.float64))
        if not inl.any():
            break
        pool[idx[inl]] = False
    return out


def split_proposals(model, src: np.ndarray, dst: np.ndarray, labels: np.ndarray, threshold: float, n_models: int,
                    rng: np.random.Generator, parts: int = 2, min_support: int = 15) -> list:
    """Proposals that split a model in two: the :func:`residual_proposals` cascade run on the
    matches of one model alone, at a threshold tighter than the matching's.

    A model that merges two motions (the matches of both within T of it, each at a larger
    error than under its own motion's model) has, among its own matches, a largest structure at
    the tighter ``threshold`` that is one of the motions, and the other in what that one leaves.
    For each of the ``n_models`` labels with most matches, the cascade (``parts`` steps, at least
    ``min_support`` inliers each) is run on that label's matches only (no current model).

    Parameters
    ----------
    model : fitmatch.models.base.Model
    src, dst : ndarray (N, 2)
        Matches (pixels), e.g. EFM's current matching.
    labels : ndarray (N,) int
        The model of each match (>= 0).
    threshold : float
        Inlier threshold of the cascade (px); EFM uses T / 2.
    n_models : int
        The labels split (those with most matches first).
    rng : numpy Generator
    parts, min_support : int
        Cascade steps per split model, fewest inliers of a proposal.

    Returns
    -------
    list of (3, 3) ndarrays (possibly empty; at most ``parts`` per split label)

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.datasets.synthetic import planted_motions
    >>> from fitmatch.models import get_model
    >>> src, dst, gt, Fs = planted_motions(seed=0, n_motions=2, per_motion=60, n_outliers=0, noise=0.2)
    >>> props = split_proposals(get_model("fundamental"), src, dst, np.zeros(len(src), int), 0.5, 1,
    ...                         np.random.default_rng(0))
    >>> 1 <= len(props) <= 2
    True
    """
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    labels = np.asarray(labels)
    out: list = []
    if len(labels) == 0 or n_models <= 0:
        return out
    uniq, counts = np.unique(labels, return_counts=True)
    for lab in uniq[np.argsort(-counts, kind="stable")][:n_models]:
        sel = labels == lab
        if sel.sum() < 2 * max(int(min_support), model.min_matches):
            continue
        out += residual_proposals(model, src[sel], dst[sel], [], threshold, parts, rng, min_support=min_support)
    return out
