"""Table 2 of Yu et al. (CVPR'11) on known-rotation SfM data: L1 (k="all"), 1-slack (k=1) and
K-slack (k = ceil(10% N)) with eps = 2 px, depth [0.1, 100].

    PYTHONPATH=src python benchmarks/sfm_table2.py [--quick] [--sets dino,house2,...]
        [--methods l1,1slack,kslack] [--budget 300] [--backend clarabel] [--sweep] [--plots]
        [--norm linf|l2]

``--norm l2``: the Euclidean reprojection error, one second-order cone per observation
(``KnownRotationSfM(..., norm="l2")``, an SOCP per round, Clarabel, no working set); results go
to benchmarks/results/sfm_table2_l2.json unless --out says otherwise, and "LPs" counts SOCPs.

Columns: LPs, removed observations (points), CPU s (K-slack wall time, LPs included; ratio =
this total / the wall time of the first (cold, no working set) LP of the L1 run, problem build
included), per-LP wall seconds with working-set passes and W sizes (data), RMS
(Euclidean px) of the last LP's model on the kept data with the solver named, RMS after the
final least-squares refinement. 1-slack runs are stopped after --budget seconds (marked).
Writes benchmarks/results/sfm_table2.json (+ PNGs with --sweep / --plots).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import sys
import time
from pathlib import Path

import clarabel  # noqa: F401  (imported before any timing: the first LP of a run must not pay for it)
import highspy  # noqa: F401
import numpy as np

from fitmatch.algorithms.sfm import kslack_sfm
from fitmatch.engines.small_lp import minmax_lp
from fitmatch.datasets import sfm as ds
from fitmatch.problems.sfm import KnownRotationSfM

OUT = Path(__file__).resolve().parent / "results"
PAPER_DINO = {"l1": (1, 9301, 2503, 4.8, 1.05), "1slack": (234, 5861, 1437, 424.0, 0.80),
              "kslack": (6, 6843, 1707, 21.3, 0.42)}
SETS = {  # name -> (loader, perturb?)
    "dino2": ("dinosaur", True), "house": ("model_house", False), "house2": ("model_house", True),
    "merton1": ("merton_college_1", False), "merton12": ("merton_college_1", True),
    "lund": ("lund_door", False), "lund2": ("lund_door", True), "alcatraz": ("alcatraz", False),
}
METHOD_K = {"l1": "all", "1slack": 1, "kslack": 0.1}
# the block completions' numba kernel, compiled (first run: ~8 s) or loaded from numba's disk
# cache (~0.8 s) before any timing, as clarabel / highspy are imported above
minmax_lp(np.ones((1, 3)), np.zeros(1), np.array([0, 1]))


class Budget(Exception):
    pass


def load(name):
    loader, pert = SETS[name]
    d = ds.load(loader)
    if pert:
        d, _ = ds.perturb(d, 0.15, 5.0, seed=0)
    return d


def peak_rss_mb():
    """Peak resident set size of this process so far (ru_maxrss, a running max over all runs)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_one(d, method, backend, budget, k=None, verbose=True, ws="auto", solver_options=None, norm="linf"):
    prob = KnownRotationSfM(d.obs, d.K, d.R, 2.0, (0.1, 100.0), norm=norm)
    t0 = time.perf_counter()
    log = []

    c0 = time.process_time()
    t_last = [t0, c0]

    def progress(r, alive):
        now, cnow = time.perf_counter(), time.process_time()
        log.append({"index": r.index, "n_data": r.n_data, "removed": len(r.removed), "solver_seconds": r.seconds,
                    "update_seconds": r.update_seconds, "wall_seconds": now - t_last[0],
                    "cpu_seconds": cnow - t_last[1], "passes": r.n_inner,
                    "w_first": r.n_start, "w_last": r.n_active, "objective": r.objective})
        t_last[0], t_last[1] = now, cnow
        if verbose:
            print(f"    [{method}] LP {r.index}: {r.n_data} obs, objective {r.objective:.4g}, "
                  f"removed {len(r.removed)} ({len(r.dependent)} dependent), {log[-1]['wall_seconds']:.1f} s "
                  f"(solver {r.seconds:.1f}) {r.backend}, passes {r.n_inner}, W {r.n_start}->{r.n_active}",
                  flush=True, file=sys.stderr)
        if budget and time.perf_counter() - t0 > budget and len(r.removed):
            raise Budget()

    kk = METHOD_K[method] if k is None else k
    try:
        run = kslack_sfm(prob, k=kk, refine=True, backend=backend, progress=progress, working_set=ws,
                         solver_options=solver_options)
    except Budget:
        return {"method": method, "stopped_after_s": budget, "lps_done": len(log),
                "removed_so_far": int(sum(r["removed"] for r in log)), "seconds": time.perf_counter() - t0,
                "backend": backend, "complete": False, "lp_log": log, "working_set": ws,
                "peak_rss_mb": peak_rss_mb()}
    s = run.summary()
    s.update(lp_log=log, working_set=ws, lp_wall_seconds=[e["wall_seconds"] for e in log],
             cpu_seconds=sum(e["cpu_seconds"] for e in log), first_lp_cpu_seconds=log[0]["cpu_seconds"])
    s.update(method=method, complete=True, seconds=run.seconds, points_refined=None,
             refine_seconds=run.extra_seconds, wall_with_refine_s=time.perf_counter() - t0,
             cpu_s_process=time.process_time(), peak_rss_mb=peak_rss_mb(),
             first_lp_seconds=log[0]["wall_seconds"], first_lp_solver_seconds=run.result.rounds[0].seconds,
             ratio_total_over_first_lp=run.seconds / log[0]["wall_seconds"])
    s["_points"] = run.model.points[np.bincount(prob.point[run.inliers], minlength=prob.n_points) >= 2]
    return s


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="House and Merton I only, K-slack and L1")
    ap.add_argument("--sets", default="dino2,house,house2,merton1,merton12,lund,lund2,alcatraz")
    ap.add_argument("--methods", default="l1,1slack,kslack")
    ap.add_argument("--budget", type=float, default=300.0, help="stop any run after this many s")
    ap.add_argument("--backend", default="clarabel")
    ap.add_argument("--backend-1slack", default=None, help="backend for the 1-slack runs (default --backend)")
    ap.add_argument("--solver-options", default=None,
                    help='JSON dict for the LP engine, e.g. \'{"max_iter": 1000}\' (Clarabel settings)')
    ap.add_argument("--sweep", action="store_true", help="K sweep (Fig. 8) on the first set")
    ap.add_argument("--plots", action="store_true", help="3-D scatter PNG per set (K-slack)")
    ap.add_argument("--out", default=None, help="default results/sfm_table2.json (linf), sfm_table2_l2.json (l2)")
    ap.add_argument("--norm", default="linf", choices=["linf", "l2"], help="reprojection error norm")
    ap.add_argument("--table-only", action="store_true", help="print the table of the JSON and exit")
    ap.add_argument("--working-set", default="auto", choices=["auto", "on", "off"],
                    help="kslack(working_set=...): auto (block working set for K <= N/4), on, off")
    a = ap.parse_args(argv)
    sets = ["house", "merton1"] if a.quick else a.sets.split(",")
    methods = ["l1", "kslack"] if a.quick else a.methods.split(",")
    out_path = Path(a.out) if a.out else OUT / ("sfm_table2.json" if a.norm == "linf" else "sfm_table2_l2.json")
    results = json.loads(out_path.read_text()) if out_path.exists() else {}
    results.setdefault("runs", {})
    if a.table_only:
        return print_table(results)
    for name in sets:
        d = load(name)
        print(f"== {name}: {d.n_cameras} cameras, {d.n_points} points, {d.n_obs} observations", flush=True)
        for m in methods:
            be = a.backend_1slack if (m == "1slack" and a.backend_1slack) else a.backend
            ws = {"auto": "auto", "on": True, "off": False}[a.working_set]
            opts = json.loads(a.solver_options) if a.solver_options else None
            r = run_one(d, m, be, a.budget, ws=ws, solver_options=opts, norm=a.norm)
            if opts:
                r["solver_options"] = opts
            pts = r.pop("_points", None)
            r.update(dataset=name, n_obs=d.n_obs, n_points=d.n_points, n_cameras=d.n_cameras, norm=a.norm,
                     load_avg=os.getloadavg())
            results["runs"][f"{name}/{m}"] = r
            print(fmt(name, m, r), flush=True)
            out_path.parent.mkdir(parents=True, exist_ok=True)
            out_path.write_text(json.dumps(results, indent=1, default=float))
            if a.plots and m == "kslack" and pts is not None:
                from fitmatch.plotting.sfm import scatter3d
                scatter3d(pts, OUT / f"sfm_{name}_kslack.png", title=f"{name}: K-slack (K=10%N)")
    if a.sweep:
        name = sets[0]
        d = load(name)
        sweep = []
        for frac in (1 / d.n_obs, 0.01, 0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0):
            k = 1 if frac == 1 / d.n_obs else ("all" if frac == 1.0 else frac)
            r = run_one(d, "kslack", a.backend, a.budget, k=k, verbose=False, norm=a.norm)
            r.pop("_points", None)
            r["k_fraction"] = frac
            sweep.append(r)
            print("sweep", frac, fmt(name, f"K={k}", r), flush=True)
        results["sweep"] = {"dataset": name, "runs": sweep}
        out_path.write_text(json.dumps(results, indent=1, default=float))
        from fitmatch.plotting.sfm import k_sweep
        k_sweep(sweep, d.n_obs, OUT / f"sfm_ksweep_{name}.png", title=name)
    print_table(results)


def fmt(name, m, r):
    if not r.get("complete"):
        return (f"{name:10s} {m:7s} STOPPED after {r['seconds']:.0f} s: {r['lps_done']} LPs, "
                f"{r['removed_so_far']} obs removed so far")
    return (f"{name:10s} {m:7s} LPs {r['lps']:4d}  removed {r['removed_obs']:6d} ({r['removed_points']:5d})  "
            f"CPU {r['seconds']:8.1f} s  RMS {r['rms_lp']:.3f} [{r['backend']}]  refined {r['rms_refined']:.3f}  "
            f"total/first-LP {r['ratio_total_over_first_lp']:.2f}  refine {r.get('refine_seconds', 0):.1f} s  "
            f"peak RSS {r.get('peak_rss_mb', 0):.0f} MB")


def lp_cell(r):
    log = r.get("lp_log") or []
    if not log or not isinstance(log[0], dict):
        return ""
    if len(log) > 6:
        s = [e["wall_seconds"] for e in log]
        p = [e["passes"] for e in log]
        return (f"{len(log)} LPs {min(s):.1f}-{max(s):.1f} s (mean {np.mean(s):.2f}), passes {min(p)}-{max(p)}, "
                f"W <= {max(e['w_last'] for e in log)}")
    return ", ".join(f"{e['wall_seconds']:.1f} s [{e['passes']}p, W {e['w_first']}->{e['w_last']}]" for e in log)


def print_table(results):
    print("\n| data | method | LPs | removed (points) | CPU s | RMS last LP (solver) | RMS refined | total / cold L1 LP, wall (CPU) "
          "| per LP: wall s [passes, W first->last] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for key, r in results["runs"].items():
        name, m = key.split("/")
        l1 = results["runs"].get(f"{name}/l1", {})
        ratio = ""
        if l1.get("complete") and r.get("complete"):
            ratio = f"{r['seconds'] / l1['first_lp_seconds']:.2f}"
            if "cpu_seconds" in r and "first_lp_cpu_seconds" in l1:
                ratio += f" (CPU {r['cpu_seconds'] / l1['first_lp_cpu_seconds']:.2f})"
        if r.get("complete"):
            print(f"| {name} | {m} | {r['lps']} | {r['removed_obs']} ({r['removed_points']}) | {r['seconds']:.1f} | "
                  f"{r['rms_lp']:.3f} ({r['backend']}) | {r['rms_refined']:.3f} | {ratio} | {lp_cell(r)} |")
        else:
            print(f"| {name} | {m} | stopped: {r['lps_done']} LPs in {r['seconds']:.0f} s | {r['removed_so_far']} so far "
                  f"| | | | | {lp_cell(r)} |")
        if name == "dino2" and m in PAPER_DINO:
            p = PAPER_DINO[m]
            print(f"| Dino (paper) | {m} | {p[0]} | {p[1]} ({p[2]}) | {p[3]} | {p[4]} (MOSEK) | | {p[3] / 4.8:.1f} |")


if __name__ == "__main__":
    main()
