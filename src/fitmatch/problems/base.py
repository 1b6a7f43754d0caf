"""The interface K-slack (and any LP-type outlier removal) needs from a problem.

A problem with N data and d unknowns ``w`` describes each datum ``i`` by one or more
linear rows sharing that datum's slack ``s_i``::

    A[r] @ w - s[owner[r]] <= b[r]        for every row r

so that datum i is fitted within the tolerance exactly when its rows hold with s_i = 0.
The tolerance eps is already folded into ``b`` (and into A, for quasi-convex residuals
such as the homography's (15)). Optional variable bounds ``lb <= w <= ub`` are part of
the problem. Everything is in the problem's own (possibly normalised) coordinates; the
problem converts the optimal ``w`` back to a user-facing model.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from fitmatch.errors import InputError

#: Reprojection error norms: "linf" ``max(|dx|, |dy|)`` (the paper's, linear rows) and "l2"
#: ``sqrt(dx^2 + dy^2)`` (one second-order cone per observation).
NORMS = ("linf", "l2")


def check_norm(norm) -> str:
    """``norm`` validated against :data:`NORMS`."""
    if norm not in NORMS:
        raise InputError(f"norm must be 'linf' or 'l2', got {norm!r}")
    return norm


def reprojection_error(diff: np.ndarray, norm: str) -> np.ndarray:
    """Per-row error of (M, 2) pixel differences in ``norm`` (inf where not finite).

    Examples
    --------
    >>> reprojection_error(np.array([[3., -4.]]), "linf").tolist(), reprojection_error(np.array([[3., -4.]]), "l2").tolist()
    ([4.0], [5.0])
    """
    with np.errstate(invalid="ignore"):
        err = np.max(np.abs(diff), axis=1) if norm == "linf" else np.sqrt(np.sum(diff * diff, axis=1))
    return np.where(np.isfinite(err), err, np.inf)


@dataclass(frozen=True)
class ResidualRows:
    """Linear rows ``A @ w - s[owner] <= b`` of all data of a problem.

    Attributes
    ----------
    A : scipy.sparse.csr_matrix, shape (R, d)
    b : ndarray, shape (R,)
    owner : ndarray of int64, shape (R,)
        The datum (0..N-1, in the caller's original order) each row belongs to.
    """

    A: sp.csr_matrix
    b: np.ndarray
    owner: np.ndarray

    def __post_init__(self):
        if self.A.shape[0] != self.b.shape[0] or self.b.shape[0] != self.owner.shape[0]:
            raise ValueError(f"ResidualRows: A has {self.A.shape[0]} rows, b {self.b.shape[0]}, "
                             f"owner {self.owner.shape[0]}")


def canonical_data_order(rows: ResidualRows, n_data: int) -> np.ndarray:
    """A permutation of the data that depends only on the values of their rows.

    ``order[j]`` is the datum placed j-th. The key of a datum is its number of rows and three
    fixed pseudo-random projections of its rows ``[A_r, b_r]`` (in the order the problem lists
    them), so the same data given in another order get the same canonical order (data with
    identical rows keep their relative order). An LP engine fed the data in this order sees
    the same LP whatever order the caller used, and a simplex solver then returns the same
    vertex: :func:`fitmatch.kslack` solves in this order.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> A = sp.csr_matrix(np.array([[1., 0.], [0., 1.], [1., 1.]]))
    >>> r1 = ResidualRows(A, np.zeros(3), np.array([0, 1, 2]))
    >>> r2 = ResidualRows(A[[2, 0, 1]], np.zeros(3), np.array([0, 1, 2]))   # data 2, 0, 1
    >>> o1, o2 = canonical_data_order(r1, 3), canonical_data_order(r2, 3)
    >>> [0, 1, 2][o1[0]] == [2, 0, 1][o2[0]]
    True
    """
    owner = np.asarray(rows.owner, dtype=np.int64)
    R, d = rows.A.shape
    G = np.random.default_rng(20110620).standard_normal((d + 1, 3))
    F = rows.A @ G[:d] + np.outer(rows.b, G[d])           # (R, 3) row projections
    grouped = np.argsort(owner, kind="stable")
    start = np.r_[0, np.cumsum(np.bincount(owner, minlength=n_data))]
    pos = np.empty(R, dtype=np.int64)
    pos[grouped] = np.arange(R) - start[owner[grouped]]  # position of each row within its datum
    weight = 1.0 + 0.6180339887 * pos
    keys = [np.bincount(owner, weights=F[:, c] * weight, minlength=n_data) for c in range(3)]
    counts = np.bincount(owner, minlength=n_data).astype(np.float64)
    return np.lexsort((np.arange(n_data), keys[2], keys[1], keys[0], counts)).astype(np.int64)


@dataclass(frozen=True)
class ConeRows:
    """Second-order cone rows of all data of a problem: for every cone ``c``::

        || F[start[c]:start[c+1]] @ w + g[start[c]:start[c+1]] ||_2 ** power
            <= h[c] @ w + k[c] + s[owner[c]]

    ``power=1`` is a second-order cone (e.g. the Euclidean reprojection error times the depth),
    ``power=2`` a rotated cone (a squared residual). With ``s = 0`` a datum's cones say exactly
    that it fits within the tolerance, as its linear rows do in :class:`ResidualRows`.

    Attributes
    ----------
    F : scipy.sparse.csr_matrix, shape (P, d)
    g : ndarray, shape (P,)
    start : ndarray of int64, shape (C + 1,)
        Cone c owns the rows ``start[c]:start[c+1]`` of ``F`` and ``g`` (at least one).
    h : scipy.sparse.csr_matrix, shape (C, d)
    k : ndarray, shape (C,)
    owner : ndarray of int64, shape (C,)
        The datum each cone belongs to.
    power : int
        1 or 2 (all cones).
    """

    F: sp.csr_matrix
    g: np.ndarray
    start: np.ndarray
    h: sp.csr_matrix
    k: np.ndarray
    owner: np.ndarray
    power: int = 1

    def __post_init__(self):
        C = self.owner.shape[0]
        if (self.start.shape != (C + 1,) or self.F.shape[0] != self.g.shape[0]
                or int(self.start[-1]) != self.F.shape[0] or self.h.shape[0] != C or self.k.shape != (C,)):
            raise ValueError(f"ConeRows: inconsistent shapes (F {self.F.shape}, g {self.g.shape}, "
                             f"start {self.start.shape}, h {self.h.shape}, k {self.k.shape}, owner {C})")
        if np.any(np.diff(self.start) < 1):
            raise ValueError("ConeRows: every cone needs at least one row")
        if self.power not in (1, 2):
            raise ValueError(f"ConeRows: power must be 1 or 2, got {self.power!r}")


class LinearResidualProblem(ABC):
    """A fitting problem whose per-datum feasibility is a set of linear rows.

    Subclasses set ``n_data``, ``n_vars`` and ``eps`` and implement the abstract methods.
    """

    n_data: int
    n_vars: int
    eps: float

    @abstractmethod
    def rows(self) -> ResidualRows:
        """All residual rows of all data (built once; callers select rows by owner)."""

    def cone_rows(self) -> ConeRows | None:
        """Second-order cone rows (e.g. ``norm="l2"``), or None (default: linear rows only).

        When a problem returns cones, :meth:`rows` holds only the linear rows that go with
        them (e.g. the depth range), and K-slack solves a second-order cone program
        (:mod:`fitmatch.engines.socp`) instead of the LP.
        """
        return None

    def affine_residuals(self) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray] | None:
        """``(F, g, start)`` when ``f_i(w) = ||F_i w + g_i||_2`` (rows ``start[i]:start[i+1]``
        of datum i), i.e. the residual is affine in w (default: None). Enables
        ``kslack(..., cost="squared")``.
        """
        return None

    def var_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds on ``w`` (default: free)."""
        return np.full(self.n_vars, -np.inf), np.full(self.n_vars, np.inf)

    @abstractmethod
    def model_from_vector(self, w: np.ndarray) -> Any:
        """The user-facing model (in the caller's units) for a solution vector ``w``."""

    def local_blocks(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Optional local variable blocks, for the LP engine's block working set.

        Returns None (default: no structure) or ``(var_block, data_block)``: int arrays of
        shape (n_vars,) and (n_data,), -1 meaning global, such that the rows of datum i involve
        only global variables and those of block ``data_block[i]`` (e.g. SfM: a point's three
        coordinates form its block, the translations are global).
        """
        return None

    def dependent_removals(self, alive: np.ndarray) -> np.ndarray:
        """Data that must leave together with removed ones.

        Called by the algorithms after each removal with ``alive`` (bool, (N,), original
        order); returns indices of alive data that cannot stay (e.g. SfM: the last
        observation of a point left with fewer than 2). Default: none.
        """
        return np.zeros(0, dtype=np.int64)

    def vector_residuals(self, w: np.ndarray) -> np.ndarray:
        """``residuals(model_from_vector(w))``; a problem that normalises its coordinates may
        evaluate it in its own frame, free of the rounding of the user-facing model.
        :func:`fitmatch.kslack` checks its result with this."""
        return np.asarray(self.residuals(self.model_from_vector(w)), dtype=np.float64)

    @abstractmethod
    def residuals(self, model: Any) -> np.ndarray:
        """Per-datum residual f_i(model), shape (N,), in the units of ``eps``.

        Datum i is an inlier of ``model`` exactly when ``residuals(model)[i] <= eps``
        (for problems with a sign condition such as cheirality, a violated condition
        gives ``inf``).
        """
