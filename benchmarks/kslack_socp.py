"""The squared-cost K-slack SOCP (section 4) against the Nguyen-Welsch SDP and the LP (10).

    PYTHONPATH=src python benchmarks/kslack_socp.py [--quick] [--sizes 100,200,...] [--repeats 3]

Part 1, one round as N grows (line fitting y = a x + b, 20% planted outliers, K = ceil(10% N)):
wall seconds of the SOCP (``fitmatch.engines.socp.KSlackSOCP``, Clarabel), the SDP of Nguyen and
Welsch (``fitmatch.evaluation.maxmin_ls.nguyen_welsch_sdp``, Clarabel's PSD cone: N+1 variables,
one 3x3 LMI) and the LP (10) with the same solver (``KSlackLP`` backend "clarabel") and with the
HiGHS simplex; median of ``--repeats``; build time included; growth exponent = least-squares
slope of log(seconds) on log(N) over N >= 200. The SOCP and SDP optima are compared.
Part 1b: the same at N = --dim-n as the dimension d of w grows (design [x_1..x_{d-1}, 1]);
exponents in d over d >= 5.

Part 2, Algorithm 1 to the end on N = 200 (same data): cost "linear" (the LP), "squared" with
eps > 0 (``f^2 <= eps^2 + s``) and "squared" with eps = 0 (the paper's equivalence setting):
rounds, removed, planted outliers caught, inliers lost, seconds.

Writes benchmarks/results/kslack_socp.json.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _kslack_common import save, table  # noqa: E402

import fitmatch  # noqa: E402
from fitmatch.algorithms.kslack import conic_form  # noqa: E402
from fitmatch.engines.lp import KSlackLP  # noqa: E402
from fitmatch.engines.socp import KSlackSOCP  # noqa: E402
from fitmatch.evaluation.maxmin_ls import nguyen_welsch_sdp  # noqa: E402

NOISE = 0.01     # uniform +-NOISE on inliers
EPS = 0.02       # tolerance of the Algorithm 1 runs


def line_data(n, seed=0, frac=0.2, d=2):
    """x (N,) for d = 2 (a line), else the (N, d) design [x_1..x_{d-1}, 1]; y; outlier mask."""
    rng = np.random.default_rng(seed)
    if d == 2:
        x = rng.uniform(0, 1, n)
        y = 0.7 * x + 0.2 + rng.uniform(-NOISE, NOISE, n)
    else:
        x = np.c_[rng.uniform(0, 1, (n, d - 1)), np.ones(n)]
        y = x @ rng.uniform(-1, 1, d) + rng.uniform(-NOISE, NOISE, n)
    out = rng.choice(n, int(round(frac * n)), replace=False)
    y[out] += rng.choice([-1, 1], len(out)) * rng.uniform(0.1, 0.5, len(out))
    mask = np.zeros(n, bool)
    mask[out] = True
    return x, y, mask


def median_time(fn, repeats):
    ts, val = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        val = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), val


def one_round(n, repeats, d=2):
    x, y, _ = line_data(n, d=d)
    prob = fitmatch.LineFit(x, y, EPS)
    k = math.ceil(0.1 * n)
    cones, _ = conic_form(prob, "squared", 0.0)
    t_socp, v_socp = median_time(lambda: KSlackSOCP(cones, n, k=k).solve().objective, repeats)
    t_sdp, v_sdp = median_time(lambda: nguyen_welsch_sdp(prob.X, y, k)[0], repeats)
    rows = prob.rows()
    t_lp, v_lp = median_time(lambda: KSlackLP(rows.A, rows.b, rows.owner, n, k=k, backend="clarabel").solve().objective,
                             repeats)
    t_hs, _ = median_time(lambda: KSlackLP(rows.A, rows.b, rows.owner, n, k=k, backend="highs-simplex",
                                           warm=False).solve().objective, repeats)
    return {"n": n, "d": d, "k": k, "socp_s": t_socp, "sdp_s": t_sdp, "lp_clarabel_s": t_lp, "lp_simplex_s": t_hs,
            "sdp_over_socp": t_sdp / t_socp, "socp_value": v_socp, "sdp_value": v_sdp,
            "rel_diff": abs(v_socp - v_sdp) / max(abs(v_sdp), 1e-12), "lp_value": v_lp}


def exponent(rows, key, n_min=200, by="n"):
    pts = [(math.log(r[by]), math.log(r[key])) for r in rows if r[by] >= n_min]
    if len(pts) < 2:
        return None
    a = np.array(pts)
    return float(np.polyfit(a[:, 0], a[:, 1], 1)[0])


def full_runs(n=200):
    x, y, out = line_data(n, seed=1)
    prob = fitmatch.LineFit(x, y, EPS)
    rows = []
    for label, kw in (("linear, eps", {}), ("squared, eps", {"cost": "squared"}),
                      ("squared, eps=0", {"cost": "squared", "eps": 0.0})):
        t = time.perf_counter()
        res = fitmatch.kslack(prob, k=0.1, **kw)
        sec = time.perf_counter() - t
        rows.append({"variant": label, "rounds": res.n_lps, "removed": int((~res.inliers).sum()),
                     "outliers_caught": int((~res.inliers & out).sum()), "outliers": int(out.sum()),
                     "inliers_lost": int((~res.inliers & ~out).sum()), "max_kept_residual": res.max_inlier_residual,
                     "seconds": sec})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--dims", default=None, help="part 1b: d sweep at N = --dim-n")
    ap.add_argument("--dim-n", type=int, default=400)
    a = ap.parse_args(argv)
    sizes = [int(s) for s in a.sizes.split(",")] if a.sizes else (
        [50, 100, 200, 400] if a.quick else [50, 100, 200, 400, 800, 1600, 3200, 6400])
    load_before = os.getloadavg()
    rows = []
    for n in sizes:
        r = one_round(n, 1 if a.quick else a.repeats)
        rows.append(r)
        print(f"N={n}: SOCP {r['socp_s']:.4f} s, SDP {r['sdp_s']:.4f} s, LP clarabel {r['lp_clarabel_s']:.4f} s, "
              f"LP simplex {r['lp_simplex_s']:.4f} s, |SOCP-SDP|/SDP {r['rel_diff']:.1e}", flush=True)
    table(rows, ["n", "k", "socp_s", "sdp_s", "lp_clarabel_s", "lp_simplex_s", "sdp_over_socp", "rel_diff"],
          {"socp_s": "{:.4f}", "sdp_s": "{:.4f}", "lp_clarabel_s": "{:.4f}", "lp_simplex_s": "{:.4f}",
           "sdp_over_socp": "{:.2f}", "rel_diff": "{:.1e}"})
    exps = {key: exponent(rows, key) for key in ("socp_s", "sdp_s", "lp_clarabel_s", "lp_simplex_s")}
    print("growth exponents (N >= 200):", {k: (round(v, 2) if v is not None else None) for k, v in exps.items()})
    dims = [int(v) for v in a.dims.split(",")] if a.dims else ([2, 5, 10] if a.quick else [2, 5, 10, 20, 40])
    drows = []
    for d in dims:
        r = one_round(a.dim_n, 1 if a.quick else a.repeats, d=d)
        drows.append(r)
    print(f"\npart 1b: N = {a.dim_n}, d sweep")
    table(drows, ["n", "d", "k", "socp_s", "sdp_s", "lp_clarabel_s", "lp_simplex_s", "sdp_over_socp", "rel_diff"],
          {"socp_s": "{:.4f}", "sdp_s": "{:.4f}", "lp_clarabel_s": "{:.4f}", "lp_simplex_s": "{:.4f}",
           "sdp_over_socp": "{:.2f}", "rel_diff": "{:.1e}"})
    dexps = {key: exponent(drows, key, 5, by="d") for key in ("socp_s", "sdp_s", "lp_clarabel_s", "lp_simplex_s")}
    print("growth exponents in d (d >= 5):", {k: (round(v, 2) if v is not None else None) for k, v in dexps.items()})
    runs = full_runs()
    table(runs, ["variant", "rounds", "removed", "outliers_caught", "outliers", "inliers_lost", "max_kept_residual",
                 "seconds"], {"max_kept_residual": "{:.4g}", "seconds": "{:.3f}"})
    save("kslack_socp" + ("_quick" if a.quick else ""),
         {"one_round": rows, "growth_exponents": exps, "dim_sweep": drows, "growth_exponents_d": dexps, "algorithm1": runs, "noise": NOISE, "eps": EPS,
          "load_before": load_before, "load_after": os.getloadavg(), "command": " ".join(sys.argv)})


if __name__ == "__main__":
    main()
