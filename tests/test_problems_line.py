"""LineFit (eq. 7): rows, residuals, input checks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import fitmatch
from fitmatch.engines.lp import KSlackLP
from fitmatch.errors import InputError


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10 ** 6))
def test_rows_encode_residual(seed):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(12, 3))
    y = rng.normal(size=12)
    prob = fitmatch.LineFit(X, y, 0.3)
    rows = prob.rows()
    w = rng.normal(size=3)   # LP coordinates; the rows are in units of y / y_scale
    lp = KSlackLP(rows.A, rows.b, rows.owner, 12, k=1)
    slack = lp.tight_slacks(w, np.arange(12))
    model = prob.model_from_vector(w)
    np.testing.assert_allclose(slack * prob.y_scale, np.maximum(prob.residuals(model) - 0.3, 0), atol=1e-12)


def test_1d_x_gets_intercept_and_inputs_untouched():
    x = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0]); y = np.array([1.0, 2.05, 2.97, 9.0, 5.02, 6.0])
    x0, y0 = x.copy(), y.copy()
    prob = fitmatch.LineFit(x, y, 0.1)
    assert prob.n_vars == 2 and np.allclose(prob.X[:, 1], 1)
    res = fitmatch.kslack(prob, k=1)
    assert np.array_equal(x, x0) and np.array_equal(y, y0)
    assert res.model.shape == (2,)
    # 1-slack removes the whole support set of the Chebyshev fit (outlier 3 among it)
    assert not res.inliers[3] and res.inliers.sum() >= 3
    assert np.all(prob.residuals(res.model)[res.inliers] <= 0.1 + 1e-9)


def test_fig1_data_shape():
    from fitmatch.cli.demo import fig1_line_data

    x, y, out = fig1_line_data(seed=0)
    assert len(x) == 38 and out.sum() == round(0.35 * 38)


@pytest.mark.parametrize("x,y,eps,match", [
    ([0.0, np.nan, 1.0], [0.0, 1.0, 2.0], 0.1, "x contains a non-finite"),
    ([0.0, 1.0, 2.0], [0.0, np.inf, 2.0], 0.1, "y contains a non-finite"),
    ([0.0, 1.0, 2.0], [0.0, 1.0], 0.1, "same length"),
    ([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], 0.0, "eps"),
    ([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], -1.0, "eps"),
    ([0.0], [1.0], 0.1, "too few"),
    ([1.0, 1.0, 1.0], [0.0, 1.0, 2.0], 0.1, "rank-deficient"),
    (np.zeros((3, 2, 2)), [0.0, 1.0, 2.0], 0.1, "dimensions"),
])
def test_bad_input(x, y, eps, match):
    with pytest.raises(InputError, match=match):
        fitmatch.LineFit(x, y, eps)
