"""PEARL's compiled homography kernels against independent implementations: the 4-point solver
against the SVD DLT, the index drawing against its definition (distinct, in the pool, uniform),
the k-hop neighbour lists against sparse matrix powers, the inlier-DLT polish against the
batched numpy version it replaced."""

import numpy as np
import pytest

from fitmatch.geometry.graph import delaunay_edges, neighbour_csr, neighbour_lists
from fitmatch.geometry.homography import normalizing_transform
from fitmatch.models.base import draw_samples, sample_models
from fitmatch.models.homography import (HOMOGRAPHY, batched_minimal_dlt, inlier_dlt_refine,
                                        minimal_sample_homography, transfer_cost_matrix)


def _numpy_polish(models, src, dst, threshold, iterations=2, min_inliers=5):
    """The batched numpy inlier-DLT polish (normal matrices as one product, batched eigh)."""
    K = len(models)
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    a = src @ T1[:2, :2].T + T1[:2, 2]
    b = dst @ T2[:2, :2].T + T2[:2, 2]
    N = len(a)
    r1, r2 = np.zeros((N, 9)), np.zeros((N, 9))
    x, y, u, v = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    r1[:, 0], r1[:, 1], r1[:, 2], r1[:, 6], r1[:, 7], r1[:, 8] = -x, -y, -1, u * x, u * y, u
    r2[:, 3], r2[:, 4], r2[:, 5], r2[:, 6], r2[:, 7], r2[:, 8] = -x, -y, -1, v * x, v * y, v
    blocks = (r1[:, :, None] * r1[:, None, :] + r2[:, :, None] * r2[:, None, :]).reshape(N, 81)
    cur = np.asarray(models, dtype=np.float64).reshape(K, 3, 3).copy()
    err = transfer_cost_matrix(cur, src, dst)
    n_in = (err < threshold).sum(axis=0)
    for _ in range(iterations):
        W = (err < threshold).astype(np.float64)
        todo = n_in >= min_inliers
        if not todo.any():
            break
        _, vecs = np.linalg.eigh((W[:, todo].T @ blocks).reshape(-1, 9, 9))
        Hc = np.linalg.inv(T2)[None] @ vecs[:, :, 0].reshape(-1, 3, 3) @ T1[None]
        h33 = Hc[:, 2, 2]
        ok = np.abs(h33) > 1e-12 * np.abs(Hc).reshape(len(Hc), -1).max(axis=1)
        Hc[ok] /= h33[ok, None, None]
        new_err = transfer_cost_matrix(Hc, src, dst)
        new_n = (new_err < threshold).sum(axis=0)
        better = ok & (new_n >= n_in[todo])
        idx = np.flatnonzero(todo)[better]
        cur[idx], err[:, idx], n_in[idx] = Hc[better], new_err[:, better], new_n[better]
    return list(cur)


def _scene(seed, n=150):
    rng = np.random.default_rng(seed)
    src = rng.uniform(-300, 300, (n, 2))
    H1 = np.array([[1.05, 0.03, 12.0], [-0.02, 0.97, -7.0], [1e-4, -5e-5, 1.0]])
    H2 = np.array([[0.9, -0.1, -30.0], [0.08, 1.1, 20.0], [-2e-4, 1e-4, 1.0]])
    dst = np.where((src[:, :1] > 0), src @ H1[:2, :2].T + H1[:2, 2], src @ H2[:2, :2].T + H2[:2, 2])
    w = np.where(src[:, 0] > 0, src @ H1[2, :2] + 1, src @ H2[2, :2] + 1)
    dst = dst / w[:, None] + rng.normal(0, 1.0, (n, 2))
    out = rng.random(n) < 0.2
    dst[out] = rng.uniform(-300, 300, (out.sum(), 2))
    return src, dst


def test_four_point_solver_matches_svd_dlt():
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 500, (3000, 4, 2))
    b = a + rng.normal(0, 30, (3000, 4, 2))
    b[:1000] = rng.uniform(0, 500, (1000, 4, 2))        # many rejected (orientation, collinearity)
    a[1000:1100, 2] = 0.5 * (a[1000:1100, 0] + a[1000:1100, 1])  # 3 collinear points
    H, ok = batched_minimal_dlt(a, b)
    assert 0.3 < ok.mean() < 0.95
    for k in range(len(a)):
        Hr = minimal_sample_homography(a[k], b[k])
        assert ok[k] == (Hr is not None)
        if Hr is not None:
            assert np.abs(H[k] - Hr).max() <= 1e-8 * np.abs(Hr).max()
            ph = np.c_[a[k], np.ones(4)] @ H[k].T
            assert np.allclose(ph[:, :2] / ph[:, 2:], b[k], atol=1e-6)
    # solving by index gives the same models, the first n_max valid ones in order
    src, dst = a.reshape(-1, 2), b.reshape(-1, 2)
    idx = np.arange(len(src)).reshape(-1, 4)
    got = HOMOGRAPHY.solve_samples(src, dst, idx, 50)
    assert len(got) == 50 and np.array_equal(np.asarray(got), H[ok][:50])


@pytest.mark.parametrize("local", [True, False])
def test_draw_samples_distinct_in_pool_and_uniform(local):
    rng = np.random.default_rng(0)
    src = rng.uniform(0, 100, (60, 2))
    e = delaunay_edges(src)
    ptr, nb = neighbour_csr(60, e, 2)
    u = rng.random((40000, 4))
    u[:, 0] = 0.5 / 60 + (7 / 60)            # every sample seeded at site 7
    idx = draw_samples(u, 60, ptr, nb, local)
    assert np.all(idx[:, 0] == 7)
    assert all(len(set(r)) == 4 for r in idx[:2000].tolist())
    pool = nb[ptr[7]:ptr[8]] if local else np.delete(np.arange(60), 7)
    assert np.isin(idx[:, 1:], pool).all()
    counts = np.array([(idx[:, 1:] == j).sum() for j in pool])
    expected = 3 * len(idx) / len(pool)
    assert np.abs(counts - expected).max() < 6 * np.sqrt(expected)   # uniform over the pool


def test_neighbour_csr_same_sets_as_matrix_powers():
    rng = np.random.default_rng(1)
    src = np.round(rng.uniform(0, 50, (300, 2)))      # repeated points too
    e = delaunay_edges(src)
    for hops in (1, 2, 3):
        ptr, nb = neighbour_csr(len(src), e, hops)
        lists = neighbour_lists(len(src), e, hops)
        for i, ref in enumerate(lists):
            mine = nb[ptr[i]:ptr[i + 1]]
            assert np.array_equal(mine, np.sort(ref))


def test_compiled_sampling_proposals_fit_their_samples():
    src, dst = _scene(4)
    e = HOMOGRAPHY.neighbourhood(src, dst)
    a = sample_models(HOMOGRAPHY, src, dst, 200, np.random.default_rng(5), edges=e)
    b = sample_models(HOMOGRAPHY, src, dst, 200, np.random.default_rng(5), edges=e)
    assert len(a) == 200 and np.array_equal(np.asarray(a), np.asarray(b))  # deterministic per seed
    # each proposal maps exactly 4 matches (its sample) with ~zero error
    err = transfer_cost_matrix(a, src, dst)
    assert np.all((err < 1e-6).sum(axis=0) >= 4)


@pytest.mark.parametrize("seed", range(3))
def test_polish_matches_numpy_version(seed):
    src, dst = _scene(seed)
    rng = np.random.default_rng(seed)
    props = sample_models(HOMOGRAPHY, src, dst, 150, rng, edges=HOMOGRAPHY.neighbourhood(src, dst))
    for T in (4.0, 20.0):
        mine = inlier_dlt_refine(props, src, dst, T)
        ref = _numpy_polish(props, src, dst, T)
        n_mine = (transfer_cost_matrix(mine, src, dst) < T).sum(axis=0)
        n_ref = (transfer_cost_matrix(ref, src, dst) < T).sum(axis=0)
        assert np.mean(n_mine == n_ref) > 0.97
        close = [np.abs(x - y).max() <= 1e-6 * np.abs(y).max() for x, y in zip(mine, ref)]
        assert np.mean(close) > 0.97
