"""How K-slack time grows with N (synthetic homography, 20% outliers, K = 10%, eps = 2 px,
backend="auto", working set on): a table and the fitted exponent of time ~ N^p
(CPU seconds of this process; wall seconds recorded too).

    PYTHONPATH=src python benchmarks/kslack_scaling.py [--quick] [--sizes 1000,3000,...]
"""

from __future__ import annotations

import argparse

import numpy as np

import fitmatch

from _kslack_common import save, synthetic, table, timed_cpu


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", default=None)
    a = ap.parse_args()
    if a.sizes:
        sizes = [int(s) for s in a.sizes.split(",")]
    else:
        sizes = [1000, 3000, 10000] if a.quick else [1000, 3000, 10000, 30000, 100000]
    out = []
    for n in sizes:
        src, dst, truth, _ = synthetic(n)
        prob = fitmatch.Homography(src, dst, 2.0)
        res, wall, t = timed_cpu(fitmatch.kslack, prob, k=0.1)
        rem = ~res.inliers
        out.append(dict(N=n, seconds=t, wall=wall, solver_seconds=res.solver_seconds, n_lps=res.n_lps,
                        lp_rows=5 * n + n, backends=sorted({r.backend for r in res.rounds}),
                        recall=float((rem & truth).sum() / truth.sum()),
                        precision=float((rem & truth).sum() / max(rem.sum(), 1))))
        print(f"N={n}: {t:.2f}s, {res.n_lps} LPs", flush=True)
    N = np.array([r["N"] for r in out], float)
    T = np.array([r["seconds"] for r in out])
    p = float(np.polyfit(np.log(N), np.log(T), 1)[0]) if len(out) >= 2 else None
    print()
    table(out, ["N", "seconds", "solver_seconds", "n_lps", "backends", "recall", "precision"],
          {"seconds": "{:.2f}", "solver_seconds": "{:.2f}", "recall": "{:.3f}", "precision": "{:.3f}"})
    print(f"fitted exponent: time ~ N^{p:.2f}" if p is not None else "")
    save("kslack_scaling", dict(sizes=sizes, exponent=p, rows=out))


if __name__ == "__main__":
    main()
