"""EFM's descriptor-rank gate (``efm(descriptor_rank=k)``) and the fundamental final refit."""

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from test_efm_fundamental import CORE, KW, motion_features

from fitmatch import Features, InputError, efm
from fitmatch.algorithms.efm.final_refit import final_fundamental, model_matching
from fitmatch.algorithms.efm.problem import Problem
from fitmatch.algorithms.efm_candidates import efm_pair_costs
from fitmatch.datasets.synthetic import planted_motions
from fitmatch.models import get_model
from fitmatch.models.fundamental import eight_point, sampson_distance


def brute_rank_ok(d1, d2, k):
    """(n1, n2) bool: right j among the k nearest right descriptors (L2) of left i (ties: lower index)."""
    dist = np.linalg.norm(d1[:, None, :].astype(np.float64) - d2[None, :, :].astype(np.float64), axis=2)
    order = np.argsort(dist, axis=1, kind="stable")[:, :k]
    ok = np.zeros(dist.shape, bool)
    np.put_along_axis(ok, order, True, axis=1)
    return ok


@pytest.mark.parametrize("k", [1, 3, 7])
def test_rank_gate_and_candidates_match_brute_force(k):
    f1, f2, gt, lab, Fs = motion_features(seed=2)
    P0 = Problem(f1, f2, 2.0, 30.0, 0.0, 0, model="fundamental")
    P = Problem(f1, f2, 2.0, 30.0, 0.0, 0, model="fundamental", descriptor_rank=k)
    ok = brute_rank_ok(f1.descriptors, f2.descriptors, k)
    ii, jj = np.meshgrid(np.arange(P.n1), np.arange(P.n2), indexing="ij")
    np.testing.assert_array_equal(P.rank_ok(ii.ravel(), jj.ravel()).reshape(ok.shape), ok)
    # the candidates are exactly the ungated ones whose pair passes the rank test, same costs and order
    for (l0, r0, c0), (l1, r1, c1) in zip(P0.candidates(Fs), P.candidates(Fs)):
        keep = ok[l0, r0]
        np.testing.assert_array_equal(l1, l0[keep])
        np.testing.assert_array_equal(r1, r0[keep])
        np.testing.assert_array_equal(c1, c0[keep])
        assert 0 < len(l1) < len(l0)
    # rank 0 is the Q gate alone
    assert P0.ranked is None and P0.rank_ok([0, 1], [5, 6]).all()


def test_efm_descriptor_rank_matches_only_ranked_pairs_and_finds_the_motions():
    f1, f2, gt, lab, Fs = motion_features(seed=0)
    k = 3
    res = efm(f1, f2, seed=0, descriptor_rank=k, **KW)
    assert res.parameters["descriptor_rank"] == k
    ok = brute_rank_ok(f1.descriptors, f2.descriptors, k)
    assert len(res.matches) and ok[res.matches[:, 0], res.matches[:, 1]].all()
    for j in (1, 2):
        sel = gt[lab[gt[:, 0]] == j]
        med = [np.median(sampson_distance([F], f1.xy[sel[:, 0]], f2.xy[sel[:, 1]])[:, 0]) for F in res.models]
        assert min(med) < 0.6
    # the gate keeps at least the true pairs the ranking allows
    true_ok = {tuple(x) for x in gt.tolist() if ok[x[0], x[1]]}
    found = {tuple(x) for x in res.matches.tolist()}
    assert len(true_ok & found) >= 0.9 * len(true_ok)
    with pytest.raises(InputError, match="descriptor_rank"):
        efm(f1, f2, descriptor_rank=-1, **KW)


def test_energy_of_a_pair_outside_the_rank_is_the_outlier_cost():
    f1, f2, gt, lab, Fs = motion_features(seed=1)
    P = Problem(f1, f2, 2.0, 30.0, 0.0, 0, model="fundamental", descriptor_rank=1)
    ok = brute_rank_ok(f1.descriptors, f2.descriptors, 1)
    from fitmatch.algorithms.efm.problem import State

    ml = np.full(P.n1, -1, np.int64)
    ml[gt[:, 0]] = gt[:, 1]
    lab_left = np.where(ml >= 0, lab[np.arange(P.n1)] - 1, -1)
    rho = P.rho(State(ml, lab_left, list(Fs)))
    bad = gt[~ok[gt[:, 0], gt[:, 1]], 0]
    good = gt[ok[gt[:, 0], gt[:, 1]], 0]
    assert len(bad) and np.all(rho[bad] == P.T)
    assert np.all(rho[good] < P.T)


def test_fundamental_model_matching_is_the_optimal_one_to_one_matching():
    M = get_model("fundamental")
    for seed in range(3):
        f1, f2, gt, lab, Fs = motion_features(seed=seed, per_motion=25, repeated=6)
        for k in (0, 3):
            P = Problem(f1, f2, 1.5, 20.0, 0.0, 0, model="fundamental", descriptor_rank=k)
            radius = 3.0
            ii, jj = np.meshgrid(np.arange(P.n1), np.arange(P.n2), indexing="ij")
            D = efm_pair_costs(M, Fs[0], P.xy1, P.xy2, P.d1, P.d2, ii.ravel(), jj.ravel()).reshape(P.n1, P.n2)
            if k:
                D[~brute_rank_ok(f1.descriptors, f2.descriptors, k)] = np.inf
            gain = np.where(D < radius, radius - D, 0.0)
            r, c = linear_sum_assignment(-gain)
            left, right = model_matching(P, Fs[0], radius)
            assert len(set(right.tolist())) == len(right)
            assert np.all(D[left, right] < radius)
            np.testing.assert_allclose((radius - D[left, right]).sum(), gain[r, c].sum(), rtol=1e-9)


def test_final_fundamental_recovers_the_motion_from_a_poor_start():
    src, dst, lab, Fs = planted_motions(seed=4, n_motions=2, per_motion=70, n_outliers=40, noise=0.3)
    rng = np.random.default_rng(0)
    d = np.abs(rng.normal(size=(len(src), 32)))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    perm = rng.permutation(len(src))
    f1, f2 = Features(src, d), Features(dst[perm], d[perm])
    P = Problem(f1, f2, 1.5, 20.0, 0.0, 0, model="fundamental", descriptor_rank=2)
    p, q = src[lab == 1], dst[lab == 1]
    # six starts fitted to 10 of the motion's matches moved by 1 px noise (0.6-2.7 px median off):
    # the refit never makes a start worse and removes most of the error over the six
    med0, med1 = [], []
    for s in range(10, 16):
        start = eight_point(p[:10], q[:10] + np.random.default_rng(s).normal(0, 1.0, (10, 2)))
        G = final_fundamental(P, start, 3.0)
        med0.append(np.median(sampson_distance([start], p, q)))
        med1.append(np.median(sampson_distance([G], p, q)))
        assert med1[-1] <= med0[-1] + 1e-9
        assert np.linalg.matrix_rank(G, tol=1e-9 * np.abs(G).max()) == 2
    assert max(med0) > 1.0 and sum(med1) < 0.7 * sum(med0)
    # a start at the truth stays there (within the noise)
    assert np.median(sampson_distance([final_fundamental(P, Fs[0], 3.0)], p, q)) < 0.4


def test_a_larger_tol_stops_efm1_at_a_prefix_of_the_same_path():
    from fitmatch.algorithms.efm.driver import EFM_DEFAULTS

    f1, f2, gt, lab, Fs = motion_features(seed=3)
    runs = {tol: efm(f1, f2, seed=0, tol=tol, **CORE) for tol in (0.0, 1e-2)}

    def efm1(res):
        steps = [s["step"] for s in res.energy_trace]
        return [(s["step"], s["energy"]) for s in res.energy_trace[:steps.index("E2 of EFM1 result")]]

    long, short = efm1(runs[0.0]), efm1(runs[1e-2])
    assert len(short) < len(long) and long[:len(short)] == short
    assert runs[1e-2].parameters["tol"] == 1e-2
    assert efm(f1, f2, seed=0, **KW).parameters["tol"] == EFM_DEFAULTS["fundamental"]["tol"]


def test_efm_fundamental_final_refit_keeps_the_energy_run():
    f1, f2, gt, lab, Fs = motion_features(seed=0)
    from fitmatch.algorithms.efm.driver import EFM_DEFAULTS

    a = efm(f1, f2, seed=0, final_refit=0.0, **KW)
    b = efm(f1, f2, seed=0, final_refit=1.0, **KW)
    np.testing.assert_array_equal(a.matches, b.matches)
    assert a.energy == b.energy and b.timings["final_refit"] > 0
    assert b.parameters["final_refit"] == 1.0 and a.parameters["final_refit"] == 0.0
    assert efm(f1, f2, seed=0, **KW).parameters["final_refit"] == EFM_DEFAULTS["fundamental"]["final_refit"]
    for F, G in zip(a.refined_models, a.models):      # final_refit=0: no refit
        np.testing.assert_array_equal(F, G)
    for F, G, H in zip(a.models, b.models, b.refined_models):
        np.testing.assert_array_equal(F, G)
        np.testing.assert_array_equal(H, final_fundamental(
            Problem(f1, f2, b.parameters["threshold"], 0.0, 0.0, 0, model="fundamental",
                    descriptor_rank=b.parameters["descriptor_rank"]), F, b.parameters["threshold"]))
