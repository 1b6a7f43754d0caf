"""Sparse assignment engine: bit-identity of the current engine against a base commit's.

    PYTHONPATH=src python benchmarks/assignment_identity.py [--base REV] [--quick]

On every instance family of ``benchmarks/assignment_engine.py`` (same generators, same seed)
and with each cold shortest-path phase (``auto`` choice, and forced ``dense`` = list, ``heap``)
both engines solve cold, then run the same sequence of one-, ten- and hundred-row updates
(each followed by ``solve()``).  After every solve the balanced cost, the matching
(``match_left``) and the potentials of the engines are compared bit for bit; so is the
choice of route (``last_stats["cold"]``) unless ``--routes-may-differ``.  Prints one row per
instance and writes JSON (``benchmarks/results/assignment_identity.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from assignment_engine import FAMILIES, load_base, update_sequence  # noqa: E402

from fitmatch.engines.assignment import SparseAssignment  # noqa: E402


def state(a):
    return a.match_left.copy(), a._pi.copy()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="921422a", help="git commit of the reference engine")
    ap.add_argument("--quick", action="store_true", help="n = 500, 1000 only")
    ap.add_argument("--routes-may-differ", action="store_true",
                    help="compare only costs, to 1e-9 (the two engines may choose cold / recycled "
                         "differently)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    out = args.out or os.path.join(os.path.dirname(__file__), "results", "assignment_identity.json")
    Base = load_base(args.base)
    rng = np.random.default_rng(1)
    sizes = [500, 1000] if args.quick else [500, 1000, 2000, 5000]
    big = 1000 if args.quick else 5000
    plan = [("geometric", n) for n in sizes] + [("random", n) for n in sizes] + \
           [("dense", 500)] + [(f"random{k}", big) for k in (10, 20, 50)]
    rows = []
    for (kind, n), mode in [(k, m) for k in plan for m in ("auto", "dense", "heap")]:
        inst = FAMILIES[kind](n, np.random.default_rng(n))
        li, ri, c, T = inst["li"], inst["ri"], inst["c"], inst["T"]
        a = SparseAssignment(n, n, li, ri, c, outlier_cost=T)
        b = Base(n, n, li, ri, c, outlier_cost=T)
        a._cold_start = b._cold_start = mode
        solves = same_cost = same_state = same_route = 0
        ca, cb = a.solve(), b.solve()
        results = [(ca, cb, a.last_stats["cold"], b.last_stats["cold"], state(a), state(b))]
        if kind != "dense":
            for m in (1, 10, 100):
                for rows_, ptr, cols, cc in update_sequence(n, inst, m, rng, 6, kind):
                    for e in (a, b):
                        if m == 1:
                            e.update_left(int(rows_[0]), cols, cc)
                        else:
                            e.update_left_many(rows_, ptr, cols, cc)
                    ca, cb = a.solve(), b.solve()
                    results.append((ca, cb, a.last_stats["cold"], b.last_stats["cold"],
                                    state(a), state(b)))
        for ca, cb, ra, rb, (ma, pa), (mb, pb) in results:
            solves += 1
            # with --routes-may-differ: equal to 1e-9 (a recycled cost is summed per block,
            # a cold one in one pass: the last bits may differ)
            same_cost += ca == cb if not args.routes_may_differ else \
                abs(ca - cb) <= 1e-9 * max(1.0, abs(cb))
            same_route += ra == rb
            same_state += bool(np.array_equal(ma, mb) and np.array_equal(pa, pb))
        row = dict(instance=kind, n=n, cold_path=mode, solves=solves, same_cost=same_cost, same_state=same_state,
                   same_route=same_route)
        rows.append(row)
        print(f"{kind:9} {n:5d} {mode:5} solves {solves:3d}  cost identical {same_cost:3d}  "
              f"matching+potentials identical {same_state:3d}  route identical {same_route:3d}",
              flush=True)
    ok = all(r["same_cost"] == r["solves"] and (args.routes_may_differ or
             (r["same_state"] == r["solves"] and r["same_route"] == r["solves"])) for r in rows)
    print("all identical" if ok else "DIFFERENCES FOUND")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w") as fh:
        json.dump(dict(base=args.base, load=os.getloadavg(), identical=ok, rows=rows), fh, indent=1)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
