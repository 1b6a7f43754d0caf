"""Ties in the potential outlier set (6) on SfM LPs are exact, not solver noise.

On known-rotation SfM the first K-slack LP gives |O| > K (Dino 2: 2449 for K = 1644; Lund Door
2: 22 865 for K = 14 059): each 3-D point's own three coordinates balance its observations at
the kink alpha of (10), so several observations of one point share the value s^K. These tests
check with an independent solver (scipy/HiGHS on an explicitly built (10)) that every datum the
engine's central (Clarabel) solution puts in the tie band is tied in *every* optimal solution:
forcing its slack down by 1e-3 s^K raises the optimum. See docs/log/sfm.md ("Large data").
"""

import math

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

from fitmatch.algorithms.kslack import potential_outlier_set
from fitmatch.datasets.sfm import synthetic_scene
from fitmatch.engines.lp import KSlackLP
from fitmatch.problems.sfm import KnownRotationSfM


def _lp10_optimum(rows, n, k, force=None):
    """Optimum of (10) built explicitly; ``force=(j, c)`` adds ``A_r w - b_r <= c`` for datum j's rows."""
    A, b, own = rows.A.tocsr(), rows.b, rows.owner
    R, d = A.shape
    S = sp.csr_matrix((-np.ones(R), (np.arange(R), own)), shape=(R, n))
    blocks = [sp.hstack([A, S, sp.csr_matrix((R, n + 1))])]
    I = sp.identity(n, format="csr")
    blocks.append(sp.hstack([sp.csr_matrix((n, d)), I, -I, -np.ones((n, 1))]))
    rhs = [b, np.zeros(n)]
    if force is not None:
        j, c = force
        sel = np.flatnonzero(own == j)
        blocks.append(sp.hstack([A[sel], sp.csr_matrix((len(sel), 2 * n + 1))]))
        rhs.append(b[sel] + c)
    cost = np.r_[np.zeros(d + n), np.ones(n), float(k)]
    bounds = [(None, None)] * d + [(0, None)] * (2 * n + 1)
    res = linprog(cost, A_ub=sp.vstack(blocks, format="csr"), b_ub=np.concatenate(rhs), bounds=bounds,
                  method="highs")
    assert res.status == 0, res.message
    return res.fun


@pytest.mark.parametrize("seed", [0, 2])
def test_tied_slacks_are_forced_in_every_optimal_solution(seed):
    scene, _ = synthetic_scene(5, 40, views=(3, 5), noise=0.2, outlier_fraction=0.15, skew=2.0, seed=seed)
    prob = KnownRotationSfM(scene.obs, scene.K, scene.R, 1.0, (0.1, 100.0))
    rows, n = prob.rows(), prob.n_data
    k = math.ceil(0.1 * n)
    sol = KSlackLP(rows.A, rows.b, rows.owner, n, k=k, backend="clarabel").solve()
    s = sol.slack
    O = potential_outlier_set(s, k, 1e-7, 1e-6)
    pos = s[s > 1e-7]
    sk = np.partition(pos, len(pos) - k)[len(pos) - k]
    tied = O[s[O] <= sk * (1 + 1e-6)]
    assert len(O) > k and len(tied) > len(O) - k  # the phenomenon: ties push |O| above K
    f0 = _lp10_optimum(rows, n, k)
    assert abs(f0 - sol.objective) <= 1e-6 * f0  # same optimum from both solvers
    # no tie is isolated: each tied observation's point has another observation in O (the
    # point's coordinates balance its observations at the kink alpha)
    in_O = np.bincount(prob.point[O], minlength=prob.n_points)
    assert np.all(in_O[prob.point[tied]] >= 2)
    for j in tied[:5]:
        # if some optimal solution had s_j < s_j - delta, this constrained LP would keep the optimum
        assert _lp10_optimum(rows, n, k, force=(int(j), s[j] - 1e-3 * sk)) - f0 > 1e-6


def test_tie_band_is_relative_and_keeps_exact_ties():
    # slacks tied to 1e-9 relative at s^K join O; a slack 1e-3 below does not (the gap seen on
    # every SfM LP measured: ties within 1e-7 of s^K, the next slack >= 1e-5 below)
    for scale in (1e-3, 1.0, 1e3):
        s = scale * np.array([5.0, 3.0, 3.0 * (1 - 1e-9), 3.0 * (1 - 2e-8), 3.0 * (1 - 1e-3), 0.0])
        assert potential_outlier_set(s, 2, 1e-12, 1e-6).tolist() == [0, 1, 2, 3]
