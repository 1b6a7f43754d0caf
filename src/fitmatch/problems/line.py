"""Linear regression under the L-infinity tolerance of eq. (7): ``|x_i^T w - y_i| <= eps``."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fitmatch.errors import InputError
from fitmatch.problems.base import LinearResidualProblem, ResidualRows
from fitmatch.validation import as_float_array, positive_float, same_length


class LineFit(LinearResidualProblem):
    """Fit ``y ~ X w`` with the residual ``f_i(w) = |x_i^T w - y_i|`` (eq. 7), two LP rows per datum.

    Parameters
    ----------
    x : array_like, shape (N,) or (N, d)
        A 1-D ``x`` is a 2-D line: the design rows are ``[x_i, 1]`` and the model is
        ``(slope, intercept)``. A 2-D ``x`` is used as the design rows as given (add a
        column of ones yourself for an intercept).
    y : array_like, shape (N,)
    eps : float
        Tolerance, > 0, in the units of ``y``.

    Raises
    ------
    InputError
        Non-finite values, mismatched lengths, fewer than d data, a rank-deficient design,
        or ``eps <= 0``.

    Examples
    --------
    >>> import numpy as np
    >>> prob = LineFit(np.array([0., 1., 2., 3.]), np.array([1., 3., 5., 7.]), 0.1)
    >>> prob.n_data, prob.n_vars
    (4, 2)
    >>> prob.residuals(np.array([2., 1.])).tolist()
    [0.0, 0.0, 0.0, 0.0]
    """

    def __init__(self, x, y, eps: float):
        x = as_float_array(x, "x", ndim=(1, 2))
        y = as_float_array(y, "y", ndim=1)
        same_length(x, y, "x", "y")
        self.eps = positive_float(eps, "eps")
        X = np.c_[x, np.ones(len(x))] if x.ndim == 1 else x
        n, d = X.shape
        if d < 1:
            raise InputError(f"x must have at least one column, got shape {x.shape}")
        if n < d:
            raise InputError(f"too few data: a {d}-parameter fit needs at least {d} points, got {n}")
        if np.linalg.matrix_rank(X) < d:
            raise InputError(f"x gives a rank-deficient design (rank {np.linalg.matrix_rank(X)} < {d}); "
                             "the fit is not unique")
        self.X = X
        self.y = y
        self.n_data = n
        self.n_vars = d

    def rows(self) -> ResidualRows:
        n = self.n_data
        A = sp.csr_matrix(np.r_[self.X, -self.X])
        b = np.r_[self.y + self.eps, -self.y + self.eps]
        owner = np.r_[np.arange(n), np.arange(n)].astype(np.int64)
        return ResidualRows(A=A, b=b, owner=owner)

    def affine_residuals(self):
        """``(X, -y, 0..N)``: ``f_i(w) = |x_i^T w - y_i|`` is affine in w (one row per datum),
        so ``kslack(..., cost="squared")`` applies."""
        n = self.n_data
        return sp.csr_matrix(self.X), -self.y.copy(), np.arange(n + 1, dtype=np.int64)

    def model_from_vector(self, w: np.ndarray) -> np.ndarray:
        """The coefficient vector itself, shape (d,)."""
        return np.asarray(w, dtype=np.float64).copy()

    def residuals(self, model) -> np.ndarray:
        """``|X w - y|``, shape (N,)."""
        w = as_float_array(model, "model", shape=(self.n_vars,))
        return np.abs(self.X @ w - self.y)
