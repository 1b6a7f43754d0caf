"""Total K-slack time (K = 10%) / one cold L1 LP (K = N) on the same data (synthetic
homography, 20% outliers, eps = 2 px). The paper's ratio was 1.6-6.2; goal <= 1.5.

The L1 reference is the fastest cold solve among the backends (Clarabel, HiGHS IPM, and
HiGHS simplex for small N), build included. K-slack runs with backend="auto" with and
without the working set.

    PYTHONPATH=src python benchmarks/kslack_vs_l1.py [--quick] [--sizes 5000,20000]
"""

from __future__ import annotations

import argparse

import fitmatch
from fitmatch.engines.lp import KSlackLP

from _kslack_common import save, synthetic, table, timed


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", default=None)
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes.split(",")] if a.sizes else ([2000] if a.quick else [5000, 20000])
    out = []
    for n in sizes:
        src, dst, _, _ = synthetic(n)
        prob = fitmatch.Homography(src, dst, 2.0)
        rows = prob.rows()
        l1 = {}
        for be in ("clarabel", "highs-ipm") + (("highs-simplex",) if n <= 5000 else ()):
            lp = KSlackLP(rows.A, rows.b, rows.owner, n, k=n, backend=be)
            s, t = timed(lp.solve)
            l1[be] = (t, s.objective)
            print(f"N={n} L1 cold {be}: {t:.2f}s", flush=True)
        best = min(l1, key=lambda b: l1[b][0])
        for ws in ("auto", False):
            res, t = timed(fitmatch.kslack, prob, k=0.1, working_set=ws)
            print(f"N={n} K-slack K=10% working_set={ws}: {t:.2f}s, {res.n_lps} LPs", flush=True)
            out.append(dict(N=n, kslack=f"auto, working_set={ws}", kslack_s=t, n_lps=res.n_lps,
                            backends=sorted({r.backend for r in res.rounds}), l1_s=l1[best][0], l1_backend=best,
                            ratio=t / l1[best][0], removed=int((~res.inliers).sum()),
                            l1_all={b: v[0] for b, v in l1.items()}))
    print()
    table(out, ["N", "kslack", "kslack_s", "n_lps", "l1_s", "l1_backend", "ratio"],
          {"kslack_s": "{:.2f}", "l1_s": "{:.2f}", "ratio": "{:.2f}"})
    save("kslack_vs_l1", dict(sizes=sizes, outlier_frac=0.2, k="10%", eps=2.0, rows=out))


if __name__ == "__main__":
    main()
