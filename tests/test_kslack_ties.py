"""K-slack when O of (6) would remove every datum left (all slacks tie, or fewer than K positive
ones cover the data): one datum goes, the one whose removal leaves the smallest optimum; and
the SolverError is raised only when no datum can be fitted, with a message that says so."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

import fitmatch
from fitmatch import SolverError
from fitmatch.problems.base import LinearResidualProblem, ResidualRows


def _four_view_point(seed):
    """One point seen exactly by 4 cameras, plus a gross error on one of the 4 observations."""
    rng = np.random.default_rng(seed)
    X = np.r_[rng.uniform(-0.5, 0.5, 2), rng.uniform(4, 6)]
    centres = np.c_[rng.uniform(-1, 1, (4, 2)), rng.uniform(-0.3, 0.3, 4)]
    P = np.stack([np.c_[np.eye(3), -c] for c in centres])
    h = np.einsum("cij,j->ci", P, np.r_[X, 1.0])
    obs = np.c_[np.arange(4), h[:, :2] / h[:, 2:]]
    bad = int(rng.integers(4))
    obs[bad, 1:] += rng.choice([-1, 1], 2) * rng.uniform(0.02, 0.1, 2)
    return obs, P, bad


def _zero_optimum_subsets(obs, P, eps, size):
    """Brute force, scipy's linprog on the rows with zero slack: the subsets of `size`
    observations some point fits within eps (and the depth range)."""
    out = []
    for sub in itertools.combinations(range(len(obs)), size):
        rows = fitmatch.Triangulation(obs[list(sub)], P, eps).rows()
        lp = linprog(np.zeros(rows.A.shape[1]), A_ub=rows.A, b_ub=rows.b, bounds=(None, None), method="highs")
        if lp.status == 0:
            out.append(set(sub))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_all_tied_observations_lose_only_the_outlier(seed):
    obs, P, bad = _four_view_point(seed)
    eps = 1e-3
    res = fitmatch.kslack(fitmatch.Triangulation(obs, P, eps), k=1)
    first = res.rounds[0]
    # the 1-slack LP on 4 observations of a 3-dof point: >= 3 slacks attain the optimum, and
    # removing them leaves one observation, which goes with them (a point needs 2): nothing left
    assert first.objective > 0 and len(first.potential_outliers) >= 3 and bad in first.potential_outliers
    assert first.tie_break_lps == len(first.potential_outliers) and first.removed.tolist() == [bad]
    assert np.flatnonzero(~res.inliers).tolist() == [bad]
    assert res.max_inlier_residual <= eps * (1 + 1e-9)
    # brute force: the only 3 observations that fit together are the exact ones
    assert _zero_optimum_subsets(obs, P, eps, 3) == [set(range(4)) - {bad}]
    # the choice does not depend on the order of the data
    perm = np.random.default_rng(seed).permutation(4)
    res_p = fitmatch.kslack(fitmatch.Triangulation(obs[perm], P, eps), k=1)
    assert np.array_equal(res_p.inliers, res.inliers[perm])


class _Contradiction(LinearResidualProblem):
    """Datum i has rows ``w <= c_i - 1`` and ``-w <= -(c_i + 1)``: no w fits it alone (every
    slack >= 1). A test problem for the error path."""

    def __init__(self, centres):
        self.c = np.asarray(centres, float)
        self.n_data, self.n_vars, self.eps = len(self.c), 1, 0.5

    def rows(self):
        n = self.n_data
        A = sp.csr_matrix(np.tile([[1.0], [-1.0]], (n, 1)))
        b = np.c_[self.c - 1, -(self.c + 1)].ravel()
        return ResidualRows(A=A, b=b, owner=np.repeat(np.arange(n), 2))

    def model_from_vector(self, w):
        return float(w[0])

    def residuals(self, model):
        return np.full(self.n_data, np.inf)


def test_a_datum_no_model_fits_is_reported_as_such():
    with pytest.raises(SolverError, match="no model fits datum 0 alone within eps"):
        fitmatch.kslack(_Contradiction([0.0]), k=1)
    # two such data: they tie, one goes (first LP), then the other alone cannot be fitted
    with pytest.raises(SolverError, match=r"no model fits datum [01] alone within eps"):
        fitmatch.kslack(_Contradiction([0.0, 3.0]), k=1)


def test_a_tie_with_data_left_follows_6():
    """Three of four data tie (a line's 1-slack support set): O is all three, as (6) says; the
    lookahead is only for the case where nothing would be left."""
    x = np.arange(4.0)
    y = 2 * x + 1
    y[3] += 5
    res = fitmatch.kslack(fitmatch.LineFit(x, y, 0.01), k=1)
    assert res.rounds[0].removed.tolist() == [0, 2, 3] and res.rounds[0].tie_break_lps == 0
    assert res.max_inlier_residual <= 0.01
