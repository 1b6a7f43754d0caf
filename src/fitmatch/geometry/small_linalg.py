"""Compiled dense linear algebra for the small systems of the model refits.

The Levenberg–Marquardt refits of homographies (9 unknowns) and fundamental matrices (7 unknowns)
solve one small symmetric positive definite system per step; calling LAPACK for each costs more
than the arithmetic. These kernels are plain loops that numba compiles inline.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["cholesky_solve"]


@njit(cache=True, error_model="numpy")
def cholesky_solve(A, b, x):  # pragma: no cover - compiled
    """Solve ``A x = b`` for a symmetric positive definite (m, m) ``A`` by Cholesky.

    ``A`` is overwritten: its lower triangle holds ``L`` with ``A = L Lᵀ``. Returns False (``x``
    undefined) when a pivot is not positive, i.e. ``A`` is not numerically positive definite.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[4.0, 2.0], [2.0, 3.0]]); x = np.empty(2)
    >>> bool(cholesky_solve(A.copy(), np.array([2.0, 1.0]), x)), np.round(x, 12).tolist()
    (True, [0.5, 0.0])
    """
    m = A.shape[0]
    for j in range(m):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0:
            return False
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, m):
            t = A[i, j]
            for k in range(j):
                t -= A[i, k] * A[j, k]
            A[i, j] = t / d
    for i in range(m):
        t = b[i]
        for k in range(i):
            t -= A[i, k] * x[k]
        x[i] = t / A[i, i]
    for i in range(m - 1, -1, -1):
        t = x[i]
        for k in range(i + 1, m):
            t -= A[k, i] * x[k]
        x[i] = t / A[i, i]
    return True
