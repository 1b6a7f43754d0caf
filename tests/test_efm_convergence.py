"""EFM1's stopping rule: after a PEARL step that made no progress, the next LS-GAP would start
from its own output over the same label set, so the loop stops there."""

from __future__ import annotations

import numpy as np

from fitmatch.algorithms.efm import Problem, State, efm, synthetic_pair
from fitmatch.algorithms.efm.problem import clean_state
from fitmatch.algorithms.efm.steps import ls_gap_step, pearl_step
from fitmatch.features import match_ratio


def test_ls_gap_on_its_own_output_cannot_lower_e1():
    """The premise of the rule: LS-GAP started from a state it returned, with that state's models
    as the label set, gives the same E1 (it is a local search from a local optimum of a larger
    label set)."""
    f1, f2, _, _ = synthetic_pair(n=150, seed=2, repeated=20)
    P = Problem(f1, f2, 2.0, 30.0, 0.0, 0)
    m = match_ratio(f1, f2, 0.8)
    ml = np.full(P.n1, -1, np.int64)
    ml[m[:, 0]] = m[:, 1]
    s = clean_state(pearl_step(P, State(ml, np.full(P.n1, -1, np.int64), []), False, 60, 0, None), P)
    extra = [np.eye(3), np.array([[1.0, 0, 40], [0, 1, -25], [0, 0, 1]])]
    label_set = list(s.models) + extra
    a = ls_gap_step(P, s, P.candidates(label_set), label_set)
    b = ls_gap_step(P, a, P.candidates(a.models), a.models)
    ea, eb = P.energy(a, False)["energy"], P.energy(b, False)["energy"]
    assert ea <= P.energy(s, False)["energy"] + 1e-9
    assert abs(eb - ea) <= 1e-9 * max(1.0, abs(ea))


def test_efm1_stops_after_a_pearl_step_without_progress():
    f1, f2, _, _ = synthetic_pair(n=150, seed=1, repeated=20)
    r = efm(f1, f2, threshold=2.0, label_cost=30.0, seed=0, variant="efm1", n_proposals=60, restarts=1,
            polish_samples=60)
    steps = [t for t in r.energy_trace if t["restart"] == 0]
    pearls = [i for i, t in enumerate(steps) if t["step"].startswith("pearl") and i > 1]
    last = pearls[-1]
    assert last == len(steps) - 1  # EFM1 ends on a PEARL step
    # which made no progress (or the whole iteration made none); every earlier EFM1 PEARL step did
    before = steps[last - 1]["energy"]
    assert before - steps[last]["energy"] <= 1e-6 * max(1.0, abs(before))
    for i in pearls[:-1]:
        assert steps[i - 1]["energy"] - steps[i]["energy"] > 1e-6 * max(1.0, abs(steps[i - 1]["energy"]))
