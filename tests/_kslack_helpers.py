"""Shared generators and independent scipy formulations for the K-slack tests."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from fitmatch.geometry.homography import apply_homography


def line_data(n, outlier_frac, eps, seed, spread=2.0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, n)
    y = 0.7 * x + 0.2 + rng.uniform(-0.9 * eps, 0.9 * eps, n)
    out = np.zeros(n, dtype=bool)
    out[rng.choice(n, int(round(outlier_frac * n)), replace=False)] = True
    sign = rng.choice([-1.0, 1.0], out.sum())
    y[out] += sign * rng.uniform(4 * eps, spread, out.sum())
    return x, y, out


H_TRUE = np.array([[0.95, 0.08, 15.0], [-0.04, 1.05, -8.0], [1.5e-4, 1.0e-4, 1.0]])


def homography_data(n, outlier_frac, eps, seed, noise=None):
    rng = np.random.default_rng(seed)
    src = rng.uniform(0, 640, (n, 2))
    noise = 0.8 * eps if noise is None else noise
    dst = apply_homography(H_TRUE, src) + rng.uniform(-noise, noise, (n, 2))
    out = np.zeros(n, dtype=bool)
    out[rng.choice(n, int(round(outlier_frac * n)), replace=False)] = True
    shift = rng.uniform(8 * eps, 150, (out.sum(), 2)) * rng.choice([-1.0, 1.0], (out.sum(), 2))
    dst[out] += shift
    return src, dst, out


def _stack(problem, data):
    rows = problem.rows()
    A = rows.A.tocsr()
    mask = np.isin(rows.owner, data)
    A = A[mask]
    b = rows.b[mask]
    pos = np.searchsorted(np.sort(data), rows.owner[mask])
    return A, b, pos, len(data)


def min_max_slack(problem, data):
    """min t s.t. A_r w - t <= b_r over the rows of ``data`` (t free): scipy linprog."""
    data = np.sort(np.asarray(data))
    A, b, _, _ = _stack(problem, data)
    d = problem.n_vars
    lb, ub = problem.var_bounds()
    G = sp.hstack([A, -np.ones((A.shape[0], 1))], format="csr")
    c = np.r_[np.zeros(d), 1.0]
    bounds = [(None if not np.isfinite(l) else l, None if not np.isfinite(u) else u) for l, u in zip(lb, ub)]
    r = linprog(c, A_ub=G, b_ub=b, bounds=bounds + [(None, None)], method="highs-ipm")
    assert r.status == 0, r.message
    return r.fun


def l1_optimum(problem, data=None):
    """(3): min sum s_i s.t. A_r w - s_i <= b_r, s >= 0 (scipy linprog)."""
    data = np.arange(problem.n_data) if data is None else np.sort(np.asarray(data))
    A, b, pos, n = _stack(problem, data)
    d = problem.n_vars
    E = sp.csr_matrix((-np.ones(A.shape[0]), (np.arange(A.shape[0]), pos)), shape=(A.shape[0], n))
    G = sp.hstack([A, E], format="csr")
    c = np.r_[np.zeros(d), np.ones(n)]
    r = linprog(c, A_ub=G, b_ub=b, bounds=[(None, None)] * d + [(0, None)] * n, method="highs-ipm")
    assert r.status == 0, r.message
    return r.fun
