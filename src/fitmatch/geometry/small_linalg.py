"""Compiled dense linear algebra for the small systems of the model fits.

The Levenberg–Marquardt refits of homographies (9 unknowns) and fundamental matrices (7 unknowns)
solve one small symmetric positive definite system per step, the inlier polish of a homography
runs inverse iteration on a 9×9 matrix (so does the 8-point polish of a fundamental matrix), and the
transfer errors need 3×3 inverses; calling LAPACK
for each costs more than the arithmetic. These kernels are plain loops that numba compiles inline.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["cholesky_factor", "cholesky_solve", "cholesky_substitute", "inv3", "smallest_eigvec"]


@njit(cache=True, error_model="numpy")
def inv3(x, Hi):  # pragma: no cover - compiled
    """``Hi`` = the inverse of the 3×3 matrix with row-major entries ``x`` (9,), by its adjugate;
    returns the determinant.

    ``Hi`` is not written when the determinant is 0; a caller that needs more (finite, or above a
    bound) tests the returned value.

    Examples
    --------
    >>> import numpy as np
    >>> Hi = np.empty((3, 3))
    >>> float(inv3(np.diag([2.0, 4.0, 1.0]).ravel(), Hi)), np.diag(Hi).tolist()
    (8.0, [0.5, 0.25, 1.0])
    """
    c00 = x[4] * x[8] - x[5] * x[7]
    c01 = x[5] * x[6] - x[3] * x[8]
    c02 = x[3] * x[7] - x[4] * x[6]
    det = x[0] * c00 + x[1] * c01 + x[2] * c02
    if det == 0.0:
        return det
    Hi[0, 0] = c00 / det
    Hi[1, 0] = c01 / det
    Hi[2, 0] = c02 / det
    Hi[0, 1] = (x[2] * x[7] - x[1] * x[8]) / det
    Hi[1, 1] = (x[0] * x[8] - x[2] * x[6]) / det
    Hi[2, 1] = (x[1] * x[6] - x[0] * x[7]) / det
    Hi[0, 2] = (x[1] * x[5] - x[2] * x[4]) / det
    Hi[1, 2] = (x[2] * x[3] - x[0] * x[5]) / det
    Hi[2, 2] = (x[0] * x[4] - x[1] * x[3]) / det
    return det


@njit(cache=True, error_model="numpy")
def cholesky_factor(A):  # pragma: no cover - compiled
    """Cholesky factor ``A = L Lᵀ`` of a symmetric positive definite (m, m) ``A``, in place.

    Reads the lower triangle of ``A`` and overwrites it with ``L``. Returns False when a pivot is
    not positive, i.e. ``A`` is not numerically positive definite.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[4.0, 2.0], [2.0, 3.0]])
    >>> bool(cholesky_factor(A)), np.tril(A).round(6).tolist()
    (True, [[2.0, 0.0], [1.0, 1.414214]])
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
    return True


@njit(cache=True, error_model="numpy")
def cholesky_substitute(L, b, x):  # pragma: no cover - compiled
    """Solve ``L Lᵀ x = b`` given the Cholesky factor in the lower triangle of ``L``.

    Examples
    --------
    >>> import numpy as np
    >>> L = np.array([[2.0, 0.0], [1.0, np.sqrt(2.0)]]); x = np.empty(2)
    >>> cholesky_substitute(L, np.array([2.0, 1.0]), x); np.round(x, 12).tolist()
    [0.5, 0.0]
    """
    m = L.shape[0]
    for i in range(m):
        t = b[i]
        for k in range(i):
            t -= L[i, k] * x[k]
        x[i] = t / L[i, i]
    for i in range(m - 1, -1, -1):
        t = x[i]
        for k in range(i + 1, m):
            t -= L[k, i] * x[k]
        x[i] = t / L[i, i]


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
    if not cholesky_factor(A):
        return False
    cholesky_substitute(A, b, x)
    return True


@njit(cache=True)
def smallest_eigvec(M, v, L):  # pragma: no cover - compiled
    """v <- the unit eigenvector of the smallest eigenvalue of the symmetric PSD 9x9 ``M``, by
    inverse iteration from ``v`` (on ``M + 1e-13 tr(M) I``, Cholesky factor in ``L``) until the
    direction changes by less than 1e-15 (at most 100 steps). False if ``M`` is zero or ``v`` is.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.random.default_rng(0).normal(size=(20, 9)); M = A.T @ A
    >>> v, L = np.ones(9), np.empty((9, 9))
    >>> ok = smallest_eigvec(M, v, L)
    >>> w = np.linalg.eigh(M)[1][:, 0]
    >>> bool(ok), bool(min(np.abs(v - w).max(), np.abs(v + w).max()) < 1e-7)  # stops at a turn below ~4.5e-8
    (True, True)
    """
    tr = 0.0
    for i in range(9):
        tr += M[i, i]
    if not tr > 0:
        return False
    shift = 1e-13 * tr
    for i in range(9):
        for j in range(i + 1):
            L[i, j] = M[i, j]
        L[i, i] += shift
    if not cholesky_factor(L):
        return False
    nv = 0.0
    for i in range(9):
        nv += v[i] * v[i]
    if not nv > 0:
        return False
    nv = np.sqrt(nv)
    for i in range(9):
        v[i] /= nv
    y = np.empty(9)
    for _ in range(100):
        cholesky_substitute(L, v, y)  # L Lᵀ y = v
        ny = 0.0
        for i in range(9):
            ny += y[i] * y[i]
        ny = np.sqrt(ny)
        if not (ny > 0 and np.isfinite(ny)):
            return False
        dot = 0.0
        for i in range(9):
            y[i] /= ny
            dot += y[i] * v[i]
        for i in range(9):
            v[i] = y[i]
        if 1.0 - abs(dot) < 1e-15:
            break
    return True
