"""Total K-slack time (K = 10%) / one cold L1 LP (K = N) on the same data (synthetic
homography, 20% outliers, eps = 2 px). The paper's ratio was 1.6-6.2; goal <= 1.5.

The L1 reference is the fastest cold solve among the backends (Clarabel, HiGHS IPM, and
HiGHS simplex for small N), build included. K-slack runs with backend="auto" with and
without the working set. Times are CPU seconds of this process (every solver runs one
thread; wall time on a shared machine includes waiting for a core) and the minimum over
``--repeat`` interleaved runs; wall seconds are recorded too.

    PYTHONPATH=src python benchmarks/kslack_vs_l1.py [--quick] [--sizes 5000,20000]
"""

from __future__ import annotations

import argparse

import numpy as np

import fitmatch
from fitmatch.engines.lp import KSlackLP

from _kslack_common import save, synthetic, table, timed_cpu


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", default=None)
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes.split(",")] if a.sizes else ([2000] if a.quick else [5000, 20000])
    out = []
    for n in sizes:
        src, dst, _, _ = synthetic(n)
        prob = fitmatch.Homography(src, dst, 2.0)
        rows = prob.rows()
        l1 = {}
        ks = {}
        for rep in range(a.repeat if n <= 5000 else 1):
            for be in ("clarabel", "highs-ipm") + (("highs-simplex",) if n <= 5000 else ()):
                if rep and be != "clarabel":
                    continue
                lp = KSlackLP(rows.A, rows.b, rows.owner, n, k=n, backend=be)
                s, wall, cpu = timed_cpu(lp.solve)
                old = l1.get(be, (np.inf, np.inf))
                l1[be] = (min(old[0], cpu), min(old[1], wall))
                print(f"N={n} L1 cold {be}: {cpu:.2f} CPU s ({wall:.2f} wall)", flush=True)
            for ws in ("auto", False):
                if rep and ws is False:
                    continue
                res, wall, cpu = timed_cpu(fitmatch.kslack, prob, k=0.1, working_set=ws)
                old = ks.get(ws, (np.inf, np.inf, None))
                ks[ws] = (min(old[0], cpu), min(old[1], wall), res)
                print(f"N={n} K-slack K=10% working_set={ws}: {cpu:.2f} CPU s ({wall:.2f} wall), {res.n_lps} LPs",
                      flush=True)
        best = min(l1, key=lambda b: l1[b][0])
        for ws, (cpu, wall, res) in ks.items():
            out.append(dict(N=n, kslack=f"auto, working_set={ws}", kslack_cpu=cpu, kslack_wall=wall, n_lps=res.n_lps,
                            backends=sorted({r.backend for r in res.rounds}), l1_cpu=l1[best][0], l1_wall=l1[best][1],
                            l1_backend=best, ratio_cpu=cpu / l1[best][0], ratio_wall=wall / l1[best][1],
                            removed=int((~res.inliers).sum()), l1_all_cpu={b: v[0] for b, v in l1.items()}))
    print()
    table(out, ["N", "kslack", "kslack_cpu", "n_lps", "l1_cpu", "l1_backend", "ratio_cpu", "ratio_wall"],
          {"kslack_cpu": "{:.2f}", "l1_cpu": "{:.2f}", "ratio_cpu": "{:.2f}", "ratio_wall": "{:.2f}"})
    save("kslack_vs_l1", dict(sizes=sizes, outlier_frac=0.2, k="10%", eps=2.0, rows=out))


if __name__ == "__main__":
    main()
