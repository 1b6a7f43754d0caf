"""The candidate search through a grid of the right features finds exactly the pairs of a brute-force
test of all pairs (also on cell borders, degenerate point sets and models that map far outside),
and ``candidate_left_count`` is the number of distinct left features of those pairs."""

from __future__ import annotations

import numpy as np
import pytest

from fitmatch.algorithms.efm_candidates import candidate_left_count, model_candidates
from fitmatch.geometry.homography import apply_homography


def unit(x):
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def brute_force(H, xy1, xy2, d1, d2, r):
    """All pairs with ||Hp - q|| + ||H^-1 q - p|| < r and descriptor angle < pi/4, in (left, right) order."""
    L, R = np.meshgrid(np.arange(len(xy1)), np.arange(len(xy2)), indexing="ij")
    L, R = L.ravel(), R.ravel()
    p, q = xy1[L], xy2[R]
    with np.errstate(all="ignore"):
        d = np.linalg.norm(apply_homography(H, p) - q, axis=1) + \
            np.linalg.norm(apply_homography(np.linalg.inv(H), q) - p, axis=1)
    d[~(np.einsum("ij,ij->i", d1[L], d2[R]) > np.cos(np.pi / 4))] = np.inf
    keep = d < r
    return L[keep], R[keep], d[keep]


def scene(kind, rng):
    n1, n2 = 120, 140
    if kind == "lattice":          # integer coordinates: many points exactly on cell borders
        xy1 = rng.integers(0, 40, (n1, 2)).astype(float)
        xy2 = rng.integers(0, 40, (n2, 2)).astype(float)
    elif kind == "line":           # zero extent in y (one row of cells)
        xy1 = np.c_[rng.uniform(0, 100, n1), np.full(n1, 5.0)]
        xy2 = np.c_[rng.uniform(0, 100, n2), np.full(n2, 5.0)]
    elif kind == "point":          # every right feature at one location
        xy1 = rng.uniform(0, 3, (n1, 2))
        xy2 = np.full((n2, 2), 1.5)
    else:                          # spread out: the cell size is enlarged to bound the grid
        xy1 = rng.uniform(0, 1e5, (n1, 2))
        xy2 = np.vstack([xy1[:60] + rng.normal(0, 0.5, (60, 2)), rng.uniform(0, 1e5, (n2 - 60, 2))])
    d1 = unit(rng.normal(size=(n1, 8)))
    d2 = unit(np.vstack([d1[: min(n1, n2)] + rng.normal(0, 0.3, (min(n1, n2), 8)),
                         rng.normal(size=(n2 - min(n1, n2), 8))]))
    return xy1, xy2, d1, d2


@pytest.mark.parametrize("kind", ["lattice", "line", "point", "spread"])
def test_grid_candidates_equal_brute_force(kind):
    rng = np.random.default_rng(len(kind))
    xy1, xy2, d1, d2 = scene(kind, rng)
    models = [np.eye(3), np.array([[1.0, 0.0, 1.0], [0.0, 1.0, -1.0], [0.0, 0.0, 1.0]]),
              np.array([[1.01, 0.02, 0.5], [-0.01, 0.99, 0.25], [1e-5, 0.0, 1.0]]),
              np.array([[1.0, 0.0, 1e7], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])]      # maps everything outside
    n_pairs = 0
    for H in models:
        for r in (0.5, 1.0, 2.0, 7.0, 60.0):
            got = model_candidates(H, xy1, xy2, d1, d2, r)
            ref = brute_force(H, xy1, xy2, d1, d2, r)
            assert all(np.array_equal(a, b) for a, b in zip(got, ref)), (kind, r)
            n_pairs += len(got[0])
            assert candidate_left_count(H, xy1, xy2, d1, d2, r) == len(np.unique(ref[0]))
            assert candidate_left_count(H, xy1, xy2, d1, d2, r, max_per_left=1) == len(np.unique(ref[0]))
    assert n_pairs > 0


def test_left_count_with_pairs_on_the_gate():
    """Descriptor pairs at 45 degrees (up to rounding) are decided as model_candidates decides them."""
    rng = np.random.default_rng(5)
    xy1 = rng.uniform(0, 50, (80, 2))
    xy2 = xy1 + rng.normal(0, 0.3, (80, 2))
    d1 = unit(rng.normal(size=(80, 16)))
    e = unit(rng.normal(size=(80, 16)))
    e = unit(e - np.sum(e * d1, axis=1, keepdims=True) * d1)
    d2 = unit(np.sqrt(0.5) * d1 + np.sqrt(0.5) * e)        # every true partner on the gate
    li, _, _ = model_candidates(np.eye(3), xy1, xy2, d1, d2, 2.0)
    assert candidate_left_count(np.eye(3), xy1, xy2, d1, d2, 2.0) == len(np.unique(li))
    # a singular model and an empty set have no candidates
    assert candidate_left_count(np.zeros((3, 3)), xy1, xy2, d1, d2, 2.0) == 0
    assert candidate_left_count(np.eye(3), xy1[:0], xy2, d1[:0], d2, 2.0) == 0
