"""Fuzz every public entry point (cases in tests/_fuzz_cases.py), batched in subprocesses with a
time limit: every case ends in a clear ``InputError`` naming the argument, or in a result that
passes the entry point's correctness check; never a silent wrong result, a hang or a raw
exception."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

import _fuzz_cases  # noqa: E402

N_CASES = len(_fuzz_cases.all_cases())
N_BATCHES = 3
#: seconds per batch; a batch that does not finish in time names the case it was running
BATCH_TIMEOUT = 240


def _run_batch(b: int) -> list[dict]:
    lo, hi = b * N_CASES // N_BATCHES, (b + 1) * N_CASES // N_BATCHES
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE.parent / "src"), str(HERE), env.get("PYTHONPATH", "")])
    try:
        proc = subprocess.run([sys.executable, str(HERE / "_fuzz_cases.py"), str(lo), str(hi)], env=env,
                              capture_output=True, text=True, timeout=BATCH_TIMEOUT)
        out, err = proc.stdout, proc.stderr
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        started = [ln for ln in out.splitlines() if ln.startswith("START")]
        last = int(started[-1].split()[1]) if started else lo
        pytest.fail(f"fuzz batch {b} timed out ({BATCH_TIMEOUT} s) in case {last}: {_fuzz_cases.all_cases()[last][0]}")
    results = [json.loads(ln) for ln in out.splitlines() if ln.startswith("{")]
    if len(results) != hi - lo:
        started = [ln for ln in out.splitlines() if ln.startswith("START")]
        last = int(started[-1].split()[1]) if started else lo
        pytest.fail(f"fuzz batch {b} died in case {last} ({_fuzz_cases.all_cases()[last][0]}): {err[-2000:]}")
    return results


#: SolverError messages documented as outcomes of valid input (no model fits the data K-slack has
#: left, it hit max_rounds, or its final model misses an inlier by more than verify_rtol)
DOCUMENTED_SOLVER_ERRORS = ("no model fits", "did not terminate within max_rounds",
                            "the final model does not fit")


def _problems(results: list[dict]) -> list[str]:
    bad = []
    for r in results:
        kind, _, name = r["expect"].partition(":")
        if r["outcome"] == "solver_error" and kind == "accept" and any(m in r["msg"] for m in DOCUMENTED_SOLVER_ERRORS):
            continue
        if r["outcome"] in ("raw", "bad_result", "solver_error"):
            bad.append(f"{r['label']}: {r['outcome']} {r['msg']}")
        elif kind == "accept" and r["outcome"] != "ok":
            bad.append(f"{r['label']}: valid input refused: {r['msg']}")
        elif kind == "refuse" and r["outcome"] != "input_error":
            bad.append(f"{r['label']}: bad input accepted")
        elif kind == "refuse" and name not in r["msg"]:
            bad.append(f"{r['label']}: the InputError does not name {name!r}: {r['msg']}")
    return bad


@pytest.mark.parametrize("batch", range(N_BATCHES))
def test_fuzz_batch(batch):
    bad = _problems(_run_batch(batch))
    assert not bad, f"{len(bad)} fuzz case(s) failed:\n" + "\n".join(bad)


def test_fuzz_covers_every_public_entry_point():
    """Every callable of ``fitmatch.__all__`` (and kslack_sfm) has fuzz cases, accepted and refused
    ones; so has every leaf command of the CLI."""
    import inspect

    import click

    import fitmatch
    from fitmatch.cli import main

    public = {n for n in fitmatch.__all__ if callable(getattr(fitmatch, n)) and not (
        inspect.isclass(getattr(fitmatch, n)) and issubclass(getattr(fitmatch, n), Exception))}
    public -= {"KSlackResult"}      # a result dataclass, built by kslack (not an entry point)
    public |= {"kslack_sfm", "match_ratio"}
    assert public <= set(_fuzz_cases.ENTRY_OF), public - set(_fuzz_cases.ENTRY_OF)
    cases = _fuzz_cases.all_cases()
    for name in public:
        entry = _fuzz_cases.ENTRY_OF[name]
        kinds = {c[3].partition(":")[0] for c in cases if c[1] is entry}
        assert {"accept", "refuse"} <= kinds, (name, kinds)
    ctx = click.Context(main)
    leaves = []
    for name in main.list_commands(ctx):
        cmd = main.get_command(ctx, name)
        if isinstance(cmd, click.Group):
            leaves += [f"{name} {s}" for s in cmd.list_commands(click.Context(cmd, parent=ctx))]
        else:
            leaves.append(name)
    assert set(leaves) == set(_fuzz_cases.CLI_VALID), set(leaves) ^ set(_fuzz_cases.CLI_VALID)
    cli_labels = [c[0] for c in cases if c[1] is _fuzz_cases._cli]
    for leaf in leaves:
        assert any(lb.startswith(f"cli {leaf} ") or lb == f"cli {leaf}" for lb in cli_labels), leaf
    assert N_CASES > 1000
