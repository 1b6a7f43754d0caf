"""Why the K-slack potential outlier set O of (6) exceeds K on SfM LPs: the tie structure.

    PYTHONPATH=src python benchmarks/sfm_ties.py [--quick] [--sets house2,syn:10000,dino2] [--k 0.1]
        [--backends clarabel,highs-simplex] [--out benchmarks/results/sfm_ties.json]

Solves the first K-slack LP (10) (K = ceil(k N)) of each set and looks at the tight slacks
around s^K (the K-th largest positive slack):

* ``|O|`` for relative tie tolerances 0, 1e-12 ... 1e-3 (``s_i >= s^K (1 - r)``);
* the relative gaps ``(s^K - s_i) / s^K`` of the data just below s^K (is there a gap between
  exact ties and the rest, and where?);
* of the tied data (within 1e-6 below s^K but not above it), how many share their 3-D point
  with an observation strictly above s^K (a point's local variables balance its observations
  at the kink alpha of (10)), which row attains the slack (reprojection or depth), and the
  LP's alpha against s^K.

Sets: names of benchmarks/sfm_table2.py (dino2, house2, lund2, ...) or ``syn:M`` (synthetic
scene of about M observations as in benchmarks/sfm_scale.py).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fitmatch.engines.lp import KSlackLP  # noqa: E402
from fitmatch.problems.sfm import KnownRotationSfM  # noqa: E402

OUT = Path(__file__).resolve().parent / "results"
RTOLS = (0.0, 1e-12, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3)


def load_set(name):
    if name.startswith("syn:"):
        from sfm_scale import scene_for
        return scene_for(int(name[4:]))[0]
    from sfm_table2 import load
    return load(name)


def analyse(prob, k, backend, solver_options=None):
    r = prob.rows()
    lb, ub = prob.var_bounds()
    kk = math.ceil(k * prob.n_data) if k < 1 else int(k)
    lp = KSlackLP(r.A, r.b, r.owner, prob.n_data, k=kk, lb=lb, ub=ub, backend=backend,
                  solver_options=solver_options or {})
    t0 = time.perf_counter()
    sol = lp.solve()
    sec = time.perf_counter() - t0
    s = sol.slack
    pos = s[s > 1e-7]
    sk = float(np.partition(pos, len(pos) - kk)[len(pos) - kk]) if len(pos) > kk else float("nan")
    out = {"backend": backend, "n_obs": int(prob.n_data), "K": kk, "seconds": sec, "positive": int(len(pos)),
           "s_K": sk, "alpha": sol.alpha, "objective": sol.objective, "topk_objective": sol.topk_objective,
           "solver_options": solver_options or {}}
    if not np.isfinite(sk):
        return out
    out["O_size"] = {f"{rt:g}": int(np.sum((s > 1e-7) & (s >= sk * (1 - rt)))) for rt in RTOLS}
    out["above_1e-6"] = int(np.sum(s > sk * (1 + 1e-6)))
    gap = (sk - s) / sk
    below = np.sort(gap[(gap > 0)])[:20]
    out["first_gaps_below_sK"] = below.tolist()
    edges = [0, 1e-14, 1e-12, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2]
    out["gap_histogram"] = {f"[{a:g},{b:g})": int(np.sum((np.abs(gap) >= a) & (np.abs(gap) < b)))
                            for a, b in zip(edges[:-1], edges[1:])}
    tied = np.flatnonzero((s > 1e-7) & (np.abs(gap) <= 1e-6))
    top = np.flatnonzero(s > sk * (1 + 1e-6))
    pt = prob.point
    top_points = np.zeros(prob.n_points, dtype=bool)
    top_points[pt[top]] = True
    out["tied"] = int(len(tied))
    out["tied_sharing_point_with_top"] = int(top_points[pt[tied]].sum())
    out["tied_points"] = int(len(np.unique(pt[tied])))
    in_O = np.bincount(pt[np.flatnonzero((s > 1e-7) & (s >= sk * (1 - 1e-6)))], minlength=prob.n_points)
    out["tied_isolated"] = int(np.sum(in_O[pt[tied]] < 2))  # no other observation of its point in O
    # which row of the datum attains the tight slack (0-3 reprojection, 4-5 depth)
    g = (r.A @ sol.w - r.b).reshape(prob.n_data, 6)
    which = np.argmax(g, axis=1)
    out["tied_attained_by_depth_row"] = int(np.sum(which[tied] >= 4))
    out["top_attained_by_depth_row"] = int(np.sum(which[top] >= 4))
    # second-largest row of tied data also at the same value? (two rows active = a vertex kink)
    gs = np.sort(g[tied], axis=1)
    out["tied_with_two_rows_at_sK"] = int(np.sum(np.abs(gs[:, -2] - sk) <= 1e-6 * sk))
    # tied observations per point with a top observation
    cnt = np.bincount(pt[tied], minlength=prob.n_points)
    out["tied_per_point_hist"] = {str(i): int(np.sum(cnt == i)) for i in range(1, 7)}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="House 2, K = 3%% only (about 10 s)")
    ap.add_argument("--sets", default="house2,syn:10000")
    ap.add_argument("--k", type=float, default=0.1)
    ap.add_argument("--backends", default="clarabel")
    ap.add_argument("--loose", action="store_true", help="also Clarabel at tolerances 1e-7 (noise test)")
    ap.add_argument("--out", default=str(OUT / "sfm_ties.json"))
    a = ap.parse_args(argv)
    if a.quick:
        a.sets, a.k = "house2", 0.03
    path = Path(a.out)
    results = json.loads(path.read_text()) if path.exists() else {}
    for name in a.sets.split(","):
        d = load_set(name)
        prob = KnownRotationSfM(d.obs, d.K, d.R, 2.0, (0.1, 100.0))
        runs = []
        variants = [(b, None) for b in a.backends.split(",")]
        if a.loose:
            variants.append(("clarabel", {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7}))
        for be, opts in variants:
            res = analyse(prob, a.k, be, opts)
            runs.append(res)
            print(name, json.dumps(res, indent=None), flush=True)
        results[f"{name}/k={a.k:g}"] = runs
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
