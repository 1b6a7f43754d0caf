"""Warm re-solve after removing O vs a cold solve of the same reduced LP (synthetic
homography, 20% outliers, K = 10%, eps = 2 px).

For each N: solve round 1, remove its potential outlier set O, then time round 2
(a) warm: the same engine re-solving (deleted rows/cols, kept basis; with the working set
also the kept working set), and (b) cold: a fresh engine building and solving the same
reduced LP. Times are CPU seconds of this process (one solver thread; robust to the
waiting on a shared machine) and include model update/build. Ratio goal <= 0.2.

    PYTHONPATH=src python benchmarks/kslack_warm_vs_cold.py [--quick] [--sizes 5000,50000]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import fitmatch
from fitmatch.algorithms.kslack import potential_outlier_set
from fitmatch.engines.lp import KSlackLP

from _kslack_common import save, synthetic, table, timed_cpu


def round2(rows, n, k, backend, working_set, keep_all=False):
    lp = KSlackLP(rows.A, rows.b, rows.owner, n, k=k, backend=backend, working_set=working_set)
    if keep_all:
        lp.ws_keep = None   # the previous scheme: the whole working set carries over
    s1, _, t1 = timed_cpu(lp.solve)
    O = s1.data[potential_outlier_set(s1.slack, k, 1e-7, 1e-6)]
    lp.remove(O)
    s2, w2, t2 = timed_cpu(lp.solve)
    return dict(t_round1=t1, t_round2_warm=t2, wall_round2_warm=w2, objective2=s2.objective, warm=s2.warm, n_inner=s2.n_inner,
                n_active=s2.n_active, iterations=s2.iterations), O


def cold(rows, n, k, backend, removed):
    lp = KSlackLP(rows.A, rows.b, rows.owner, n, k=k, backend=backend)
    lp.remove(removed)
    s, wall, t = timed_cpu(lp.solve)
    return t, s.objective


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", default=None)
    ap.add_argument("--simplex-max", type=int, default=5000, help="largest N for the HiGHS simplex runs")
    ap.add_argument("--ipm-max", type=int, default=20000, help="largest N for the cold HiGHS IPM reference")
    ap.add_argument("--no-keep-all", action="store_true",
                    help="skip the 'keep all' working-set configurations (the scheme before ws_keep)")
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes.split(",")] if a.sizes else ([2000] if a.quick else [5000, 50000])
    out = []
    for n in sizes:
        src, dst, _, _ = synthetic(n)
        rows = fitmatch.Homography(src, dst, 2.0).rows()
        k = math.ceil(0.1 * n)
        configs = [("highs-simplex", False, False), ("highs-simplex", True, True), ("highs-simplex", True, False),
                   ("clarabel", True, True), ("clarabel", True, False), ("clarabel", False, False)]
        if a.no_keep_all:
            configs = [c for c in configs if not c[2]]
        removed = None
        res = {}
        for be, ws, keep_all in configs:
            if be == "highs-simplex" and n > a.simplex_max:
                continue
            if be == "clarabel" and not ws and n > a.ipm_max:
                continue   # Clarabel has no warm start: this is a second cold solve, minutes at 50 000
            r, O = round2(rows, n, k, be, ws, keep_all)
            removed = O if removed is None else removed
            res[(be, ws, keep_all)] = (r, O)
            print(f"N={n} {be} ws={ws} keep_all={keep_all}: round1 {r['t_round1']:.2f}s  round2 {r['t_round2_warm']:.2f}s "
                  f"(inner {r['n_inner']}, active {r['n_active']})", flush=True)
        # cold references on the reduced LP of the first configuration's O
        ref_O = next(iter(res.values()))[1]
        colds = {}
        for be in ("clarabel",) + (("highs-ipm",) if n <= a.ipm_max else ()) + (("highs-simplex",) if n <= a.simplex_max else ()):
            t, obj = cold(rows, n, k, be, ref_O)
            colds[be] = (t, obj)
            print(f"N={n} cold {be}: {t:.2f}s objective {obj:.6g}", flush=True)
        best_cold = min(t for t, _ in colds.values())
        for (be, ws, keep_all), (r, O) in res.items():
            same = np.array_equal(np.sort(O), np.sort(ref_O))
            c_same = colds.get(be, (None, None))[0]
            out.append(dict(N=n, warm_config=f"{be}{' + working set' if ws else ''}{' (keep all)' if keep_all else ''}", warm_s=r["t_round2_warm"],
                            cold_same_backend_s=c_same, ratio_same_backend=(r["t_round2_warm"] / c_same) if c_same and same else None,
                            best_cold_s=best_cold, best_cold_backend=min(colds, key=lambda b: colds[b][0]),
                            ratio_vs_best_cold=(r["t_round2_warm"] / best_cold) if same else None,
                            objective_warm=r["objective2"], objective_cold=colds[min(colds, key=lambda b: colds[b][0])][1],
                            same_O=same, n_inner=r["n_inner"], n_active=r["n_active"]))
    print()
    table(out, ["N", "warm_config", "warm_s", "cold_same_backend_s", "ratio_same_backend", "best_cold_s",
                "best_cold_backend", "ratio_vs_best_cold"],
          {"warm_s": "{:.2f}", "cold_same_backend_s": "{:.2f}", "ratio_same_backend": "{:.2f}",
           "best_cold_s": "{:.2f}", "ratio_vs_best_cold": "{:.2f}"})
    save("kslack_warm_vs_cold", dict(sizes=sizes, outlier_frac=0.2, k="10%", eps=2.0, rows=out))


if __name__ == "__main__":
    main()
