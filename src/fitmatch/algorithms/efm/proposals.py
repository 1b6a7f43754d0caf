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
