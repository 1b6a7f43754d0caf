"""Half symmetric epipolar distance: against point-line distances written out in NumPy, its bound
by the Sampson distance, and FundamentalModel(cost=...)."""

from __future__ import annotations

import numpy as np
import pytest

from fitmatch.errors import InputError
from fitmatch.models.fundamental import FundamentalModel, sampson_distance, symmetric_epipolar_distance


def random_rank2(rng):
    U, _, Vt = np.linalg.svd(rng.normal(size=(3, 3)))
    return U @ np.diag([1.0, rng.uniform(0.1, 1.0), 0.0]) @ Vt


def test_against_point_line_distances():
    rng = np.random.default_rng(4)
    Fs = [random_rank2(rng) for _ in range(3)]
    p, q = rng.uniform(-200, 200, (60, 2)), rng.uniform(-200, 200, (60, 2))
    P, Q = np.c_[p, np.ones(60)], np.c_[q, np.ones(60)]
    got = symmetric_epipolar_distance(Fs, p, q)
    for k, F in enumerate(Fs):
        l2, l1 = P @ F.T, Q @ F          # epipolar lines in image 2 (of p) and image 1 (of q)
        d2 = np.abs((Q * l2).sum(1)) / np.hypot(l2[:, 0], l2[:, 1])
        d1 = np.abs((P * l1).sum(1)) / np.hypot(l1[:, 0], l1[:, 1])
        np.testing.assert_allclose(got[:, k], 0.5 * np.hypot(d1, d2), rtol=1e-12)
        # Sampson = d1 d2 / sqrt(d1² + d2²) <= half the symmetric distance (AM-GM), equal iff d1 = d2
        s = sampson_distance([F], p, q)[:, 0]
        np.testing.assert_allclose(s, d1 * d2 / np.hypot(d1, d2), rtol=1e-9)
        assert np.all(got[:, k] >= s * (1 - 1e-12))
    capped = symmetric_epipolar_distance(Fs, p, q, cap=3.0)
    assert capped.max() <= 3.0 and np.array_equal(capped, np.minimum(got, 3.0))


def test_model_cost_option():
    rng = np.random.default_rng(5)
    F = random_rank2(rng)
    p, q = rng.uniform(-50, 50, (10, 2)), rng.uniform(-50, 50, (10, 2))
    assert np.array_equal(FundamentalModel(cost="symmetric").costs([F], p, q), symmetric_epipolar_distance([F], p, q))
    assert np.array_equal(FundamentalModel().costs([F], p, q), sampson_distance([F], p, q))
    with pytest.raises(InputError, match="cost"):
        FundamentalModel(cost="algebraic")
