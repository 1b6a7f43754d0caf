"""Choice of the augmenting-row-reduction stop window of the sparse assignment engine.

The cold solve of :class:`fitmatch.engines.assignment.SparseAssignment` on sparse graphs runs
augmenting row reduction pass after pass until a window of ``w * n_left`` row scans frees no
row, then the heap column Dijkstra.  This sweeps ``w`` over every instance family of
``benchmarks/assignment_engine.py`` (dense excepted: it uses two capped passes) and scores each
``w`` by its worst ratio over the families (our cold time / scipy's LAPJVsp time, measured
interleaved in the same run; the goal is <= 1 on every family).  Leave-one-family-out: for each
family, ``w`` is chosen on the other families and its ratio on the held-out family is reported
beside the in-sample best.  Costs are asserted equal.

    PYTHONPATH=src python benchmarks/assignment_arr_window.py [--quick]
    PYTHONPATH=src python benchmarks/assignment_arr_window.py --table-only   # from the saved JSON
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from assignment_engine import FAMILIES, scipy_sparse  # noqa: E402

from fitmatch.engines.assignment import SparseAssignment  # noqa: E402

WINDOWS = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n = 1000, 2 repetitions")
    ap.add_argument("--table-only", action="store_true", help="selection table from the saved JSON")
    args = ap.parse_args(argv)
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results",
                       "assignment_arr_window_quick.json" if args.quick else "assignment_arr_window.json")
    if args.table_only:
        with open(out) as fh:
            saved = json.load(fh)
        ratio = {f: {float(w): v for w, v in r.items()} for f, r in saved["ratios"].items()}
        saved["leave_one_family_out"], saved["best_all"] = table(ratio, list(ratio))
        with open(out, "w") as fh:
            json.dump(saved, fh, indent=1)
        return
    n = 1000 if args.quick else 5000
    reps = 2 if args.quick else 3
    fams = ["geometric", "random", "random10", "random20", "random50"]
    rng = np.random.default_rng(0)
    SparseAssignment(2, 2, [0, 1], [1, 0], [0.1, 0.2], outlier_cost=1.0).solve()
    ratio = {}
    for fam in fams:
        inst = FAMILIES[fam](n, rng)
        li, ri, c, T = inst["li"], inst["ri"], inst["c"], inst["T"]
        a = SparseAssignment(n, n, li, ri, c, outlier_cost=T)
        sp = scipy_sparse(n, li, ri, c, T)
        best = {w: np.inf for w in WINDOWS}
        t_sp = np.inf
        for _ in range(reps):
            for w in WINDOWS:
                a._arr_window = w
                t0 = time.perf_counter()
                cost = a.solve(cold=True)
                best[w] = min(best[w], time.perf_counter() - t0)
            t0 = time.perf_counter()
            c_sp = sp()
            t_sp = min(t_sp, time.perf_counter() - t0)
            assert abs(c_sp - cost) < 1e-6 * max(1.0, cost)
        ratio[fam] = {w: best[w] / t_sp for w in WINDOWS}
        print(f"{fam:10s} " + " ".join(f"w={w:g}: {ratio[fam][w]:.2f}" for w in WINDOWS), flush=True)
    rows, w_all = table(ratio, fams)
    with open(out, "w") as fh:
        json.dump(dict(n=n, reps=reps, ratios={f: {str(w): v for w, v in r.items()} for f, r in ratio.items()},
                       leave_one_family_out=rows, best_all=w_all, load=os.getloadavg()), fh, indent=1)
    print(f"wrote {out}")


def table(ratio, fams):
    def score(w, families):
        return max(ratio[f][w] for f in families)

    rows = []
    for fam in fams:
        others = [f for f in fams if f != fam]
        w_cv = min(WINDOWS, key=lambda w: score(w, others))
        w_in = min(WINDOWS, key=lambda w: ratio[fam][w])
        rows.append(dict(family=fam, w_chosen_on_others=w_cv, held_out_ratio=ratio[fam][w_cv],
                         w_best_in_sample=w_in, in_sample_ratio=ratio[fam][w_in], ratio_at_default=ratio[fam][4.0]))
    w_all = min(WINDOWS, key=lambda w: score(w, fams))
    print(f"\n{'held out':10s} {'w (others)':>10s} {'ratio':>6s} {'w best':>7s} {'ratio':>6s} {'w=4':>6s}")
    for r in rows:
        print(f"{r['family']:10s} {r['w_chosen_on_others']:10g} {r['held_out_ratio']:6.2f} "
              f"{r['w_best_in_sample']:7g} {r['in_sample_ratio']:6.2f} {r['ratio_at_default']:6.2f}")
    print(f"best w on all families (worst ratio {score(w_all, fams):.2f}): {w_all:g}")
    return rows, w_all


if __name__ == "__main__":
    main()
