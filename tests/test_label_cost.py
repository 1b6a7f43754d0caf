"""Tests of fitmatch.algorithms.label_cost (scene-dependent label costs β and model savings)."""

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from fitmatch.algorithms.efm import efm, synthetic_pair
from fitmatch.algorithms.efm_candidates import pair_costs
from fitmatch.algorithms.label_cost import (chance_savings, label_cost_rule, model_saving, strongest_savings,
                                            support_label_cost)
from fitmatch.errors import InputError
from fitmatch.features import Features

H2 = np.array([[1.1, -0.05, 400.0], [0.04, 0.95, 20.0], [5e-5, 1e-4, 1.0]])


def two_plane_pair():
    """Two planted planes side by side (150 and 100 inliers), each with its own homography."""
    a1, a2, Ha, _ = synthetic_pair(n=150, seed=3, size=500.0)
    b1, b2, Hb, _ = synthetic_pair(n=100, seed=4, size=500.0, H=H2)
    # plane b lives in x in [700, 1200) of image 1: shift its left points, compose its H
    S = np.array([[1.0, 0, 700.0], [0, 1, 0], [0, 0, 1]])
    xy1 = np.vstack([a1.xy, b1.xy + [700.0, 0]])
    xy2 = np.vstack([a2.xy, b2.xy + [700.0, 0]])
    Hb_full = S @ Hb @ np.linalg.inv(S)
    f1 = Features(xy1, np.vstack([a1.descriptors, b1.descriptors]), (500, 1200))
    f2 = Features(xy2, np.vstack([a2.descriptors, b2.descriptors]), (500, 1200))
    return f1, f2, Ha, Hb_full


def test_model_saving_equals_dense_assignment():
    f1, f2, H, _ = synthetic_pair(n=40, seed=2, n_outliers_left=10, n_outliers_right=5, noise=0.6)
    T = 2.0
    n1, n2 = len(f1), len(f2)
    # the balanced problem as a dense square LAP of size max(n1, n2): min(D, T) on real pairs, T
    # on every pair with a dummy (independent of the sparse engine)
    n = max(n1, n2)
    C = np.full((n, n), T)
    ii, jj = np.meshgrid(np.arange(n1), np.arange(n2), indexing="ij")
    d = pair_costs(H, f1.xy, f2.xy, np.asarray(f1.descriptors, float), np.asarray(f2.descriptors, float),
                   ii.ravel(), jj.ravel()).reshape(n1, n2)
    C[:n1, :n2] = np.minimum(d, T)
    r, c = linear_sum_assignment(C)
    expected = float(T * n - C[r, c].sum())
    assert model_saving(H, f1, f2, T) == pytest.approx(expected, abs=1e-9)
    assert expected > 0


def test_support_rule_between_chance_and_planted_planes():
    f1, f2, Ha, Hb = two_plane_pair()
    T = 2.0
    planted = [model_saving(Ha, f1, f2, T), model_saving(Hb, f1, f2, T)]
    wrong = chance_savings(f1, f2, T, n_samples=30, refine=5, seed=0)
    beta = support_label_cost(f1, f2, T, seed=0)
    assert len(wrong) >= 20
    assert wrong.max() < beta < min(planted)
    # S_max is (close to) the stronger plane's saving: the polish reaches the planted optimum
    s = strongest_savings(f1, f2, T, seed=0)
    assert s[0] >= 0.97 * max(planted)
    # with both planted models, each pays β: E1 with a plane removed is higher
    assert min(planted) - beta > 0


def test_support_rule_floor_without_structure():
    rng = np.random.default_rng(0)
    d1 = rng.normal(size=(80, 32))
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 = rng.normal(size=(90, 32))
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    f1 = Features(rng.uniform(0, 400, (80, 2)), d1, (400, 400))
    f2 = Features(rng.uniform(0, 400, (90, 2)), d2, (400, 400))
    assert support_label_cost(f1, f2, 2.0, seed=0) == pytest.approx(20.0)   # 10·T: nothing to support more
    assert support_label_cost(f1, f2, 1.0, floor=3.0, seed=0) >= 3.0


def test_deterministic_from_seed():
    f1, f2, _, _ = synthetic_pair(n=120, seed=5)
    assert label_cost_rule("support", f1, f2, 2.0, seed=7) == label_cost_rule("support", f1, f2, 2.0, seed=7)
    assert np.array_equal(chance_savings(f1, f2, 2.0, n_samples=15, seed=3),
                          chance_savings(f1, f2, 2.0, n_samples=15, seed=3))
    assert label_cost_rule("n/50", f1, f2, 2.0) == pytest.approx(2.0 * min(len(f1), len(f2)) / 50)
    assert label_cost_rule("n/12.5", f1, f2, 1.5) == pytest.approx(1.5 * min(len(f1), len(f2)) / 12.5)


def test_given_matches_equal_computed_sbr():
    from fitmatch.features import match_ratio

    f1, f2, _, _ = synthetic_pair(n=100, seed=6)
    m = match_ratio(f1, f2, 0.8)
    assert np.array_equal(strongest_savings(f1, f2, 2.0, seed=2, matches=m), strongest_savings(f1, f2, 2.0, seed=2))
    # no matches at all: nothing to support, the floor
    assert support_label_cost(f1, f2, 2.0, matches=np.zeros((0, 2), np.int64)) == pytest.approx(20.0)


def test_efm_named_rule_equals_its_value():
    f1, f2, _, _ = synthetic_pair(n=120, seed=0)
    beta = label_cost_rule("support", f1, f2, 2.0, seed=1)
    kw = dict(threshold=2.0, seed=1, variant="efm1", n_proposals=40, restarts=1, polish_proposals=0)
    a = efm(f1, f2, label_cost="support", **kw)
    b = efm(f1, f2, label_cost=beta, **kw)
    assert a.energy == b.energy and np.array_equal(a.matches, b.matches)
    c = efm(f1, f2, **kw)  # the default is the "support" rule
    assert c.energy == a.energy and np.array_equal(c.matches, a.matches)
    assert a.energy_trace[-1]["label"] == pytest.approx(beta * len(a.models))


@pytest.mark.parametrize("call", [
    lambda f1, f2: label_cost_rule("n/0", f1, f2, 2.0),
    lambda f1, f2: label_cost_rule("n/-5", f1, f2, 2.0),
    lambda f1, f2: label_cost_rule("n/x", f1, f2, 2.0),
    lambda f1, f2: label_cost_rule("support", f1, f2, 0.0),
    lambda f1, f2: support_label_cost(f1, f2, 2.0, fraction=1.0),
    lambda f1, f2: support_label_cost(f1, f2, 2.0, fraction=-0.1),
    lambda f1, f2: model_saving(np.eye(2), f1, f2, 2.0),
    lambda f1, f2: model_saving(np.eye(3), f1.xy, f2, 2.0),
    lambda f1, f2: chance_savings(f1, f2, 2.0, n_samples=0),
    lambda f1, f2: strongest_savings(f1, f2, 2.0, sbr=1.5),
    lambda f1, f2: efm(f1, f2, label_cost="bogus"),
    lambda f1, f2: strongest_savings(f1, f2, 2.0, matches=np.array([[0, 10**6]])),
    lambda f1, f2: strongest_savings(f1, f2, 2.0, matches=np.zeros((3, 3), np.int64)),
])
def test_bad_input_raises(call):
    f1, f2, _, _ = synthetic_pair(n=30, seed=0)
    with pytest.raises(InputError):
        call(f1, f2)


def test_descriptor_size_mismatch():
    f1, _, _, _ = synthetic_pair(n=30, seed=0)
    f2 = Features(f1.xy, np.ones((len(f1), 8)) / np.sqrt(8))
    with pytest.raises(InputError, match="descriptor sizes"):
        model_saving(np.eye(3), f1, f2, 2.0)


def test_default_efm_beta_is_the_rule_on_its_own_polish_stage():
    """A default efm call measures β on its polish stage's proposals instead of polishing twice:
    the value must be exactly the public rule's, and the rule's savings exactly those of the
    polish stage's models."""
    import fitmatch.algorithms.efm.polish as polish_mod
    from fitmatch.algorithms.efm import Problem, polished_proposals
    from fitmatch.features import match_ratio

    f1, f2, _, _ = synthetic_pair(n=120, seed=3, repeated=20)
    T = 2.0
    r = efm(f1, f2, threshold=T, seed=5, n_proposals=40, restarts=2, max_iterations=2)
    assert r.parameters["label_cost"] == label_cost_rule("support", f1, f2, T, seed=5)
    m = match_ratio(f1, f2, 0.8)
    P = Problem(f1, f2, T, 0.0, 0.0, 0)
    from fitmatch.algorithms.efm.problem import polish_stream
    models = polished_proposals(P, f1.xy[m[:, 0]], f2.xy[m[:, 1]], 300, 3, 2 * T, polish_stream(5),
                                start_radius=8.0, sample_threshold=2 * T)
    s = strongest_savings(f1, f2, T, seed=5)
    assert len(models) >= 1 and np.array_equal(s, np.sort([model_saving(H, f1, f2, T) for H in models])[::-1])
    # a non-default polish stage: β still comes from the rule's own stage, the value is the same
    calls = []
    orig = polish_mod.polished_proposals

    def counting(*a, **k):
        calls.append(a[3])
        return orig(*a, **k)

    import fitmatch.algorithms.efm.driver as driver_mod
    import fitmatch.algorithms.efm.label_cost as lc_mod
    try:
        driver_mod.polished_proposals = lc_mod.polished_proposals = counting
        q = efm(f1, f2, threshold=T, seed=5, n_proposals=40, restarts=2, max_iterations=2, polish_samples=100)
        calls_default = len(calls)
        efm(f1, f2, threshold=T, seed=5, n_proposals=40, restarts=2, max_iterations=2)
    finally:
        driver_mod.polished_proposals = lc_mod.polished_proposals = orig
    assert q.parameters["label_cost"] == r.parameters["label_cost"]
    # restart 0's stage, the rule's own, restart 1's
    assert calls[:calls_default] == [100, 300, 100]
    # default: restart 0's stage is the rule's (polished once), then restart 1's
    assert calls[calls_default:] == [300, 300]
