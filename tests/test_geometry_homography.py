import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from fitmatch.errors import InputError
from fitmatch.geometry.homography import (apply_homography, dlt_homography, is_degenerate_sample,
                                          symmetric_transfer_error, transfer_error)


def random_h(rng):
    H = np.eye(3) + rng.normal(scale=[[0.2, 0.2, 20], [0.2, 0.2, 20], [1e-4, 1e-4, 0]], size=(3, 3))
    return H / H[2, 2]


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000))
def test_dlt_recovers_exact_homography(seed):
    rng = np.random.default_rng(seed)
    H = random_h(rng)
    src = rng.uniform(0, 640, size=(12, 2))
    dst = apply_homography(H, src)
    if not np.all(np.isfinite(dst)):
        return
    Hest = dlt_homography(src, dst)
    assert np.max(transfer_error(Hest, src, dst)) < 1e-6


def test_symmetric_transfer_error_is_sum_of_both_directions():
    rng = np.random.default_rng(1)
    H = random_h(rng)
    src = rng.uniform(0, 500, (20, 2))
    dst = apply_homography(H, src) + rng.normal(0, 1, (20, 2))
    ste = symmetric_transfer_error(H, src, dst)
    manual = np.linalg.norm(apply_homography(H, src) - dst, axis=1) + \
        np.linalg.norm(apply_homography(np.linalg.inv(H), dst) - src, axis=1)
    np.testing.assert_allclose(ste, manual)


def test_degenerate_inputs_raise():
    line = np.c_[np.arange(6.0), 2 * np.arange(6.0)]
    assert is_degenerate_sample(line)
    with pytest.raises(InputError, match="degenerate"):
        dlt_homography(line, line)
    with pytest.raises(InputError, match=">= 4"):
        dlt_homography(line[:3], line[:3])


def test_points_at_infinity_are_inf():
    H = np.array([[1.0, 0, 0], [0, 1, 0], [1, 0, 0]])
    out = apply_homography(H, np.array([[0.0, 5.0], [1.0, 1.0]]))
    assert np.all(np.isinf(out[0])) and np.all(np.isfinite(out[1]))
