"""The compiled appearance gate of the candidate costs decides exactly as the dot products of the
gathered descriptor rows (``einsum``), also for pairs on the gate itself; the candidate costs
are bitwise those of that formula."""

from __future__ import annotations

import numpy as np
import pytest

from fitmatch.algorithms.efm_candidates import appearance_gate, model_candidates, pair_costs
from fitmatch.geometry.homography import apply_homography


def reference_gate(d1, d2, li, ri, max_angle=np.pi / 4):
    return np.einsum("ij,ij->i", np.asarray(d1[li], np.float64), np.asarray(d2[ri], np.float64)) > np.cos(max_angle)


def reference_costs(H, xy1, xy2, d1, d2, li, ri):
    """Eq. 2 with Q as written before the compiled gate (gathered rows, einsum)."""
    p, q = xy1[li], xy2[ri]
    d = np.linalg.norm(apply_homography(H, p) - q, axis=1) + np.linalg.norm(apply_homography(np.linalg.inv(H), q) - p,
                                                                              axis=1)
    d[~reference_gate(d1, d2, li, ri)] = np.inf
    d[~np.isfinite(d)] = np.inf
    return d


def unit(x):
    return x / np.linalg.norm(x, axis=1, keepdims=True)


@pytest.mark.parametrize("dim", [2, 5, 128])
def test_gate_equals_einsum_including_pairs_on_the_gate(dim):
    rng = np.random.default_rng(dim)
    d1 = unit(rng.normal(size=(60, dim)))
    d2 = unit(rng.normal(size=(70, dim)))
    # right rows at exactly 45 degrees (up to rounding) from some left rows: the band is exercised
    e = unit(rng.normal(size=(20, dim)))
    e -= np.sum(e * d1[:20], axis=1, keepdims=True) * d1[:20]
    d2[:20] = unit(np.sqrt(0.5) * d1[:20] + np.sqrt(0.5) * unit(e))
    li = np.r_[np.arange(20), rng.integers(0, 60, 3000)]
    ri = np.r_[np.arange(20), rng.integers(0, 70, 3000)]
    got = appearance_gate(d1, d2, li, ri)
    assert got.dtype == bool and np.array_equal(got, reference_gate(d1, d2, li, ri))
    for angle in (0.3, 1.2):
        assert np.array_equal(appearance_gate(d1, d2, li, ri, angle), reference_gate(d1, d2, li, ri, angle))


def test_gate_float32_and_nan_descriptors():
    rng = np.random.default_rng(1)
    d1 = unit(rng.normal(size=(30, 16))).astype(np.float32)
    d2 = np.vstack([d1[:10] + np.float32(0.01), unit(rng.normal(size=(20, 16))).astype(np.float32)])
    d2[12] = np.nan
    li, ri = rng.integers(0, 30, 500), rng.integers(0, 30, 500)
    got = appearance_gate(d1, d2, li, ri)
    assert np.array_equal(got, reference_gate(d1, d2, li, ri))
    assert not got[ri == 12].any()
    assert len(appearance_gate(d1, d2, li[:0], ri[:0])) == 0


def test_candidate_costs_bitwise_as_gathered_formula():
    rng = np.random.default_rng(2)
    xy1 = rng.uniform(0, 300, (400, 2))
    H = np.array([[1.02, 0.05, 3.0], [-0.03, 0.98, -2.0], [1e-5, -2e-5, 1.0]])
    xy2 = np.vstack([apply_homography(H, xy1[:300]) + rng.normal(0, 0.7, (300, 2)), rng.uniform(0, 300, (150, 2))])
    base = unit(rng.normal(size=(400, 32)))
    d1 = base
    d2 = np.vstack([unit(base[:300] + rng.normal(0, 0.1, (300, 32))), unit(rng.normal(size=(150, 32)))])
    li, ri = rng.integers(0, 400, 5000), rng.integers(0, 450, 5000)
    got = pair_costs(H, xy1, xy2, d1, d2, li, ri)
    ref = reference_costs(H, xy1, xy2, d1, d2, li, ri)
    assert np.array_equal(got, ref)  # bitwise, inf included
    l, r, c = model_candidates(H, xy1, xy2, d1, d2, 3.0)
    # every pair within 3 px (brute force over all pairs) and with Q = 0 is a candidate, with that cost
    L, R = np.meshgrid(np.arange(400), np.arange(450), indexing="ij")
    full = reference_costs(H, xy1, xy2, d1, d2, L.ravel(), R.ravel())
    keep = full < 3.0
    assert np.array_equal(l, L.ravel()[keep]) and np.array_equal(r, R.ravel()[keep])
    assert np.array_equal(c, full[keep])
    assert 100 < len(l) < 5000


def test_candidates_single_pair_singular_and_subset():
    """The fused search falls back to the k-d tree path where numpy's one-row projection differs;
    a singular H has no candidates; a left subset keeps the caller's indices."""
    xy1 = np.array([[0., 0.], [100., 0.], [0., 100.]])
    xy2 = np.array([[0.3, 0.1], [50., 50.], [90., 90.]])
    d = np.eye(3, 4)
    l, r, c = model_candidates(np.eye(3), xy1, xy2, d, d, 2.0)   # one pair within 2 px of H p
    ref = reference_costs(np.eye(3), xy1, xy2, d, d, np.array([0]), np.array([0]))
    assert l.tolist() == [0] and r.tolist() == [0] and np.array_equal(c, ref)
    assert all(len(a) == 0 for a in model_candidates(np.array([[1., 0, 0], [2., 0, 0], [0, 0, 1]]), xy1, xy2, d, d,
                                                     500.0))
    l2, r2, _ = model_candidates(np.eye(3), xy1, xy1 + 0.2, d, d, 2.0, left_subset=np.array([2, 0]))
    assert l2.tolist() == [0, 2] and r2.tolist() == [0, 2]
