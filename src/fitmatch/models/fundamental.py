"""The fundamental-matrix model class: ``F`` (3x3, rank 2) with ``dst^T F src = 0``.

* cost: the Sampson distance in pixels, ``|q^T F p| / sqrt((Fp)_1² + (Fp)_2² + (F^T q)_1² + (F^T q)_2²)``
  (:func:`sampson_distance`): the first-order approximation of the distance of the match
  ``(p, q)`` in R⁴ to the variety ``q^T F p = 0``, i.e. of the smallest joint displacement of
  ``p`` and ``q`` in pixels that makes them consistent with F. Unlike the symmetric epipolar
  distance it does not blow up near the epipoles;
* minimal solver: 7 matches (:func:`seven_point`): the 2-dimensional null space of the 7x9
  normalised design matrix and the cubic ``det(α F1 + (1 - α) F2) = 0`` solved in closed form,
  up to 3 real solutions, each projected to rank 2 and checked against the oriented epipolar
  constraint; degenerate samples (all points of an image nearly collinear, or a design matrix of
  rank below 7, as when all 7 points lie on one plane with no noise) give no solution;
* polish: normalised 8-point least squares on the inliers, rank 2 enforced by SVD in the
  normalised coordinates (:func:`eight_point`, :func:`inlier_eight_point_refine`);
* refinement: Levenberg–Marquardt on the squared Sampson errors of the inliers over rank-2
  matrices (orthonormal representation ``U diag(1, σ, 0) Vᵀ``), :func:`refine_fundamental`.

A scene that is entirely planar does not determine F (every ``[e']_× H`` fits it); samples on one
plane of a non-planar scene give such an F of the plane, which still explains the plane's matches.
:func:`is_planar` reports whether matches are explained by one homography.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from fitmatch.errors import InputError
from fitmatch.geometry.epipolar import epipolar_band_pairs
from fitmatch.geometry.homography import dlt_homography, normalizing_transform, symmetric_transfer_error
from fitmatch.models.base import Model

_BIG = 1e6


def _homogeneous(p: np.ndarray) -> np.ndarray:
    return np.concatenate([p, np.ones(p.shape[:-1] + (1,))], axis=-1)


def _batched_normalizers(p: np.ndarray) -> np.ndarray:
    """Hartley similarities (K, 3, 3) of K point sets (K, n, 2)."""
    c = p.mean(axis=1)
    d = np.sqrt(((p - c[:, None]) ** 2).sum(axis=2)).mean(axis=1)
    s = np.where(d > 0, np.sqrt(2.0) / np.where(d > 0, d, 1.0), 1.0)
    T = np.zeros((len(p), 3, 3))
    T[:, 0, 0] = T[:, 1, 1] = s
    T[:, 0, 2] = -s * c[:, 0]
    T[:, 1, 2] = -s * c[:, 1]
    T[:, 2, 2] = 1.0
    return T


def _rank2_unit(F: np.ndarray) -> np.ndarray:
    """Nearest rank-2 matrices (Frobenius) of (K, 3, 3), scaled to unit norm."""
    U, s, Vt = np.linalg.svd(F)
    s[:, 2] = 0.0
    G = (U * s[:, None, :]) @ Vt
    n = np.linalg.norm(G.reshape(len(G), -1), axis=1)
    return G / np.where(n > 0, n, 1.0)[:, None, None]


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
    c3, c2, c1, c0 = (np.asarray(c, np.float64) for c in (c3, c2, c1, c0))
    K = c3.shape[0]
    out = np.full((K, 3), np.nan)
    scale = np.maximum.reduce([np.abs(c3), np.abs(c2), np.abs(c1), np.abs(c0)])
    cubic = np.abs(c3) > 1e-12 * scale
    with np.errstate(all="ignore"):
        a = np.where(cubic, c2 / c3, 0.0)
        b = np.where(cubic, c1 / c3, 0.0)
        c = np.where(cubic, c0 / c3, 0.0)
        # depressed cubic t³ + p t + q, x = t - a/3
        p = b - a * a / 3.0
        q = 2.0 * a ** 3 / 27.0 - a * b / 3.0 + c
        disc = (q / 2.0) ** 2 + (p / 3.0) ** 3
        one = cubic & (disc > 0)
        sq = np.sqrt(np.where(one, disc, 0.0))
        t1 = np.cbrt(-q / 2.0 + sq) + np.cbrt(-q / 2.0 - sq)
        out[one, 0] = (t1 - a / 3.0)[one]
        three = cubic & ~one
        m = 2.0 * np.sqrt(np.maximum(-p / 3.0, 0.0))
        arg = np.where(m > 0, 3.0 * q / (p * np.where(m > 0, m, 1.0)), 0.0)
        th = np.arccos(np.clip(arg, -1.0, 1.0)) / 3.0
        for k in range(3):
            out[three, k] = (m * np.cos(th - 2.0 * np.pi * k / 3.0) - a / 3.0)[three]
        # quadratic c2 x² + c1 x + c0 (or linear)
        quad = ~cubic & (np.abs(c2) > 1e-12 * scale)
        dq = c1 * c1 - 4.0 * c2 * c0
        okq = quad & (dq >= 0)
        sdq = np.sqrt(np.where(okq, dq, 0.0))
        den = np.where(okq, 2.0 * c2, 1.0)
        out[okq, 0] = ((-c1 + sdq) / den)[okq]
        out[okq, 1] = ((-c1 - sdq) / den)[okq]
        lin = ~cubic & ~quad & (np.abs(c1) > 1e-12 * scale)
        out[lin, 0] = (-c0 / np.where(lin, c1, 1.0))[lin]
        x = out
        f = ((c3[:, None] * x + c2[:, None]) * x + c1[:, None]) * x + c0[:, None]
        df = (3.0 * c3[:, None] * x + 2.0 * c2[:, None]) * x + c1[:, None]
        step = np.where(np.abs(df) > 0, f / np.where(np.abs(df) > 0, df, 1.0), 0.0)
        out = x - step
    return out


def _collinear(p: np.ndarray, rel: float) -> np.ndarray:
    """(K,) True where the K point sets (K, n, 2) are nearly collinear: the smaller singular value
    of the centred points is below ``rel`` times the larger."""
    c = p - p.mean(axis=1, keepdims=True)
    sv = np.linalg.svd(c, compute_uv=False)
    return sv[:, 1] <= rel * np.maximum(sv[:, 0], 1e-300)


def oriented_ok(F: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The oriented epipolar constraint (Chum, Werner, Matas 2004) for (K, 3, 3) models and their
    samples (K, n, 2): ``(e' × q) · (F p)`` has one sign over the sample, with ``e'`` the epipole
    of image 2 (``F^T e' = 0``). A sample violating it cannot be seen by two real cameras."""
    _, _, Vt = np.linalg.svd(np.transpose(F, (0, 2, 1)))
    e2 = Vt[:, 2]                                                 # (K, 3)
    p, q = _homogeneous(src), _homogeneous(dst)
    Fp = np.einsum("kij,knj->kni", F, p)
    s = np.einsum("kni,kni->kn", np.cross(e2[:, None, :], q), Fp)
    ref = s[:, :1]
    ok = np.all(s * ref >= 0, axis=1)
    return ok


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
        consistent.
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
    src = np.asarray(src, np.float64)
    dst = np.asarray(dst, np.float64)
    K = len(src)
    if K == 0:
        return np.zeros((0, 3, 3)), np.zeros(0, np.int64)
    ok = ~(_collinear(src, collinear_tol) | _collinear(dst, collinear_tol))
    T1, T2 = _batched_normalizers(src), _batched_normalizers(dst)
    a = np.einsum("kij,knj->kni", T1, _homogeneous(src))
    b = np.einsum("kij,knj->kni", T2, _homogeneous(dst))
    A = (b[:, :, :, None] * a[:, :, None, :]).reshape(K, 7, 9)   # row: kron(q, p), F row-major
    _, sv, Vt = np.linalg.svd(A, full_matrices=True)
    ok &= sv[:, 6] > 1e-10 * sv[:, 0]                             # rank 7: a 2-dimensional null space
    F1 = Vt[:, 7].reshape(K, 3, 3)
    F2 = Vt[:, 8].reshape(K, 3, 3)
    # p(α) = det(α F1 + (1 - α) F2) = c3 α³ + c2 α² + c1 α + c0 from its values at 0, 1, -1, 2
    D = F1 - F2
    d0, d1 = np.linalg.det(F2), np.linalg.det(F1)
    dm, d2 = np.linalg.det(F2 - D), np.linalg.det(F2 + 2.0 * D)
    c0 = d0
    c2 = 0.5 * (d1 + dm) - d0
    s = 0.5 * (d1 - dm)
    c3 = (d2 - d0 - 4.0 * c2 - 2.0 * s) / 6.0
    c1 = s - c3
    roots = cubic_real_roots(c3, c2, c1, c0)                      # (K, 3)
    kk, jj = np.nonzero(np.isfinite(roots) & ok[:, None])
    if len(kk) == 0:
        return np.zeros((0, 3, 3)), np.zeros(0, np.int64)
    al = roots[kk, jj]
    Fn = al[:, None, None] * F1[kk] + (1.0 - al)[:, None, None] * F2[kk]
    F = np.transpose(T2[kk], (0, 2, 1)) @ Fn @ T1[kk]
    F = _rank2_unit(F)
    good = np.all(np.isfinite(F).reshape(len(F), -1), axis=1)
    good &= oriented_ok(F, src[kk], dst[kk])
    # the same solution found twice (a double root) is kept once
    return F[good], kk[good].astype(np.int64)


def sampson_distance(models, src: np.ndarray, dst: np.ndarray, cap: float = np.inf) -> np.ndarray:
    """Sampson distances (pixels) of every match under every model, ``min(d, cap)``, shape (N, L).

    Examples
    --------
    >>> import numpy as np
    >>> F = np.array([[0., 0., 0.], [0., 0., -1.], [0., 1., 0.]])   # pure x-translation: y' = y
    >>> sampson_distance([F], np.array([[5., 2.]]), np.array([[9., 3.]])).round(6).tolist()
    [[0.707107]]
    """
    N = len(src)
    L = len(models)
    if L == 0:
        return np.empty((N, 0))
    Fs = np.asarray(models, np.float64).reshape(L, 3, 3)
    p, q = _homogeneous(np.asarray(src, np.float64)), _homogeneous(np.asarray(dst, np.float64))
    Fp = np.einsum("lij,nj->lni", Fs, p)                         # (L, N, 3)
    Ftq = np.einsum("lji,nj->lni", Fs, q)
    e = np.einsum("ni,lni->ln", q, Fp)
    with np.errstate(all="ignore"):
        den = Fp[..., 0] ** 2 + Fp[..., 1] ** 2 + Ftq[..., 0] ** 2 + Ftq[..., 1] ** 2
        d = np.abs(e) / np.sqrt(den)
    d[~(d < cap)] = cap
    return np.ascontiguousarray(d.T)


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
    F = T2.T @ _rank2_unit(Vt[-1].reshape(1, 3, 3))[0] @ T1
    return _rank2_unit(F[None])[0]


def inlier_eight_point_refine(models, src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int = 2,
                              min_inliers: int = 8) -> list[np.ndarray]:
    """Re-fit every model by the normalised 8-point method on its matches with Sampson distance below
    ``threshold``, ``iterations`` times (all models at once: one 9x9 normal matrix per model from
    per-match blocks, one batched eigen-decomposition). A model with fewer than ``min_inliers``
    inliers, or whose refit has fewer inliers than before, is kept.
    """
    K = len(models)
    if K == 0:
        return []
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    a = _homogeneous(src) @ T1.T
    b = _homogeneous(dst) @ T2.T
    r = (b[:, :, None] * a[:, None, :]).reshape(len(a), 9)
    blocks = (r[:, :, None] * r[:, None, :]).reshape(len(a), 81)
    cur = np.asarray(models, np.float64).reshape(K, 3, 3).copy()
    err = sampson_distance(cur, src, dst)
    n_in = (err < threshold).sum(axis=0)
    for _ in range(iterations):
        todo = n_in >= min_inliers
        if not todo.any():
            break
        W = (err[:, todo] < threshold).astype(np.float64)
        Mn = (W.T @ blocks).reshape(-1, 9, 9)
        _, vecs = np.linalg.eigh(Mn)
        Fn = vecs[:, :, 0].reshape(-1, 3, 3)
        Fc = _rank2_unit(T2.T[None] @ _rank2_unit(Fn) @ T1[None])     # rank 2 in normalised coordinates
        new_err = sampson_distance(Fc, src, dst)
        new_n = (new_err < threshold).sum(axis=0)
        better = new_n >= n_in[todo]
        idx = np.flatnonzero(todo)[better]
        cur[idx] = Fc[better]
        err[:, idx] = new_err[:, better]
        n_in[idx] = new_n[better]
    return [cur[k] for k in range(K)]


def _rotation(w: np.ndarray) -> np.ndarray:
    th = np.linalg.norm(w)
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    Kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(th) * Kx + (1.0 - np.cos(th)) * (Kx @ Kx)


def refine_fundamental(F: np.ndarray, src: np.ndarray, dst: np.ndarray, max_nfev: int = 50) -> np.ndarray:
    """F (rank 2, unit norm) lowering the summed Sampson distance of ``src -> dst`` from ``F``; ``F``
    itself if no lower one is found or there are fewer than 8 matches.

    Levenberg–Marquardt (``scipy.optimize.least_squares``) over rank-2 matrices in Hartley
    normalised coordinates, ``U R(u) diag(1, σ, 0) (V R(v))ᵀ`` (7 parameters: two rotation vectors
    and σ), on the signed Sampson errors in pixels (the squared Sampson error summed: the usual
    first-order Gold Standard cost); the result is returned only if it lowers the summed Sampson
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
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    F = np.asarray(F, np.float64)
    if len(src) < 8:
        return F
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    T1i, T2i = np.linalg.inv(T1), np.linalg.inv(T2)
    Fn = T2i.T @ F @ T1i
    U, s, Vt = np.linalg.svd(Fn)
    if not s[0] > 0:
        return F
    if np.linalg.det(U) < 0:
        U[:, 2] *= -1
    V = Vt.T
    if np.linalg.det(V) < 0:
        V[:, 2] *= -1
    p, q = _homogeneous(src), _homogeneous(dst)

    def model(x):
        G = (U @ _rotation(x[:3])) @ np.diag([1.0, x[6], 0.0]) @ (V @ _rotation(x[3:6])).T
        return T2.T @ G @ T1

    def resid(x):
        M = model(x)
        Fp, Ftq = p @ M.T, q @ M
        e = np.einsum("ni,ni->n", q, Fp)
        with np.errstate(all="ignore"):
            r = e / np.sqrt(Fp[:, 0] ** 2 + Fp[:, 1] ** 2 + Ftq[:, 0] ** 2 + Ftq[:, 1] ** 2)
        r[~np.isfinite(r)] = _BIG
        return r

    x0 = np.r_[np.zeros(6), s[1] / s[0]]
    try:
        sol = least_squares(resid, x0, method="lm", max_nfev=8 * max(2, int(max_nfev)))
    except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - optimiser failure keeps the start
        return F
    if not np.all(np.isfinite(sol.x)):
        return F
    G = _rank2_unit(model(sol.x)[None])[0]
    old = sampson_distance([F], src, dst).sum()
    new = sampson_distance([G], src, dst).sum()
    return G if new < old else F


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

    Notes
    -----
    PEARL's defaults: T = 5 px of Sampson distance, β = 40 (8·T), λ = 1 per Delaunay edge, 500
    proposals, each polished on its matches within 2·T, 2 restarts from the labelling's proposals.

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

    def __init__(self, collinear_tol: float = 1e-3):
        self.collinear_tol = float(collinear_tol)

    def solve_minimal(self, src, dst):
        return seven_point(src, dst, self.collinear_tol)

    def costs(self, models, src, dst, cap=np.inf):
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
        return _rank2_unit((A2.T @ np.asarray(model, dtype=np.float64) @ A1)[None])[0]

    def check(self, model, name):
        M = np.array(model, dtype=np.float64, copy=True)
        if M.shape != (3, 3) or not np.all(np.isfinite(M)):
            raise InputError(f"{name} must be a finite 3x3 array, got shape {M.shape}")
        sv = np.linalg.svd(M, compute_uv=False)
        if not sv[1] > 1e-12 * sv[0]:
            raise InputError(f"{name} has rank below 2: not a fundamental matrix")
        return _rank2_unit(M[None])[0]


FUNDAMENTAL = FundamentalModel()

__all__ = ["FundamentalModel", "FUNDAMENTAL", "seven_point", "eight_point", "sampson_distance",
           "inlier_eight_point_refine", "refine_fundamental", "cubic_real_roots", "oriented_ok", "is_planar"]
