"""Shared bits of the K-slack benchmarks (synthetic homography data, JSON output, tables)."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def synthetic(n: int, outlier_frac: float = 0.2, seed: int = 0):
    """(src, dst, outlier mask, H): 640x480 views, 1 px noise, outliers moved 20-200 px."""
    from fitmatch.cli.demo import synthetic_homography

    return synthetic_homography(seed=seed, n=n, outlier_frac=outlier_frac, noise=1.0)


def timed(fn, *a, **kw):
    """``(result, wall seconds)``."""
    t = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t


def timed_cpu(fn, *a, **kw):
    """``(result, wall seconds, CPU seconds of this process)``. All solvers run with one
    thread, so CPU time is the cost without the waiting a shared machine adds."""
    c, t = time.process_time(), time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t, time.process_time() - c


def save(name: str, payload: dict) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    from fitmatch.cli.common import to_jsonable

    payload = dict(payload)
    payload["machine"] = dict(python=platform.python_version(), cpus=os.cpu_count(), threads=1,
                              note="shared 2-core machine; compare ratios within one run only")
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(to_jsonable(payload), indent=1) + "\n")
    print(f"wrote {path}")
    return path


def table(rows: list[dict], cols: list[str], fmt: dict | None = None) -> None:
    fmt = fmt or {}
    cells = [[(fmt.get(c, "{}").format(r[c]) if r.get(c) is not None else "-") for c in cols] for r in rows]
    width = [max(len(c), *(len(x[i]) for x in cells)) for i, c in enumerate(cols)]
    print("  ".join(c.rjust(w) for c, w in zip(cols, width)))
    for x in cells:
        print("  ".join(v.rjust(w) for v, w in zip(x, width)))
