"""PEARL and EFM give the traces, labels and models recorded before the model-interface refactor
(fixture tests/data/refactor_traces.npz, written by tests/refactor_trace_cases.py)."""

from __future__ import annotations

import numpy as np
import pytest

import refactor_trace_cases as cases

REF = np.load(cases.FIXTURE)
RECORDED_ON = str(REF["machine"]) if "machine" in REF.files else "an unrecorded machine"
HERE = cases.machine_fingerprint()
pytestmark = pytest.mark.skipif(
    RECORDED_ON != HERE,
    reason=f"seeded traces were recorded on {RECORDED_ON}; this machine is {HERE}: floating-point runs "
    "differ across CPUs/library versions, re-write the fixture from the reference commit "
    "(python tests/refactor_trace_cases.py --write)",
)


def _check(name, res):
    for k, v in res.items():
        if k == "machine":
            continue
        ref = REF[f"{name}/{k}"]
        assert np.shape(v) == ref.shape, (name, k)
        np.testing.assert_allclose(v, ref, rtol=1e-9, atol=1e-9, err_msg=f"{name}/{k}")


@pytest.mark.parametrize("case", list(cases.pearl_cases()), ids=lambda c: c[0])
def test_pearl_synthetic_traces_unchanged(case):
    name, src, dst, kw = case
    _check(name, cases.run_pearl(src, dst, kw))


@pytest.mark.parametrize("case", list(cases.efm_cases()), ids=lambda c: c[0])
def test_efm_synthetic_traces_unchanged(case):
    name, f1, f2, kw = case
    _check(name, cases.run_efm(f1, f2, kw))


def test_real_traces_unchanged(data_dir):
    for name, src, dst, kw in cases.pearl_real_cases():
        _check(name, cases.run_pearl(src, dst, kw))
    for name, f1, f2, kw in cases.efm_real_cases():
        _check(name, cases.run_efm(f1, f2, kw))
