"""Sparse assignment engine: cold-solve CPU time of the current engine against a base commit's,
alternating which runs first in every repetition.

    PYTHONPATH=src python benchmarks/assignment_cold_ab.py [--base REV] [--repeats N]

``benchmarks/assignment_engine.py`` always runs ours before the base engine in a repetition;
on small instances (cold solves of 0.1-0.5 ms) that order alone moves the ratio by 10-30 %.
Here the order alternates, the calling thread's CPU time is taken and the ratio of the medians
is printed (families and generators of ``assignment_engine.py``, seed 0) and written to
``benchmarks/results/assignment_cold_ab.json`` with the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from assignment_engine import FAMILIES, load_base  # noqa: E402

from fitmatch.engines.assignment import SparseAssignment  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="921422a")
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                  "assignment_cold_ab.json"))
    args = ap.parse_args(argv)
    Base = load_base(args.base)
    plan = [("geometric", 500), ("geometric", 2000), ("geometric", 5000), ("random", 500),
            ("random", 1000), ("random", 5000), ("random10", 5000)]
    rows = []
    for kind, n in plan:
        inst = FAMILIES[kind](n, np.random.default_rng(0))
        a = SparseAssignment(n, n, inst["li"], inst["ri"], inst["c"], outlier_cost=inst["T"])
        b = Base(n, n, inst["li"], inst["ri"], inst["c"], outlier_cost=inst["T"])
        a.solve(), b.solve()
        ta, tb = [], []
        reps = args.repeats if n < 5000 or kind != "random10" else max(10, args.repeats // 10)
        for k in range(reps):
            for e, t in (((a, ta), (b, tb)) if k % 2 else ((b, tb), (a, ta))):
                t0 = time.thread_time()
                e.solve(cold=True)
                t.append(time.thread_time() - t0)
        row = dict(instance=kind, n=n, repeats=reps, ours_cpu_s=float(np.median(ta)),
                   base_cpu_s=float(np.median(tb)), ratio=float(np.median(ta) / np.median(tb)),
                   load=os.getloadavg()[0])
        rows.append(row)
        print(f"{kind:9} {n:5d}  ours {row['ours_cpu_s'] * 1e3:8.3f} ms  base {row['base_cpu_s'] * 1e3:8.3f} ms"
              f"  ours / base {row['ratio']:.3f}  (load {row['load']:.1f})", flush=True)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(dict(base=args.base, rows=rows), fh, indent=1)


if __name__ == "__main__":
    main()
