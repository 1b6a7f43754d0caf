"""Linear regression under the L-infinity tolerance of eq. (7): ``|x_i^T w - y_i| <= eps``.

The LP is built on normalised data: for a 1-D ``x`` (a line with intercept) ``x`` and ``y`` are
centred on their means and divided by a power of two near their spread; for a 2-D design each
column and ``y`` are divided by a power of two near their root mean square. The residual is
then exactly ``|y - X w|`` over the same power of two, so the tolerance scales with it, and a
translation (1-D) or a power-of-two scaling of the input gives the same LP: coordinates far
from the origin (an offset of 1e8) fit as well as centred ones.
"""

from __future__ import annotations

import math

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

    Attributes
    ----------
    y_scale : float
        The LP's unit in units of ``y`` (a power of two): slacks (and ``kslack``'s ``tol``) are
        in units of ``y / y_scale``.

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
            raise InputError(f"too few data in x/y: a {d}-parameter fit needs at least {d} points, got {n}")
        if x.ndim == 1:   # centre and scale x and y (a line: the intercept absorbs the shifts)
            self._cx, self._cy = _mean(x), _mean(y)
            self._sx = _pow2_scale(x - self._cx)
            self.y_scale = _pow2_scale(y - self._cy, fallback=self.eps)
            Xn = np.c_[(x - self._cx) / self._sx, np.ones(n)]
            yn = (y - self._cy) / self.y_scale
        else:             # scale the columns and y (no intercept to absorb a shift)
            self._cx, self._cy = 0.0, 0.0
            self._col = np.array([_pow2_scale(X[:, j], centred=False) for j in range(d)])
            self.y_scale = _pow2_scale(y, fallback=self.eps, centred=False)
            Xn = X / self._col
            yn = y / self.y_scale
        rank = np.linalg.matrix_rank(Xn)
        if rank < d:
            raise InputError(f"x gives a rank-deficient design (rank {rank} < {d}); the fit is not unique")
        self.X = X
        self.y = y
        self._Xn, self._yn, self._eps_n = Xn, yn, self.eps / self.y_scale
        self._line = x.ndim == 1
        self.n_data = n
        self.n_vars = d

    def rows(self) -> ResidualRows:
        n = self.n_data
        A = sp.csr_matrix(np.r_[self._Xn, -self._Xn])
        b = np.r_[self._yn + self._eps_n, -self._yn + self._eps_n]
        owner = np.r_[np.arange(n), np.arange(n)].astype(np.int64)
        return ResidualRows(A=A, b=b, owner=owner)

    def affine_residuals(self):
        """``(X, -y, 0..N)``: ``f_i(w) = |x_i^T w - y_i|`` is affine in w (one row per datum),
        so ``kslack(..., cost="squared")`` applies."""
        n = self.n_data   # of the LP vector w (normalised coordinates), in the units of y
        return (sp.csr_matrix(self.y_scale * self._Xn), -self.y_scale * self._yn,
                np.arange(n + 1, dtype=np.int64))

    def model_from_vector(self, w: np.ndarray) -> np.ndarray:
        """The coefficients in the caller's units, shape (d,): ``(slope, intercept)`` for a 1-D ``x``."""
        w = np.asarray(w, dtype=np.float64)
        if self._line:
            slope = self.y_scale * w[0] / self._sx
            return np.array([slope, self._cy + self.y_scale * w[1] - slope * self._cx])
        return self.y_scale * w / self._col

    def vector_residuals(self, w: np.ndarray) -> np.ndarray:
        """``residuals(model_from_vector(w))`` evaluated in the centred, scaled frame the LP is
        solved in (free of the cancellation of data far from the origin), in the units of ``y``."""
        w = np.asarray(w, dtype=np.float64)
        return self.y_scale * np.abs(self._Xn @ w - self._yn)

    def residuals(self, model) -> np.ndarray:
        """``|X w - y|``, shape (N,)."""
        w = as_float_array(model, "model", shape=(self.n_vars,))
        return np.abs(self.X @ w - self.y)


def _mean(v: np.ndarray) -> float:
    """The mean, correctly rounded (``math.fsum``): the same for the data in any order."""
    return math.fsum(v) / len(v)


def _pow2_scale(v: np.ndarray, fallback: float = 1.0, centred: bool = True) -> float:
    """A power of two near the spread of ``v`` (its root mean square; ``fallback`` rounded to a
    power of two when ``v`` is all zeros). Dividing by it is exact in binary floating point."""
    rms = math.sqrt(math.fsum(v * v) / len(v)) if len(v) else 0.0
    ref = rms if rms > 0 and math.isfinite(rms) else fallback
    return 2.0 ** round(math.log2(ref)) if ref > 0 else 1.0
