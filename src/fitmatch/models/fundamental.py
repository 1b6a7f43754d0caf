"""The fundamental-matrix model class: ``F`` (3x3, rank 2) with ``dst^T F src = 0``.

* cost: the Sampson distance in pixels, ``|q^T F p| / sqrt((Fp)_1² + (Fp)_2² + (F^T q)_1² + (F^T q)_2²)``
  (:func:`sampson_distance`): the first-order approximation of the distance of the match
  ``(p, q)`` in R⁴ to the variety ``q^T F p = 0``, i.e. of the smallest joint displacement of
  ``p`` and ``q`` in pixels that makes them consistent with F. Unlike the symmetric epipolar
  distance it does not blow up near the epipoles;
* minimal solver: 7 matches (:func:`seven_point`): the 2-dimensional null space of the 7x9
  normalised design matrix and the cubic ``det(α F1 + (1 - α) F2) = 0`` solved in closed form,
  up to 3 real solutions, each projected to rank 2 and checked against the oriented epipolar
  constraint (a solution is rejected when a sample match lies at one of its epipoles: when one
  image point of the sample is matched twice, one root of the cubic always puts the epipole
  there, satisfying both matches whatever the rest); degenerate samples (all points of an image nearly collinear, or a design matrix of
  rank below 7, as when all 7 points lie on one plane with no noise) give no solution;
* polish: normalised 8-point least squares on the inliers (the smallest eigenvector of the normal
  matrix by inverse iteration from the model polished), rank 2 enforced by SVD in the
  normalised coordinates (:func:`eight_point`, :func:`inlier_eight_point_refine`);
* refinement: Levenberg–Marquardt on the squared Sampson errors of the inliers over rank-2
  matrices (orthonormal representation ``U diag(1, σ, 0) Vᵀ``), :func:`refine_fundamental`.

A scene that is entirely planar does not determine F (every ``[e']_× H`` fits it); samples on one
plane of a non-planar scene give such an F of the plane, which still explains the plane's matches.
:func:`is_planar` reports whether matches are explained by one homography.
"""

from __future__ import annotations

import numpy as np

from fitmatch.errors import InputError
from fitmatch.geometry.epipolar import epipolar_band_pairs
from fitmatch.geometry.homography import dlt_homography, normalizing_transform, symmetric_transfer_error
from fitmatch.models.base import Model
from fitmatch.models.fundamental_kernels import (check_rank2, cubic_roots_batch, lm_sampson, normal_matrices,
                                                 oriented_batch, polish_accept, rank2_unit_batch, sampson_matrix,
                                                 sampson_sum, seven_point_batch, smallest_eigvecs,
                                                 symmetric_epipolar_matrix)

def _homogeneous(p: np.ndarray) -> np.ndarray:
    return np.concatenate([p, np.ones(p.shape[:-1] + (1,))], axis=-1)


def cubic_real_roots(c3, c2, c1, c0) -> np.ndarray:
    """Real roots of ``c3 x³ + c2 x² + c1 x + c0`` for arrays of coefficients, in closed form
    (Cardano / trigonometric), one Newton step of polish; shape (K, 3), NaN where a root is
    missing. A (relatively) vanishing ``c3`` falls back to the quadratic.

    Examples
    --------
    >>> import numpy as np
    >>> r = cubic_real_roots(np.array([1.0]), np.array([-6.0]), np.array([11.0]), np.array([-6.0]))
    >>> np.sort(r[0]).round(9).tolist()
    [1.0, 2.0, 3.0]
    """
    c3, c2, c1, c0 = (np.ascontiguousarray(c, np.float64).reshape(-1) for c in (c3, c2, c1, c0))
    return cubic_roots_batch(c3, c2, c1, c0)


def oriented_ok(F: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The oriented epipolar constraint (Chum, Werner, Matas 2004) for (K, 3, 3) models and their
    samples (K, n, 2): ``(e' × q) · (F p)`` has one sign over the sample, with ``e'`` the epipole
    of image 2 (``F^T e' = 0``). A sample violating it cannot be seen by two real cameras."""
    F = np.ascontiguousarray(F, np.float64).reshape(-1, 3, 3)
    return oriented_batch(F, np.ascontiguousarray(src, np.float64), np.ascontiguousarray(dst, np.float64))


def seven_point(src: np.ndarray, dst: np.ndarray, collinear_tol: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Fundamental matrices of K 7-match samples at once (up to 3 each).

    Parameters
    ----------
    src, dst : ndarray (K, 7, 2)
    collinear_tol : float
        A sample whose points in either image have a spread ratio (smaller / larger singular
        value of the centred points) below this is degenerate.

    Returns
    -------
    F : ndarray (M, 3, 3)
        Rank 2, unit Frobenius norm, ``dst^T F src ≈ 0`` on the sample, oriented-constraint
        consistent, no sample match at an epipole (its oriented-constraint term within 1e-10
        of zero, relative).
    sample : ndarray (M,) int
        The sample of each solution (non-decreasing).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> X = np.c_[rng.uniform(-1, 1, (7, 2)), rng.uniform(4, 6, 7)]
    >>> p = X[:, :2] / X[:, 2:]
    >>> Y = X + [0.5, 0.1, 0.2]
    >>> q = Y[:, :2] / Y[:, 2:]
    >>> F, k = seven_point(p[None], q[None])
    >>> bool(len(F) >= 1 and np.abs(np.einsum("ni,ij,nj->n", np.c_[q, np.ones(7)], F[0], np.c_[p, np.ones(7)])).max() < 1e-9)
    True
    """
    src = np.ascontiguousarray(src, np.float64)
    dst = np.ascontiguousarray(dst, np.float64)
    if len(src) == 0:
        return np.zeros((0, 3, 3)), np.zeros(0, np.int64)
    return seven_point_batch(src, dst, float(collinear_tol))


def _distance_matrix(kernel, models, src, dst, cap):
    """(N, L) distances of every match under every model by a compiled kernel ``kernel(Fs, src,
    dst, cap)``; an empty model list gives an (N, 0) array."""
    src = np.ascontiguousarray(src, np.float64)
    dst = np.ascontiguousarray(dst, np.float64)
    if len(models) == 0:
        return np.empty((len(src), 0))
    Fs = np.ascontiguousarray(np.asarray(models, np.float64).reshape(-1, 3, 3))
    return kernel(Fs, src, dst, float(cap))


def sampson_distance(models, src: np.ndarray, dst: np.ndarray, cap: float = np.inf) -> np.ndarray:
    """Sampson distances (pixels) of every match under every model, ``min(d, cap)``, shape (N, L).

    Examples
    --------
    >>> import numpy as np
    >>> F = np.array([[0., 0., 0.], [0., 0., -1.], [0., 1., 0.]])   # pure x-translation: y' = y
    >>> sampson_distance([F], np.array([[5., 2.]]), np.array([[9., 3.]])).round(6).tolist()
    [[0.707107]]
    """
    return _distance_matrix(sampson_matrix, models, src, dst, cap)


def symmetric_epipolar_distance(models, src: np.ndarray, dst: np.ndarray, cap: float = np.inf) -> np.ndarray:
    """Half the symmetric epipolar distance (pixels) of every match under every model,
    ``½ √(d1² + d2²)`` (``d1``: distance of p to its epipolar line ``Fᵀq`` in image 1, ``d2``: of q
    to ``F p`` in image 2), ``min(d, cap)``, shape (N, L). It equals the Sampson distance
    ``d1 d2 / √(d1² + d2²)`` when ``d1 = d2`` and exceeds it otherwise (near an epipole one of the
    two distances is large while the Sampson distance stays below the smaller one).

    Examples
    --------
    >>> import numpy as np
    >>> F = np.array([[0., 0., 0.], [0., 0., -1.], [0., 1., 0.]])   # pure x-translation: y' = y
    >>> symmetric_epipolar_distance([F], np.array([[5., 2.]]), np.array([[9., 3.]])).round(6).tolist()
    [[0.707107]]
    """
    return _distance_matrix(symmetric_epipolar_matrix, models, src, dst, cap)


COSTS = ("sampson", "symmetric")


def eight_point(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Normalised 8-point fundamental matrix of >= 8 matches (rank 2, unit norm).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> X = np.c_[rng.uniform(-1, 1, (20, 2)), rng.uniform(4, 6, 20)]
    >>> Y = X + [0.5, 0.1, 0.2]
    >>> p, q = X[:, :2] / X[:, 2:], Y[:, :2] / Y[:, 2:]
    >>> bool(sampson_distance([eight_point(p, q)], p, q).max() < 1e-9)
    True
    """
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    if len(src) < 8:
        raise InputError(f"the 8-point method needs at least 8 matches, got {len(src)}")
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    a = _homogeneous(src) @ T1.T
    b = _homogeneous(dst) @ T2.T
    A = (b[:, :, None] * a[:, None, :]).reshape(len(a), 9)
    if weights is not None:
        A = A * np.sqrt(np.asarray(weights, np.float64))[:, None]
    _, _, Vt = np.linalg.svd(A, full_matrices=False)
    # rank 2 enforced in the normalised coordinates (Hartley): in pixels the entries of F differ by
    # orders of magnitude and the nearest rank-2 matrix there moves the small ones far
    F = T2.T @ rank2_unit_batch(Vt[-1].reshape(1, 3, 3))[0] @ T1
    return rank2_unit_batch(F[None])[0]


def inlier_eight_point_refine(models, src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int = 2,
                              min_inliers: int = 8) -> list[np.ndarray]:
    """Re-fit every model by the normalised 8-point method on its matches with Sampson distance below
    ``threshold``, ``iterations`` times (all models at once: one 9x9 normal matrix per model from
    per-match blocks, its smallest eigenvector by inverse iteration started at the model). A model
    with fewer than ``min_inliers`` inliers, or whose refit has fewer inliers than before, is kept.
    """
    K = len(models)
    if K == 0:
        return []
    src = np.ascontiguousarray(src, np.float64)
    dst = np.ascontiguousarray(dst, np.float64)
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    a = _homogeneous(src) @ T1.T
    b = _homogeneous(dst) @ T2.T
    R = np.ascontiguousarray((b[:, :, None] * a[:, None, :]).reshape(len(a), 9))
    cur = np.ascontiguousarray(np.asarray(models, np.float64).reshape(K, 3, 3)).copy()
    inl = sampson_matrix(cur, src, dst, np.inf) < threshold
    n_in = inl.sum(axis=0)
    frozen = np.zeros(K, np.bool_)     # the next round would repeat the last one: skipped
    T1i, T2iT = np.linalg.inv(T1), np.ascontiguousarray(np.linalg.inv(T2).T)
    for _ in range(iterations):
        todo = np.flatnonzero((n_in >= min_inliers) & ~frozen)
        if not len(todo):
            break
        Ms = normal_matrices(R, inl, todo)
        vecs, ok = smallest_eigvecs(Ms, cur, todo, T1i, T2iT)
        if not ok.all():
            vecs[~ok] = np.linalg.eigh(Ms[~ok])[1][:, :, :1]
        polish_accept(vecs, todo, T1, T2, src, dst, float(threshold), cur, inl, n_in, frozen)
    return [cur[k] for k in range(K)]


def refine_fundamental(F: np.ndarray, src: np.ndarray, dst: np.ndarray, max_nfev: int = 50) -> np.ndarray:
    """F (rank 2, unit norm) lowering the summed Sampson distance of ``src -> dst`` from ``F``; ``F``
    itself if no lower one is found or there are fewer than 8 matches.

    Levenberg–Marquardt (compiled, :func:`fitmatch.models.fundamental_kernels.lm_sampson`) over
    rank-2 matrices in Hartley normalised coordinates, ``U diag(1, σ, 0) Vᵀ`` (7 parameters per
    step: rotations of U and V and σ, analytic Jacobian), on the signed Sampson errors in pixels
    (the squared Sampson error summed: the usual first-order Gold Standard cost), at most
    ``max_nfev`` iterations; the result is returned only if it lowers the summed Sampson
    distance, PEARL's data term.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(2)
    >>> X = np.c_[rng.uniform(-1, 1, (40, 2)), rng.uniform(4, 6, 40)]
    >>> Y = X + [0.5, 0.1, 0.2]
    >>> p = 500 * X[:, :2] / X[:, 2:] + rng.normal(0, 0.5, (40, 2))
    >>> q = 500 * Y[:, :2] / Y[:, 2:] + rng.normal(0, 0.5, (40, 2))
    >>> F0 = eight_point(p, q)
    >>> F1 = refine_fundamental(F0, p, q)
    >>> bool(sampson_distance([F1], p, q).sum() <= sampson_distance([F0], p, q).sum())
    True
    """
    src, dst = np.ascontiguousarray(src, np.float64), np.ascontiguousarray(dst, np.float64)
    F = np.asarray(F, np.float64)
    if len(src) < 8 or not np.all(np.isfinite(F)):
        return F
    budget = max(2, int(max_nfev))
    G, ran = lm_sampson(np.ascontiguousarray(F), src, dst, budget, 8 * budget)
    if not ran or not np.all(np.isfinite(G)):
        return F
    return G if sampson_sum(G, src, dst) < sampson_sum(np.ascontiguousarray(F), src, dst) else F


def is_planar(src: np.ndarray, dst: np.ndarray, tol: float = 1.0) -> bool:
    """True when one homography (DLT) maps ``src`` to ``dst`` with every symmetric transfer error
    below ``tol`` px: the matches do not determine a fundamental matrix.

    Examples
    --------
    >>> import numpy as np
    >>> p = np.random.default_rng(0).uniform(0, 100, (10, 2))
    >>> is_planar(p, p + 3.0)
    True
    """
    if len(src) < 4:
        return True
    try:
        H = dlt_homography(np.asarray(src, np.float64), np.asarray(dst, np.float64))
    except InputError:
        return True
    with np.errstate(all="ignore"):
        return bool(np.all(symmetric_transfer_error(H, src, dst) < tol))


class FundamentalModel(Model):
    """Fundamental matrices for :func:`fitmatch.pearl` (``model="fundamental"``): ``dst^T F src = 0``.

    Costs are Sampson distances in pixels (:func:`sampson_distance`); proposals come from the
    7-point solver (:func:`seven_point`), polished by the inlier 8-point method
    (:func:`inlier_eight_point_refine`); :meth:`refine` is :func:`refine_fundamental`.

    Parameters
    ----------
    collinear_tol : float
        Degeneracy test of a 7-match sample (see :func:`seven_point`).
    cost : {"sampson", "symmetric"}
        PEARL's data term: the Sampson distance (default, :func:`sampson_distance`) or half the
        symmetric epipolar distance (:func:`symmetric_epipolar_distance`, pixels; equal to the
        Sampson distance when the two point–line distances are equal). Polish and refinement use
        the Sampson distance either way.

    Notes
    -----
    PEARL's defaults: T = 5 px of Sampson distance, β = 40 (8·T), λ = 1 per Delaunay edge, 500
    proposals, each polished on its matches within 2·T, 2 restarts from the labelling's proposals
    (with 10 split samples per model).

    Examples
    --------
    >>> m = FundamentalModel()
    >>> m.sample_size, m.min_matches
    (7, 8)
    """

    name = "fundamental"
    sample_size = 7
    min_matches = 8
    threshold = 5.0
    label_cost = 40.0
    smoothness = 1.0
    n_proposals = 500
    polish_radius = 2.0
    restarts = 2
    split_proposals = 10

    def __init__(self, collinear_tol: float = 1e-3, cost: str = "sampson"):
        if cost not in COSTS:
            raise InputError(f"cost must be one of {COSTS}, got {cost!r}")
        self.collinear_tol = float(collinear_tol)
        self.cost = cost

    def solve_minimal(self, src, dst):
        return seven_point(src, dst, self.collinear_tol)

    def costs(self, models, src, dst, cap=np.inf):
        if self.cost == "symmetric":
            return symmetric_epipolar_distance(models, src, dst, cap=cap)
        return sampson_distance(models, src, dst, cap=cap)

    def refine(self, model, src, dst, max_nfev=50):
        return refine_fundamental(model, src, dst, max_nfev=max_nfev)

    def polish(self, models, src, dst, threshold, iterations=2):
        return inlier_eight_point_refine(models, src, dst, threshold, iterations=iterations)

    def candidates(self, model, xy1, xy2, threshold):
        """The pairs of the two epipolar bands of width ``√2·threshold``: ``1/S² = 1/d1² + 1/d2²``
        (``S`` Sampson, ``d1``, ``d2`` the point-line distances in images 1, 2), so ``S < T``
        needs ``d2 < √2·T`` or ``d1 < √2·T`` (:func:`fitmatch.geometry.epipolar.epipolar_band_pairs`)."""
        F = np.asarray(model, np.float64)
        xy1, xy2 = np.asarray(xy1, np.float64), np.asarray(xy2, np.float64)
        n2 = len(xy2)
        band = np.sqrt(2.0) * float(threshold)
        ia, ja = epipolar_band_pairs(_homogeneous(xy1) @ F.T, xy2, band)     # q near F p
        jb, ib = epipolar_band_pairs(_homogeneous(xy2) @ F, xy1, band)       # p near F^T q
        key = np.unique(np.r_[ia * n2 + ja, ib * n2 + jb])
        return key // max(n2, 1), key % max(n2, 1)

    def translated(self, model, t1, t2):
        # (q - t2)^T F' (p - t1) = q^T F p with F' = A(t2)^T F A(t1), A(t) the translation by t
        A1 = np.array([[1.0, 0.0, t1[0]], [0.0, 1.0, t1[1]], [0.0, 0.0, 1.0]])
        A2 = np.array([[1.0, 0.0, t2[0]], [0.0, 1.0, t2[1]], [0.0, 0.0, 1.0]])
        return rank2_unit_batch((A2.T @ np.asarray(model, dtype=np.float64) @ A1)[None])[0]

    def check(self, model, name):
        M = np.array(model, dtype=np.float64, copy=True)
        if M.shape != (3, 3) or not np.all(np.isfinite(M)):
            raise InputError(f"{name} must be a finite 3x3 array, got shape {M.shape}")
        ok, G = check_rank2(M)
        if not ok:
            raise InputError(f"{name} has rank below 2: not a fundamental matrix")
        return G


FUNDAMENTAL = FundamentalModel()

__all__ = ["FundamentalModel", "FUNDAMENTAL", "seven_point", "eight_point", "sampson_distance",
           "symmetric_epipolar_distance",
           "inlier_eight_point_refine", "refine_fundamental", "cubic_real_roots", "oriented_ok", "is_planar"]
