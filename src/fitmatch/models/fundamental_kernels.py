"""Compiled kernels of the fundamental-matrix model class (:mod:`fitmatch.models.fundamental`).

Small dense linear algebra written out for 3x3 matrices (one-sided Jacobi SVD, determinants, the
rank-2 projection), so that the per-sample and per-model work runs without NumPy call overhead:

* :func:`seven_point_batch`: the 7-point solver over K samples (degeneracy tests, the null space of
  the 7x9 system by Gaussian elimination with complete pivoting (:func:`null2`), closed-form cubic,
  rank 2, oriented epipolar constraint with a root rejected when a sample match lies at its
  epipole);
* :func:`sampson_matrix`: the (N, L) Sampson-distance cost matrix;
* :func:`normal_matrices`, :func:`smallest_eigvecs`, :func:`polish_accept`: one round of the
  inlier 8-point polish (normal matrices of the inliers; their smallest eigenvectors by inverse
  iteration; rank-2 refits, their inliers and the keep-if-not-fewer rule);
* :func:`lm_sampson`: Levenberg–Marquardt on the signed Sampson errors over rank-2 matrices
  ``U diag(1, σ, 0) Vᵀ`` with an analytic Jacobian.

Every model is a 3x3 array, ``dst^T F src = 0``, points in pixels.

Examples
--------
>>> import numpy as np
>>> F = np.array([[0., 0., 0.], [0., 0., -1.], [0., 1., 0.]])
>>> sampson_matrix(F[None], np.array([[5., 2.]]), np.array([[9., 3.]]), np.inf).round(6).tolist()
[[0.707107]]
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fitmatch.geometry.small_linalg import cholesky_solve, smallest_eigvec

__all__ = ["svd3", "rank2_unit", "rank2_unit_batch", "cubic_roots", "cubic_roots_batch", "seven_point_batch",
           "null2", "sampson_matrix", "sampson_sum", "normal_matrices", "smallest_eigvecs", "polish_accept",
           "lm_sampson", "hartley", "oriented", "oriented_batch", "check_rank2", "big_residual"]

#: the residual that replaces a non-finite Sampson error inside the LM
big_residual = 1e6


@njit(cache=True, error_model="numpy")
def svd3(A):
    """SVD of a 3x3 matrix by one-sided Jacobi: ``A = U diag(s) Vᵀ``, ``s`` descending, U and V
    orthogonal (a column of U for a zero singular value completes the basis)."""
    B = A.copy()
    V = np.eye(3)
    for _ in range(60):
        rotated = False
        for pair in range(3):
            i = 0 if pair < 2 else 1
            j = 1 if pair == 0 else 2
            al = B[0, i] * B[0, i] + B[1, i] * B[1, i] + B[2, i] * B[2, i]
            be = B[0, j] * B[0, j] + B[1, j] * B[1, j] + B[2, j] * B[2, j]
            ga = B[0, i] * B[0, j] + B[1, i] * B[1, j] + B[2, i] * B[2, j]
            if ga == 0.0 or abs(ga) <= 1e-15 * math.sqrt(al * be):
                continue
            rotated = True
            zeta = (be - al) / (2.0 * ga)
            t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
            c = 1.0 / math.sqrt(1.0 + t * t)
            s = c * t
            for k in range(3):
                bi, bj = B[k, i], B[k, j]
                B[k, i] = c * bi - s * bj
                B[k, j] = s * bi + c * bj
                vi, vj = V[k, i], V[k, j]
                V[k, i] = c * vi - s * vj
                V[k, j] = s * vi + c * vj
        if not rotated:
            break
    sv = np.empty(3)
    for k in range(3):
        sv[k] = math.sqrt(B[0, k] * B[0, k] + B[1, k] * B[1, k] + B[2, k] * B[2, k])
    order = np.argsort(-sv)
    s = sv[order]
    U = np.zeros((3, 3))
    Vs = np.empty((3, 3))
    for c in range(3):
        o = order[c]
        for k in range(3):
            Vs[k, c] = V[k, o]
        if s[c] > 0:
            for k in range(3):
                U[k, c] = B[k, o] / s[c]
    # complete U where singular values vanish (relative to the largest)
    if not s[0] > 0:
        return np.eye(3), s, Vs
    if not s[1] > 1e-300 + 1e-15 * s[0]:
        # rank <= 1: any unit vector orthogonal to U[:, 0]
        j = 0
        for k in range(1, 3):
            if abs(U[k, 0]) < abs(U[j, 0]):
                j = k
        n = 0.0
        for k in range(3):
            U[k, 1] = (1.0 if k == j else 0.0) - U[j, 0] * U[k, 0]
            n += U[k, 1] * U[k, 1]
        n = math.sqrt(n)
        for k in range(3):
            U[k, 1] /= n
    if not s[2] > 1e-300 + 1e-15 * s[0]:
        U[0, 2] = U[1, 0] * U[2, 1] - U[2, 0] * U[1, 1]
        U[1, 2] = U[2, 0] * U[0, 1] - U[0, 0] * U[2, 1]
        U[2, 2] = U[0, 0] * U[1, 1] - U[1, 0] * U[0, 1]
    return U, s, Vs


@njit(cache=True, error_model="numpy")
def rank2_unit(F):
    """The nearest rank-2 matrix (Frobenius) of a 3x3 ``F``, unit norm, and the left null vector
    ``e'`` of it (``Gᵀ e' = 0``, unit): ``(G, e2)``."""
    U, s, V = svd3(F)
    return _rank2_of_svd(U, s, V)


@njit(cache=True, error_model="numpy")
def _rank2_of_svd(U, s, V):
    """:func:`rank2_unit` from the SVD ``svd3(F)``."""
    G = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            G[i, j] = s[0] * U[i, 0] * V[j, 0] + s[1] * U[i, 1] * V[j, 1]
    n = math.sqrt(np.sum(G * G))
    if n > 0:
        G /= n
    e2 = np.empty(3)
    e2[0] = U[1, 0] * U[2, 1] - U[2, 0] * U[1, 1]
    e2[1] = U[2, 0] * U[0, 1] - U[0, 0] * U[2, 1]
    e2[2] = U[0, 0] * U[1, 1] - U[1, 0] * U[0, 1]
    return G, e2


@njit(cache=True, error_model="numpy")
def rank2_unit_batch(F):
    """:func:`rank2_unit` of (K, 3, 3) matrices: (K, 3, 3)."""
    out = np.empty_like(F)
    for k in range(F.shape[0]):
        out[k] = rank2_unit(F[k])[0]
    return out


@njit(cache=True, error_model="numpy")
def cubic_roots(c3, c2, c1, c0, out):
    """Real roots of ``c3 x³ + c2 x² + c1 x + c0`` into ``out[:3]`` (NaN where missing), in closed
    form (Cardano / trigonometric) with one Newton step; a (relatively) vanishing ``c3`` falls
    back to the quadratic, then the linear equation."""
    out[0] = out[1] = out[2] = np.nan
    scale = max(max(abs(c3), abs(c2)), max(abs(c1), abs(c0)))
    if abs(c3) > 1e-12 * scale:
        a, b, c = c2 / c3, c1 / c3, c0 / c3
        p = b - a * a / 3.0
        q = 2.0 * a ** 3 / 27.0 - a * b / 3.0 + c
        disc = (q / 2.0) ** 2 + (p / 3.0) ** 3
        if disc > 0:
            sq = math.sqrt(disc)
            out[0] = np.cbrt(-q / 2.0 + sq) + np.cbrt(-q / 2.0 - sq) - a / 3.0
        elif disc == disc:
            m = 2.0 * math.sqrt(max(-p / 3.0, 0.0))
            arg = 3.0 * q / (p * m) if m > 0 else 0.0
            th = math.acos(min(max(arg, -1.0), 1.0)) / 3.0
            for k in range(3):
                out[k] = m * math.cos(th - 2.0 * math.pi * k / 3.0) - a / 3.0
    elif abs(c2) > 1e-12 * scale:
        dq = c1 * c1 - 4.0 * c2 * c0
        if dq >= 0:
            sdq = math.sqrt(dq)
            out[0] = (-c1 + sdq) / (2.0 * c2)
            out[1] = (-c1 - sdq) / (2.0 * c2)
    elif abs(c1) > 1e-12 * scale:
        out[0] = -c0 / c1
    for k in range(3):
        x = out[k]
        if x == x:
            f = ((c3 * x + c2) * x + c1) * x + c0
            df = (3.0 * c3 * x + 2.0 * c2) * x + c1
            if abs(df) > 0:
                out[k] = x - f / df


@njit(cache=True, error_model="numpy")
def _centroid(p):
    """Mean (cx, cy) of the points (n, 2), summed in order."""
    n = p.shape[0]
    cx = 0.0
    cy = 0.0
    for i in range(n):
        cx += p[i, 0]
        cy += p[i, 1]
    return cx / n, cy / n


@njit(cache=True, error_model="numpy")
def hartley(p):
    """Hartley's similarity of points (n, 2) as ``(s, cx, cy)``: ``T = [[s, 0, -s cx], [0, s, -s cy],
    [0, 0, 1]]``, mean distance to the centroid √2 (scale 1 for coincident points)."""
    n = p.shape[0]
    cx, cy = _centroid(p)
    d = 0.0
    for i in range(n):
        d += math.sqrt((p[i, 0] - cx) ** 2 + (p[i, 1] - cy) ** 2)
    d /= n
    s = math.sqrt(2.0) / d if d > 0 else 1.0
    return s, cx, cy


@njit(cache=True, error_model="numpy")
def _similarity(s, cx, cy):
    T = np.zeros((3, 3))
    T[0, 0] = T[1, 1] = s
    T[0, 2] = -s * cx
    T[1, 2] = -s * cy
    T[2, 2] = 1.0
    return T


@njit(cache=True, error_model="numpy")
def _collinear(p, rel):
    """The smaller singular value of the centred points (n, 2) below ``rel`` times the larger."""
    n = p.shape[0]
    cx, cy = _centroid(p)
    sxx = syy = sxy = 0.0
    for i in range(n):
        dx, dy = p[i, 0] - cx, p[i, 1] - cy
        sxx += dx * dx
        syy += dy * dy
        sxy += dx * dy
    h = 0.5 * (sxx + syy)
    r = math.sqrt(0.25 * (sxx - syy) ** 2 + sxy * sxy)
    lmax = h + r
    lmin = max(h - r, 0.0)
    return math.sqrt(lmin) <= rel * max(math.sqrt(lmax), 1e-300)


@njit(cache=True, error_model="numpy")
def _det3(A):
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
            - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@njit(cache=True, error_model="numpy")
def null2(A, tol, N):
    """An orthonormal basis ``N`` (2, 9) of the null space of a 7x9 matrix ``A`` of rank 7, by
    Gaussian elimination with complete pivoting (``A`` is overwritten). Returns False (``N``
    undefined) when a pivot falls to ``tol`` times the first one, i.e. the rank is below 7.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.random.default_rng(0).normal(size=(7, 9))
    >>> N = np.empty((2, 9))
    >>> null2(A.copy(), 1e-10, N), bool(np.abs(A @ N.T).max() < 1e-12), np.allclose(N @ N.T, np.eye(2))
    (True, True, True)
    """
    col = np.arange(9)
    p0 = 0.0
    for i in range(7):
        bi, bj, bv = i, i, -1.0
        for r in range(i, 7):
            for c in range(i, 9):
                v = abs(A[r, c])
                if v > bv:
                    bi, bj, bv = r, c, v
        if i == 0:
            p0 = bv
        if not bv > tol * p0:
            return False
        if bi != i:
            for c in range(9):
                A[i, c], A[bi, c] = A[bi, c], A[i, c]
        if bj != i:
            for r in range(7):
                A[r, i], A[r, bj] = A[r, bj], A[r, i]
            col[i], col[bj] = col[bj], col[i]
        piv = A[i, i]
        for r in range(i + 1, 7):
            f = A[r, i] / piv
            if f != 0.0:
                for c in range(i + 1, 9):
                    A[r, c] -= f * A[i, c]
            A[r, i] = 0.0
    # back-substitution: U1 y = -U2[:, j], unknowns 7 and 8 set to the unit vectors
    for j in range(2):
        y = np.zeros(9)
        y[7 + j] = 1.0
        for i in range(6, -1, -1):
            t = -A[i, 7 + j]
            for c in range(i + 1, 7):
                t -= A[i, c] * y[c]
            y[i] = t / A[i, i]
        for c in range(9):
            N[j, col[c]] = y[c]
    # Gram-Schmidt
    n0 = 0.0
    for c in range(9):
        n0 += N[0, c] * N[0, c]
    n0 = math.sqrt(n0)
    d = 0.0
    for c in range(9):
        N[0, c] /= n0
        d += N[0, c] * N[1, c]
    n1 = 0.0
    for c in range(9):
        N[1, c] -= d * N[0, c]
        n1 += N[1, c] * N[1, c]
    n1 = math.sqrt(n1)
    for c in range(9):
        N[1, c] /= n1
    return True


@njit(cache=True, error_model="numpy")
def seven_point_batch(src, dst, collinear_tol, svd=False):
    """The 7-point solver over K samples (K, 7, 2): models (M, 3, 3) (rank 2, unit norm, oriented
    constraint satisfied) and the sample of each (M,), see
    :func:`fitmatch.models.fundamental.seven_point`."""
    K = src.shape[0]
    Fout = np.empty((3 * K, 3, 3))
    kout = np.empty(3 * K, np.int64)
    m = 0
    A = np.empty((7, 9))
    N = np.empty((2, 9))
    roots = np.empty(3)
    for k in range(K):
        p, q = src[k], dst[k]
        if _collinear(p, collinear_tol) or _collinear(q, collinear_tol):
            continue
        s1, cx1, cy1 = hartley(p)
        s2, cx2, cy2 = hartley(q)
        for n in range(7):
            a0, a1 = s1 * p[n, 0] - s1 * cx1, s1 * p[n, 1] - s1 * cy1
            b0, b1 = s2 * q[n, 0] - s2 * cx2, s2 * q[n, 1] - s2 * cy2
            A[n, 0], A[n, 1], A[n, 2] = b0 * a0, b0 * a1, b0
            A[n, 3], A[n, 4], A[n, 5] = b1 * a0, b1 * a1, b1
            A[n, 6], A[n, 7], A[n, 8] = a0, a1, 1.0
        if svd:
            _, sv, Vt = np.linalg.svd(A)
            if not sv[6] > 1e-10 * sv[0]:
                continue
            N[0], N[1] = Vt[7], Vt[8]
        elif not null2(A, 1e-10, N):
            continue
        F1 = N[0].copy().reshape(3, 3)
        F2 = N[1].copy().reshape(3, 3)
        D = F1 - F2
        d0, d1 = _det3(F2), _det3(F1)
        dm, d2 = _det3(F2 - D), _det3(F2 + 2.0 * D)
        c0 = d0
        c2 = 0.5 * (d1 + dm) - d0
        sl = 0.5 * (d1 - dm)
        c3 = (d2 - d0 - 4.0 * c2 - 2.0 * sl) / 6.0
        c1 = sl - c3
        cubic_roots(c3, c2, c1, c0, roots)
        T1 = _similarity(s1, cx1, cy1)
        T2 = _similarity(s2, cx2, cy2)
        for r in range(3):
            al = roots[r]
            if not np.isfinite(al):
                continue
            Fn = al * F1 + (1.0 - al) * F2
            F = T2.T @ Fn @ T1
            if not np.all(np.isfinite(F)):
                continue
            G, e2 = rank2_unit(F)
            if not np.all(np.isfinite(G)):
                continue
            good = oriented(G, e2, p, q, 1e-10)
            if good:
                Fout[m] = G
                kout[m] = k
                m += 1
    return Fout[:m].copy(), kout[:m].copy()


@njit(cache=True, error_model="numpy")
def _epipolar_terms(F, x, y, u, v):
    """For the match (x, y) -> (u, v): ``F p`` = (f0, f1, f2), the first two entries of ``Fᵀ q`` =
    (g0, g1), and the algebraic error ``e = qᵀ F p`` (linear in F, so also their derivatives)."""
    f0 = F[0, 0] * x + F[0, 1] * y + F[0, 2]
    f1 = F[1, 0] * x + F[1, 1] * y + F[1, 2]
    f2 = F[2, 0] * x + F[2, 1] * y + F[2, 2]
    g0 = F[0, 0] * u + F[1, 0] * v + F[2, 0]
    g1 = F[0, 1] * u + F[1, 1] * v + F[2, 1]
    return f0, f1, f2, g0, g1, u * f0 + v * f1 + f2


@njit(cache=True, error_model="numpy")
def _sampson(F, x, y, u, v):
    f0, f1, f2, g0, g1, e = _epipolar_terms(F, x, y, u, v)
    return abs(e) / math.sqrt(f0 * f0 + f1 * f1 + g0 * g0 + g1 * g1)


@njit(cache=True, error_model="numpy")
def sampson_matrix(Fs, src, dst, cap):
    """Sampson distances (N, L) of N matches under L models (L, 3, 3), ``min(d, cap)``, non-finite
    distances ``cap``."""
    N, L = src.shape[0], Fs.shape[0]
    out = np.empty((N, L))
    for l in range(L):
        F = Fs[l]
        for n in range(N):
            d = _sampson(F, src[n, 0], src[n, 1], dst[n, 0], dst[n, 1])
            out[n, l] = d if d < cap else cap
    return out


@njit(cache=True, error_model="numpy")
def symmetric_epipolar_matrix(Fs, src, dst, cap):
    """Half symmetric epipolar distances (N, L), ``½ √(d1² + d2²)`` with ``d1`` the distance of p to
    the line ``Fᵀq`` and ``d2`` of q to ``F p``, ``min(d, cap)``, non-finite distances ``cap``."""
    N, L = src.shape[0], Fs.shape[0]
    out = np.empty((N, L))
    for l in range(L):
        F = Fs[l]
        for n in range(N):
            f0, f1, f2, g0, g1, e = _epipolar_terms(F, src[n, 0], src[n, 1], dst[n, 0], dst[n, 1])
            d = 0.5 * abs(e) * math.sqrt(1.0 / (g0 * g0 + g1 * g1) + 1.0 / (f0 * f0 + f1 * f1))
            out[n, l] = d if d < cap else cap
    return out


@njit(cache=True, error_model="numpy")
def sampson_sum(F, src, dst):
    """The summed Sampson distance of the matches under ``F`` (inf if any is not finite)."""
    t = 0.0
    for n in range(src.shape[0]):
        d = _sampson(F, src[n, 0], src[n, 1], dst[n, 0], dst[n, 1])
        t += d if d < np.inf else np.inf
    return t


@njit(cache=True, error_model="numpy")
def normal_matrices(R, inl, todo):
    """Normal matrices ``Σ r rᵀ`` (len(todo), 9, 9) of the inliers ``inl[:, k]`` (N, K) of the
    models ``todo``, from the 8-point rows ``R`` (N, 9)."""
    N = R.shape[0]
    out = np.zeros((len(todo), 9, 9))
    for t in range(len(todo)):
        k = todo[t]
        M = out[t]
        for n in range(N):
            if inl[n, k]:
                for i in range(9):
                    ri = R[n, i]
                    for j in range(i, 9):
                        M[i, j] += ri * R[n, j]
        for i in range(9):
            for j in range(i):
                M[i, j] = M[j, i]
    return out


@njit(cache=True, error_model="numpy")
def smallest_eigvecs(Ms, cur, todo, T1inv, T2invT):
    """The unit eigenvector of the smallest eigenvalue of each normal matrix ``Ms[t]`` (9x9), by
    inverse iteration (:func:`fitmatch.geometry.small_linalg.smallest_eigvec`) started at the
    model ``cur[todo[t]]`` in the normalised coordinates (``T2⁻ᵀ F T1⁻¹``): ``(vecs (T, 9, 1),
    ok (T,))``, ``ok[t]`` False where it failed (zero matrix, no Cholesky factor)."""
    T = len(todo)
    vecs = np.empty((T, 9, 1))
    ok = np.empty(T, np.bool_)
    L = np.empty((9, 9))
    v = np.empty(9)
    for t in range(T):
        Fn = T2invT @ cur[todo[t]] @ T1inv
        for i in range(3):
            for j in range(3):
                v[3 * i + j] = Fn[i, j]
        ok[t] = smallest_eigvec(Ms[t], v, L)
        for i in range(9):
            vecs[t, i, 0] = v[i]
    return vecs, ok


@njit(cache=True, error_model="numpy")
def polish_accept(vecs, todo, T1, T2, src, dst, thr, cur, inl, n_in, frozen):
    """One polish round after the eigenvectors: each ``todo[t]`` model's refit is the
    smallest eigenvector ``vecs[t, :, 0]``, projected to rank 2 in the normalised coordinates and
    mapped back (``T2ᵀ F T1``); it replaces ``cur[k]`` (with its inliers ``inl[:, k]`` and count ``n_in[k]``) when it has at least
    as many inliers below ``thr``. ``frozen[k]`` is set when the next round would repeat this one
    (refit rejected, or accepted with the same inlier set)."""
    N = src.shape[0]
    new = np.empty(N, np.bool_)
    for t in range(len(todo)):
        k = todo[t]
        Fn = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                Fn[i, j] = vecs[t, 3 * i + j, 0]
        Fn, _ = rank2_unit(Fn)      # rank 2 in the normalised coordinates, then back to pixels
        G, _ = rank2_unit(T2.T @ Fn @ T1)
        cnt = 0
        for n in range(N):
            d = _sampson(G, src[n, 0], src[n, 1], dst[n, 0], dst[n, 1])
            new[n] = d < thr
            cnt += new[n]
        if cnt >= n_in[k]:
            same = cnt == n_in[k]
            if same:
                for n in range(N):
                    if new[n] != inl[n, k]:
                        same = False
                        break
            cur[k] = G
            inl[:, k] = new
            n_in[k] = cnt
            frozen[k] = same
        else:
            frozen[k] = True


@njit(cache=True, error_model="numpy")
def _rot(w):
    """Rodrigues: the rotation of the rotation vector ``w``."""
    th = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    R = np.eye(3)
    if th < 1e-12:
        return R
    k0, k1, k2 = w[0] / th, w[1] / th, w[2] / th
    Kx = np.array([[0.0, -k2, k1], [k2, 0.0, -k0], [-k1, k0, 0.0]])
    return R + math.sin(th) * Kx + (1.0 - math.cos(th)) * (Kx @ Kx)


@njit(cache=True, error_model="numpy")
def _residuals(M, p, q, r):
    """Signed Sampson errors of the matches (homogeneous rows p, q) under M into ``r``; their
    summed square (non-finite errors count as :data:`big_residual`)."""
    c = 0.0
    for n in range(p.shape[0]):
        x, y = p[n, 0], p[n, 1]
        u, v = q[n, 0], q[n, 1]
        f0, f1, f2, g0, g1, e = _epipolar_terms(M, x, y, u, v)
        val = e / math.sqrt(f0 * f0 + f1 * f1 + g0 * g0 + g1 * g1)
        if not np.isfinite(val):
            val = big_residual
        r[n] = val
        c += val * val
    return c


@njit(cache=True, error_model="numpy")
def _jacobian(M, dM, p, q, J):
    """J[n, k] = d r_n / d θ_k for the Sampson residuals, with ``dM[k] = dM/dθ_k``."""
    P = dM.shape[0]
    for n in range(p.shape[0]):
        x, y = p[n, 0], p[n, 1]
        u, v = q[n, 0], q[n, 1]
        f0, f1, f2, g0, g1, e = _epipolar_terms(M, x, y, u, v)
        den = f0 * f0 + f1 * f1 + g0 * g0 + g1 * g1
        sd = math.sqrt(den)
        if not (sd > 0 and np.isfinite(e / sd)):
            for k in range(P):
                J[n, k] = 0.0
            continue
        a = 1.0 / sd
        b = e / (den * sd)
        for k in range(P):
            df0, df1, df2, dg0, dg1, de = _epipolar_terms(dM[k], x, y, u, v)
            dden = f0 * df0 + f1 * df1 + g0 * dg0 + g1 * dg1     # half the derivative of den
            J[n, k] = a * de - b * dden


@njit(cache=True, error_model="numpy")
def _build(T1, T2, U, sig, V):
    """``T2ᵀ U diag(1, sig, 0) Vᵀ T1``."""
    G = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            G[i, j] = U[i, 0] * V[j, 0] + sig * U[i, 1] * V[j, 1]
    return T2.T @ G @ T1


@njit(cache=True, error_model="numpy")
def lm_sampson(F, src, dst, max_iter, max_eval):
    """Levenberg–Marquardt on the signed Sampson errors of ``src -> dst`` (n >= 8) started at
    ``F``, over rank-2 matrices ``T2ᵀ U diag(1, σ, 0) Vᵀ T1`` in Hartley-normalised coordinates
    (U, V updated by rotations after every accepted step, an analytic Jacobian in the 7 step
    parameters); at most ``max_iter`` Jacobians and ``max_eval`` residual evaluations. Returns
    the final rank-2 unit-norm matrix and whether the optimiser ran (False: ``F`` unusable)."""
    n = src.shape[0]
    s1, cx1, cy1 = hartley(src)
    s2, cx2, cy2 = hartley(dst)
    T1 = _similarity(s1, cx1, cy1)
    T2 = _similarity(s2, cx2, cy2)
    T1i = np.array([[1.0 / s1, 0.0, cx1], [0.0, 1.0 / s1, cy1], [0.0, 0.0, 1.0]])
    T2i = np.array([[1.0 / s2, 0.0, cx2], [0.0, 1.0 / s2, cy2], [0.0, 0.0, 1.0]])
    Fn = T2i.T @ F @ T1i
    U, s, V = svd3(Fn)
    if not s[0] > 0 or not np.all(np.isfinite(s)):
        return F.copy(), False
    if _det3(U) < 0:
        U[:, 2] *= -1.0
    if _det3(V) < 0:
        V[:, 2] *= -1.0
    sig = s[1] / s[0]
    p = np.empty((n, 3))
    q = np.empty((n, 3))
    for i in range(n):
        p[i, 0], p[i, 1], p[i, 2] = src[i, 0], src[i, 1], 1.0
        q[i, 0], q[i, 1], q[i, 2] = dst[i, 0], dst[i, 1], 1.0
    r = np.empty(n)
    r_try = np.empty(n)
    J = np.empty((n, 7))
    dM = np.empty((7, 3, 3))
    M = _build(T1, T2, U, sig, V)
    cost = _residuals(M, p, q, r)
    n_eval = 1
    lam = 1e-3
    gen = np.zeros((3, 3, 3))            # [e_k]_x
    gen[0, 2, 1], gen[0, 1, 2] = 1.0, -1.0
    gen[1, 0, 2], gen[1, 2, 0] = 1.0, -1.0
    gen[2, 1, 0], gen[2, 0, 1] = 1.0, -1.0
    E22 = np.zeros((3, 3))
    E22[1, 1] = 1.0
    S = np.zeros((3, 3))
    step = np.zeros(7)
    A = np.empty((7, 7))
    mg = np.empty(7)
    for _ in range(max_iter):
        S[0, 0], S[1, 1] = 1.0, sig
        for k in range(3):
            dM[k] = T2.T @ (U @ gen[k] @ S @ V.T) @ T1
            dM[3 + k] = T2.T @ (U @ S @ gen[k].T @ V.T) @ T1
        dM[6] = T2.T @ (U @ E22 @ V.T) @ T1
        _jacobian(M, dM, p, q, J)
        H = J.T @ J
        g = J.T @ r
        gmax = 0.0
        dmax = 0.0
        for k in range(7):
            gmax = max(gmax, abs(g[k]) / math.sqrt(max(H[k, k], 1e-300)))
            dmax = max(dmax, H[k, k])
            mg[k] = -g[k]
        if gmax <= 1e-12 * math.sqrt(max(cost, 1e-300)):
            break
        improved = False
        converged = False
        while n_eval < max_eval:
            A[:, :] = H
            for k in range(7):
                A[k, k] += lam * max(H[k, k], 1e-12 * dmax)
            if cholesky_solve(A, mg, step) and np.all(np.isfinite(step)):
                Un = U @ _rot(step[0:3])
                Vn = V @ _rot(step[3:6])
                sn = sig + step[6]
                Mn = _build(T1, T2, Un, sn, Vn)
                c_new = _residuals(Mn, p, q, r_try)
                n_eval += 1
                if c_new < cost:
                    rel = (cost - c_new) / max(cost, 1e-300)
                    U, V, sig, M, cost = Un, Vn, sn, Mn, c_new
                    r[:] = r_try
                    lam = max(lam * 0.1, 1e-12)
                    improved = True
                    converged = rel < 1e-12 or math.sqrt(step @ step) < 1e-12
                    break
            lam *= 10.0
            if lam > 1e16:
                break
        if not improved or converged:
            break
    G, _ = rank2_unit(M)
    return G, True


@njit(cache=True, error_model="numpy")
def cubic_roots_batch(c3, c2, c1, c0):
    """:func:`cubic_roots` of K coefficient sets: (K, 3), NaN where a root is missing."""
    out = np.empty((len(c3), 3))
    for k in range(len(c3)):
        cubic_roots(c3[k], c2[k], c1[k], c0[k], out[k])
    return out


@njit(cache=True, error_model="numpy")
def oriented(G, e2, p, q, zero_tol=-1.0):
    """The oriented epipolar constraint of the samples p, q (n, 2) under ``G`` (unit norm) with
    left null vector ``e2`` (unit): the signs of ``(e' × q) · (G p)`` agree. A match whose term is
    at most ``zero_tol·|(x, y, 1)|·|(u, v, 1)|`` in magnitude (it lies at an epipole, up to
    rounding) fails the test when ``zero_tol >= 0``, and is left out of the sign comparison
    when ``zero_tol`` is negative (the default)."""
    ref = 0.0
    for n in range(p.shape[0]):
        x, y = p[n, 0], p[n, 1]
        u, v = q[n, 0], q[n, 1]
        g0 = G[0, 0] * x + G[0, 1] * y + G[0, 2]
        g1 = G[1, 0] * x + G[1, 1] * y + G[1, 2]
        g2 = G[2, 0] * x + G[2, 1] * y + G[2, 2]
        sn = (e2[1] - e2[2] * v) * g0 + (e2[2] * u - e2[0]) * g1 + (e2[0] * v - e2[1] * u) * g2
        if zero_tol >= 0 and not abs(sn) > zero_tol * math.sqrt((x * x + y * y + 1.0) * (u * u + v * v + 1.0)):
            return False
        if ref == 0.0:
            ref = sn
        elif not sn * ref >= 0:
            return False
    return True


@njit(cache=True, error_model="numpy")
def oriented_batch(F, src, dst):
    """:func:`oriented` for K models (K, 3, 3) of rank 2 and their samples (K, n, 2), the left null
    vector of each from its SVD."""
    K = F.shape[0]
    out = np.empty(K, np.bool_)
    for k in range(K):
        U, _, _ = svd3(F[k])
        e2 = np.empty(3)
        e2[0] = U[1, 0] * U[2, 1] - U[2, 0] * U[1, 1]
        e2[1] = U[2, 0] * U[0, 1] - U[0, 0] * U[2, 1]
        e2[2] = U[0, 0] * U[1, 1] - U[1, 0] * U[0, 1]
        out[k] = oriented(F[k], e2, src[k], dst[k])
    return out


@njit(cache=True, error_model="numpy")
def check_rank2(M):
    """``(ok, G)``: whether the 3x3 ``M`` has rank >= 2 (second singular value above 1e-12 times
    the first) and its nearest rank-2 unit-norm matrix."""
    U, s, V = svd3(M)
    G, _ = _rank2_of_svd(U, s, V)
    return s[1] > 1e-12 * s[0], G
