"""The compiled fundamental-matrix kernels (fitmatch.models.fundamental_kernels) against independent
references: NumPy's SVD, OpenCV's FM_7POINT and FM_8POINT, a NumPy version of the inlier 8-point polish, SciPy's
Levenberg–Marquardt on the Sampson error, and the Sampson formula written out."""

import cv2
import numpy as np
import pytest
from scipy.optimize import least_squares

from fitmatch.datasets.synthetic import planted_motions
from fitmatch.models.fundamental import (eight_point, inlier_eight_point_refine, refine_fundamental, sampson_distance,
                                         seven_point)
from fitmatch.models.fundamental_kernels import check_rank2, hartley, null2, oriented, rank2_unit, seven_point_batch, svd3


def _hom(p):
    return np.c_[p, np.ones(len(p))]


def _same_up_to_sign(A, B):
    return min(np.abs(A - B).max(), np.abs(A + B).max())


def test_svd3_against_numpy_on_general_scaled_and_rank_deficient_matrices():
    rng = np.random.default_rng(0)
    mats = [rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-6, 6) for _ in range(300)]
    mats += [np.outer(rng.normal(size=3), rng.normal(size=3)) + np.outer(rng.normal(size=3), rng.normal(size=3))
             for _ in range(50)]                                   # rank 2
    mats += [np.outer(rng.normal(size=3), rng.normal(size=3)) for _ in range(20)]   # rank 1
    mats += [np.diag([3.0, 2.0, 1e-9]) @ np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(20)]
    mats += [np.zeros((3, 3)), np.diag([1.0, 1.0, 1.0]), np.diag([2.0, 2.0, 0.0])]
    for A in mats:
        U, s, V = svd3(A)
        ref = np.linalg.svd(A, compute_uv=False)
        np.testing.assert_allclose(s, ref, rtol=1e-12, atol=1e-14 * max(ref[0], 1e-300))
        np.testing.assert_allclose(U @ np.diag(s) @ V.T, A, atol=1e-13 * max(ref[0], 1e-300))
        np.testing.assert_allclose(V.T @ V, np.eye(3), atol=1e-13)
        np.testing.assert_allclose(U.T @ U, np.eye(3), atol=1e-12)


def test_rank2_projection_and_check_against_numpy():
    rng = np.random.default_rng(1)
    for _ in range(200):
        A = rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-3, 3)
        u, s, vt = np.linalg.svd(A)
        ref = u @ np.diag([s[0], s[1], 0.0]) @ vt
        ref /= np.linalg.norm(ref)
        G, e2 = rank2_unit(A)
        assert _same_up_to_sign(G, ref) < 1e-12
        np.testing.assert_allclose(np.abs(e2), np.abs(u[:, 2]), atol=1e-9)   # left null vector
        assert np.abs(G.T @ e2).max() < 1e-12
        ok, G2 = check_rank2(A)
        assert ok and np.array_equal(G, G2)
    ok, _ = check_rank2(np.outer([1.0, 2.0, 3.0], [1.0, 0.0, 1.0]))
    assert not ok


def test_sampson_matrix_against_the_formula_with_cap_and_nan():
    rng = np.random.default_rng(2)
    F = rng.normal(size=(5, 3, 3))
    p, q = rng.uniform(0, 500, (40, 2)), rng.uniform(0, 500, (40, 2))
    P, Q = _hom(p), _hom(q)
    ref = np.empty((40, 5))
    for k in range(5):
        Fp, Ftq = P @ F[k].T, Q @ F[k]
        ref[:, k] = np.abs((Q * Fp).sum(1)) / np.sqrt(Fp[:, 0] ** 2 + Fp[:, 1] ** 2 + Ftq[:, 0] ** 2 + Ftq[:, 1] ** 2)
    np.testing.assert_allclose(sampson_distance(F, p, q), ref, rtol=1e-12)
    cap = float(np.median(ref))
    np.testing.assert_allclose(sampson_distance(F, p, q, cap=cap), np.minimum(ref, cap), rtol=1e-12)
    Fz = F.copy()
    Fz[0] = 0.0                                                   # 0/0: NaN -> cap
    assert np.all(sampson_distance(Fz, p, q, cap=7.0)[:, 0] == 7.0)


@pytest.mark.parametrize("noise", [0.0, 0.3])
def test_eight_point_against_opencv_fm_8point(noise):
    src, dst, _, Fs = planted_motions(seed=4, n_motions=1, per_motion=60, n_outliers=0, noise=noise)
    F = eight_point(src, dst)
    cv, _ = cv2.findFundamentalMat(src, dst, cv2.FM_8POINT)
    if noise == 0.0:
        assert _same_up_to_sign(F, cv / np.linalg.norm(cv)) < 1e-5    # OpenCV is accurate to ~2e-7 here
        assert _same_up_to_sign(F, Fs[0] / np.linalg.norm(Fs[0])) < 1e-10
    else:   # OpenCV enforces rank 2 in normalised coordinates, we in pixels: close, not equal
        d_cv = sampson_distance([cv], src, dst)[:, 0]
        d = sampson_distance([F], src, dst)[:, 0]
        assert np.median(d) < 1.25 * np.median(d_cv) and np.median(d) < 0.5


def _polish_reference(models, src, dst, thr, iterations, min_inliers=8):
    """The inlier 8-point polish in plain NumPy: every round re-fits every model with enough
    inliers (SVD of its inliers' design matrix), keeping refits that lose no inliers."""
    out = []
    for F in models:
        F = np.asarray(F, float)
        n_in = (sampson_distance([F], src, dst)[:, 0] < thr).sum()
        for _ in range(iterations):
            inl = sampson_distance([F], src, dst)[:, 0] < thr
            if inl.sum() < min_inliers:
                break
            G = _eight_point_all_pixels(src, dst, inl)
            n_new = (sampson_distance([G], src, dst)[:, 0] < thr).sum()
            if n_new >= n_in:
                F, n_in = G, n_new
        out.append(F)
    return out


def _eight_point_all_pixels(src, dst, inl):
    # Hartley normalisation from ALL matches (as the polish does), rows of the inliers only
    def T(p):
        c = p.mean(0)
        s = np.sqrt(2) / np.sqrt(((p - c) ** 2).sum(1)).mean()
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])
    T1, T2 = T(src), T(dst)
    a, b = _hom(src) @ T1.T, _hom(dst) @ T2.T
    A = (b[:, :, None] * a[:, None, :]).reshape(len(a), 9)[inl]
    Fn = np.linalg.svd(A)[2][-1].reshape(3, 3)
    u, s, vt = np.linalg.svd(Fn)          # rank 2 in the normalised coordinates (Hartley)
    G = T2.T @ (u @ np.diag([s[0], s[1], 0]) @ vt) @ T1
    return G / np.linalg.norm(G)


def test_inlier_polish_against_a_numpy_reference():
    src, dst, lab, _ = planted_motions(seed=7, n_motions=2, per_motion=70, n_outliers=30, noise=0.5)
    rng = np.random.default_rng(3)
    from fitmatch.models.fundamental import seven_point
    idx = np.array([np.flatnonzero(lab == 1 + (j % 2))[rng.choice(70, 7, replace=False)] for j in range(30)])
    props, _ = seven_point(src[idx], dst[idx])
    for iters in (1, 3):
        got = inlier_eight_point_refine(props, src, dst, 2.0, iterations=iters)
        ref = _polish_reference(props, src, dst, 2.0, iters)
        for G, R in zip(got, ref):
            # the inverse iteration stops when its direction turns by less than ~4.5e-8 rad
            # (1 - |cos| < 1e-15); the reference takes LAPACK's SVD
            assert _same_up_to_sign(G, R) < 1e-7


def _scipy_sampson_lm(F, src, dst):
    """An independent rank-2 LM: F = T2^T (U R(a) diag(1, s, 0) (V R(b))^T) T1 with SciPy's
    Rodrigues rotations, finite-difference Jacobian, tight tolerances."""
    from scipy.spatial.transform import Rotation

    def T(p):
        c = p.mean(0)
        s = np.sqrt(2) / np.sqrt(((p - c) ** 2).sum(1)).mean()
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])
    T1, T2 = T(src), T(dst)
    U, s, Vt = np.linalg.svd(np.linalg.inv(T2).T @ F @ np.linalg.inv(T1))
    U *= np.sign(np.linalg.det(U))
    V = Vt.T * np.sign(np.linalg.det(Vt))
    P, Q = _hom(src), _hom(dst)

    def model(x):
        G = U @ Rotation.from_rotvec(x[:3]).as_matrix() @ np.diag([1, x[6], 0]) \
            @ (V @ Rotation.from_rotvec(x[3:6]).as_matrix()).T
        return T2.T @ G @ T1

    def resid(x):
        M = model(x)
        Fp, Ftq = P @ M.T, Q @ M
        return (Q * Fp).sum(1) / np.sqrt(Fp[:, 0] ** 2 + Fp[:, 1] ** 2 + Ftq[:, 0] ** 2 + Ftq[:, 1] ** 2)

    sol = least_squares(resid, np.r_[np.zeros(6), s[1] / s[0]], method="lm", xtol=1e-14, ftol=1e-14,
                        gtol=1e-14, max_nfev=20000)
    M = model(sol.x)
    return M / np.linalg.norm(M)


@pytest.mark.parametrize("seed", range(3))
def test_lm_reaches_scipys_sampson_optimum(seed):
    src, dst, _, _ = planted_motions(seed=seed, n_motions=1, per_motion=80, n_outliers=0, noise=1.0)
    F0 = eight_point(src, dst)
    ours = refine_fundamental(F0, src, dst, max_nfev=200)
    ref = _scipy_sampson_lm(F0, src, dst)

    def sq(F):
        return float((sampson_distance([F], src, dst)[:, 0] ** 2).sum())
    assert sq(ours) <= sq(ref) * (1 + 1e-7)
    assert sq(ours) < sq(F0)
    assert _same_up_to_sign(ours, ref) < 1e-5
    assert abs(np.linalg.det(ours)) < 1e-12 and abs(np.linalg.norm(ours) - 1) < 1e-12


def _seven_by_nine(p, q):
    """The Hartley-normalised 7x9 system of a 7-match sample, as the 7-point solver builds it."""
    s1, cx1, cy1 = hartley(p)
    s2, cx2, cy2 = hartley(q)
    a, b = s1 * (p - [cx1, cy1]), s2 * (q - [cx2, cy2])
    return np.c_[b[:, :1] * a, b[:, :1], b[:, 1:] * a, b[:, 1:], a, np.ones(7)]


def test_null2_spans_the_svd_null_space_and_detects_rank_deficiency():
    rng = np.random.default_rng(5)
    systems = [rng.normal(size=(7, 9)) * 10.0 ** rng.uniform(-5, 5) for _ in range(200)]
    for seed in range(100):    # the systems of real 7-point samples (noisy, well and badly conditioned)
        src, dst, _, _ = planted_motions(seed=seed, n_motions=1, per_motion=7, n_outliers=0, noise=seed % 3 * 0.5)
        systems.append(_seven_by_nine(src, dst))
    N = np.empty((2, 9))
    for A in systems:
        assert null2(A.copy(), 1e-10, N)
        _, sv, Vt = np.linalg.svd(A)
        ref = Vt[7:]
        np.testing.assert_allclose(N @ N.T, np.eye(2), atol=1e-12)
        # same span: the projector onto one space equals the projector onto the other
        cond = sv[0] / sv[6]
        np.testing.assert_allclose(N.T @ N, ref.T @ ref, atol=1e-13 * cond)
        assert np.abs(A @ N.T).max() <= 1e-13 * cond * sv[0]
    for r in range(7):         # rank below 7 (r independent rows, the rest their combinations)
        B = rng.normal(size=(r, 9))
        A = rng.normal(size=(7, r)) @ B if r else np.zeros((7, 9))
        assert not null2(A, 1e-10, N)


def test_seven_point_solutions_match_opencv_fm_7point_and_satisfy_the_constraints():
    rng = np.random.default_rng(9)
    src, dst, _, _ = planted_motions(seed=9, n_motions=1, per_motion=300, n_outliers=100, noise=1.0)
    idx = np.array([rng.choice(len(src), 7, replace=False) for _ in range(150)])
    F, k = seven_point(src[idx], dst[idx])
    n_kept = 0
    for j in range(len(idx)):
        p, q = src[idx[j]], dst[idx[j]]
        cv, _ = cv2.findFundamentalMat(p, q, cv2.FM_7POINT)
        cv = cv.reshape(-1, 3, 3)
        # OpenCV's real roots that pass the oriented constraint are exactly our solutions
        cv = [G for G, e2 in (rank2_unit(G) for G in cv) if oriented(G, e2, p, q)]
        ours = F[k == j]
        n_kept += len(ours)
        assert len(ours) == len(cv)
        for Fj in ours:
            # OpenCV's roots are only good to ~1e-4 on noisy samples (its residuals ~1e-5, ours ~1e-12)
            assert min(_same_up_to_sign(Fj, G) for G in cv) < 1e-3
            sv = np.linalg.svd(Fj, compute_uv=False)
            assert sv[2] <= 1e-12 * sv[0]
            # the 7 constraints, relative to the size of the terms
            scale = np.abs(_hom(q)).max(1) * np.abs(_hom(p)).max(1)
            assert np.all(np.abs(np.einsum("ni,ij,nj->n", _hom(q), Fj, _hom(p))) <= 1e-8 * scale)
    assert n_kept > 100     # the comparison ran on many solutions


def _near_degenerate_samples(seed, per_kind=150):
    """7-match samples of a noisy two-motion scene with outliers, as drawn, and altered the ways real
    match sets are: one image point matched twice (in either image, or both), three matches on one
    point, a near-duplicate, pixel-rounded coordinates."""
    rng = np.random.default_rng(seed)
    src, dst, _, _ = planted_motions(seed=seed, n_motions=2, per_motion=60, n_outliers=30, noise=0.5)
    S, D = [], []
    for kind in range(7):
        for _ in range(per_kind):
            idx = rng.choice(len(src), 7, replace=False)
            p, q = src[idx].copy(), dst[idx].copy()
            if kind == 1:
                q[1] = q[0]
            elif kind == 2:
                p[1] = p[0]
            elif kind == 3:
                q[1], p[3] = q[0], p[2]
            elif kind == 4:
                p, q = np.round(p), np.round(q)
            elif kind == 5:
                q[1] = q[0] + rng.normal(0, 1e-6, 2)
            elif kind == 6:
                q[1] = q[2] = q[0]
            S.append(p)
            D.append(q)
    return np.array(S), np.array(D)


def _same_solution_sets(src, dst):
    """(samples whose solution counts differ, largest entry difference of paired solutions) between
    the pivoted and the SVD null space of the 7-point solver."""
    Fa, ka = seven_point_batch(src, dst, 1e-3, svd=True)
    Fb, kb = seven_point_batch(src, dst, 1e-3)
    ca, cb = np.bincount(ka, minlength=len(src)), np.bincount(kb, minlength=len(src))
    worst = 0.0
    for j in np.flatnonzero(ca == cb):
        for F in Fb[kb == j]:
            worst = max(worst, min(_same_up_to_sign(F, G) for G in Fa[ka == j]))
    return int(np.sum(ca != cb)), worst, len(kb)


def test_pivoted_and_svd_null_spaces_give_the_same_solutions_on_near_degenerate_samples():
    src, dst = map(np.concatenate, zip(*[_near_degenerate_samples(s) for s in range(8)]))
    n_diff, worst, n_models = _same_solution_sets(src, dst)
    # (with the zero terms of the oriented test allowed, about 8 % of these samples differed in count)
    assert n_diff == 0 and worst < 1e-9 and n_models > 3000


def test_pivoted_and_svd_null_spaces_agree_on_real_samples(data_dir):
    from fitmatch.datasets.image_pairs import ADELAIDE_F_SCENES, adelaide_fundamental

    rng = np.random.default_rng(0)
    S, D = [], []
    for name in ADELAIDE_F_SCENES:     # uniform samples, and local ones (a match and 6 of its 12 nearest)
        m = adelaide_fundamental(name).matches
        near = np.argsort(((m[:, None, :2] - m[None, :, :2]) ** 2).sum(-1), axis=1)[:, 1:13]
        for _ in range(300):
            i = rng.integers(len(m))
            for idx in (rng.choice(len(m), 7, replace=False), np.r_[i, rng.choice(near[i], 6, replace=False)]):
                S.append(m[idx, :2])
                D.append(m[idx, 2:])
    n_diff, worst, n_models = _same_solution_sets(np.array(S), np.array(D))
    assert n_diff == 0 and worst < 1e-9 and n_models > 2500


def test_no_solution_puts_its_epipole_on_a_duplicated_sample_point():
    # exact data with one dst point matched twice (the second src point on its epipolar line): the
    # 7x9 system keeps rank 7, and one root of the cubic is the spurious F with e' at that point
    hits = 0
    for seed in range(20):
        src, dst, _, Fs = planted_motions(seed=seed, n_motions=1, per_motion=7, n_outliers=0, noise=0.0)
        F0 = Fs[0]
        line = F0.T @ np.r_[dst[0], 1.0]
        d = np.array([line[1], -line[0]]) / np.hypot(line[0], line[1])
        src[1] = src[0] + 5.0 * d          # on the epipolar line of dst[0], near src[0]
        dst[1] = dst[0]
        F, _ = seven_point(src[None], dst[None])
        assert min(_same_up_to_sign(G, F0 / np.linalg.norm(F0)) for G in F) < 1e-7
        e2 = np.linalg.svd(F)[0][:, :, 2]                       # left null vectors (unit)
        q = np.r_[dst[0], 1.0] / np.linalg.norm(np.r_[dst[0], 1.0])
        assert np.all(np.linalg.norm(np.cross(e2, q), axis=1) > 1e-6)
        hits += len(F)
    assert hits >= 20


def test_smallest_eigvecs_match_numpy_eigh():
    from fitmatch.models.fundamental_kernels import smallest_eigvecs

    rng = np.random.default_rng(11)
    # normal matrices of 8..60 random rows (8 rows: rank 8, an exact fit), random start models
    Ms = np.array([(lambda A: A.T @ A)(rng.normal(size=(n, 9))) for n in (8, 9, 20, 60) for _ in range(10)])
    cur = rng.normal(size=(len(Ms), 3, 3))
    vecs, ok = smallest_eigvecs(Ms, cur, np.arange(len(Ms)), np.eye(3), np.eye(3))
    assert ok.all()
    w, V = np.linalg.eigh(Ms)
    for t in range(len(Ms)):
        v, ref = vecs[t, :, 0], V[t, :, 0]
        assert abs(np.linalg.norm(v) - 1) < 1e-12
        assert v @ Ms[t] @ v <= w[t, 0] + 1e-12 * w[t, 8]
        if w[t, 1] > 2 * w[t, 0]:       # a simple smallest eigenvalue: the same direction
            assert min(np.abs(v - ref).max(), np.abs(v + ref).max()) < 1e-7
    assert not smallest_eigvecs(np.zeros((1, 9, 9)), cur[:1], np.arange(1), np.eye(3), np.eye(3))[1][0]
