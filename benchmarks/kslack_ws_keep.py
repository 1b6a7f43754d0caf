"""Working-set size carried into later K-slack rounds (``KSlackLP.ws_keep``) and HiGHS
warm-start variants, on synthetic homography data (eps = 2 px).

Part 1: whole K-slack runs (the engine driven round by round as :func:`fitmatch.kslack`
does) for ``ws_keep`` in None (whole working set carried over), 1.0, 1.2, 1.5, 2.0, Clarabel
+ working set. Part 2: round 2 of N = 5000, 20% outliers, K = 10% with the HiGHS simplex +
working set: dual (default) vs primal simplex after the deletion, and presolve off.
CPU seconds of this process (one solver thread); compare within one run.

    PYTHONPATH=src python benchmarks/kslack_ws_keep.py [--quick]
"""

from __future__ import annotations

import argparse
import math

import fitmatch
from fitmatch.algorithms.kslack import potential_outlier_set
from fitmatch.engines.lp import KSlackLP

from _kslack_common import save, synthetic, table, timed_cpu


def run(rows, n, k, backend, keep, rounds=None, opts=None):
    """CPU seconds of all rounds (or the first ``rounds``) and of round 2; objectives."""
    lp = KSlackLP(rows.A, rows.b, rows.owner, n, k=k, backend=backend, working_set=True, solver_options=opts)
    lp.ws_keep = keep
    cpu, objs, passes = [], [], []
    while rounds is None or len(cpu) < rounds:
        kk = min(k, lp.n_alive)
        if kk != lp.k:
            lp.set_k(kk)
        s, _, t = timed_cpu(lp.solve)
        cpu.append(t)
        objs.append(s.objective)
        passes.append(s.n_inner)
        O = s.data[potential_outlier_set(s.slack, kk, 1e-7, 1e-6)]
        if len(O) == 0:
            break
        lp.remove(O)
    return cpu, objs, passes


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    scen = [(5000, 0.2, 0.1), (5000, 0.4, 0.1)] if a.quick else \
        [(5000, 0.2, 0.1), (5000, 0.4, 0.1), (5000, 0.2, 0.05), (10000, 0.3, 0.1)]
    out = []
    for n, frac, kf in scen:
        src, dst, _, _ = synthetic(n, outlier_frac=frac)
        rows = fitmatch.Homography(src, dst, 2.0).rows()
        k = math.ceil(kf * n)
        ref = None
        for keep in (None, 1.0, 1.2, 1.5, 2.0):
            cpu, objs, passes = run(rows, n, k, "clarabel", keep)
            ref = objs if ref is None else ref
            same = len(objs) == len(ref) and all(abs(x - y) <= 1e-6 * max(1.0, abs(y)) for x, y in zip(objs, ref))
            out.append(dict(part="whole run", N=n, outliers=frac, K=f"{kf:.0%}", variant=f"clarabel ws_keep={keep}",
                            total_cpu=sum(cpu), round2_cpu=cpu[1] if len(cpu) > 1 else None, n_lps=len(cpu),
                            passes=",".join(map(str, passes)), same_optima=same))
            print(out[-1], flush=True)
    src, dst, _, _ = synthetic(5000)
    rows = fitmatch.Homography(src, dst, 2.0).rows()
    for name, opts in (("dual simplex (default)", None), ("primal simplex (warm_strategy=4)", {"warm_strategy": 4}),
                       ("presolve off", {"presolve": "off"})):
        cpu, objs, passes = run(rows, 5000, 500, "highs-simplex", 1.2, rounds=2, opts=opts)
        out.append(dict(part="round 2", N=5000, outliers=0.2, K="10%", variant=f"highs-simplex ws_keep=1.2, {name}",
                        total_cpu=sum(cpu), round2_cpu=cpu[1], n_lps=2, passes=",".join(map(str, passes)), same_optima=None))
        print(out[-1], flush=True)
    print()
    table(out, ["part", "N", "outliers", "K", "variant", "total_cpu", "round2_cpu", "n_lps", "passes", "same_optima"],
          {"total_cpu": "{:.2f}", "round2_cpu": "{:.3f}"})
    save("kslack_ws_keep", dict(rows=out))


if __name__ == "__main__":
    main()
