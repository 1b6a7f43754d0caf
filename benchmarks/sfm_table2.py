"""Table 2 of Yu et al. (CVPR'11) on known-rotation SfM data: L1 (k="all"), 1-slack (k=1) and
K-slack (k = ceil(10% N)) with eps = 2 px, depth [0.1, 100].

    PYTHONPATH=src python benchmarks/sfm_table2.py [--quick] [--sets dino,house2,...]
        [--methods l1,1slack,kslack] [--budget 300] [--backend clarabel] [--sweep] [--plots]

Columns: LPs, removed observations (points), CPU s (K-slack wall time, LPs included), RMS
(Euclidean px) of the last LP's model on the kept data with the solver named, RMS after the
final least-squares refinement. 1-slack runs are stopped after --budget seconds (marked).
Writes benchmarks/results/sfm_table2.json (+ PNGs with --sweep / --plots).
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
from pathlib import Path

import numpy as np

from fitmatch.algorithms.sfm import kslack_sfm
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


def run_one(d, method, backend, budget, k=None, verbose=True, solver_options=None):
    prob = KnownRotationSfM(d.obs, d.K, d.R, 2.0, (0.1, 100.0))
    t0 = time.perf_counter()
    log = []

    def progress(r, alive):
        log.append((r.index, r.n_data, len(r.removed), r.seconds))
        if verbose:
            print(f"    [{method}] LP {r.index}: {r.n_data} obs, objective {r.objective:.4g}, "
                  f"removed {len(r.removed)} ({len(r.dependent)} dependent), {r.seconds:.1f} s {r.backend}",
                  flush=True, file=sys.stderr)
        if budget and time.perf_counter() - t0 > budget and len(r.removed):
            raise Budget()

    kk = METHOD_K[method] if k is None else k
    try:
        run = kslack_sfm(prob, k=kk, refine=True, backend=backend, progress=progress,
                         solver_options=solver_options)
    except Budget:
        return {"method": method, "stopped_after_s": budget, "lps_done": len(log),
                "removed_so_far": int(sum(r[2] for r in log)), "seconds": time.perf_counter() - t0,
                "backend": backend, "complete": False, "lp_seconds": [r[3] for r in log],
                "peak_rss_mb": peak_rss_mb()}
    s = run.summary()
    s.update(method=method, complete=True, seconds=run.seconds, points_refined=None,
             refine_seconds=run.extra_seconds, wall_with_refine_s=time.perf_counter() - t0,
             cpu_s_process=time.process_time(), peak_rss_mb=peak_rss_mb(),
             first_lp_seconds=run.result.rounds[0].seconds,
             ratio_total_over_first_lp=run.seconds / run.result.rounds[0].seconds)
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
    ap.add_argument("--out", default=str(OUT / "sfm_table2.json"))
    ap.add_argument("--table-only", action="store_true", help="print the table of the JSON and exit")
    a = ap.parse_args(argv)
    sets = ["house", "merton1"] if a.quick else a.sets.split(",")
    methods = ["l1", "kslack"] if a.quick else a.methods.split(",")
    out_path = Path(a.out)
    results = json.loads(out_path.read_text()) if out_path.exists() else {}
    results.setdefault("runs", {})
    if a.table_only:
        return print_table(results)
    for name in sets:
        d = load(name)
        print(f"== {name}: {d.n_cameras} cameras, {d.n_points} points, {d.n_obs} observations", flush=True)
        for m in methods:
            be = a.backend_1slack if (m == "1slack" and a.backend_1slack) else a.backend
            r = run_one(d, m, be, a.budget, solver_options=json.loads(a.solver_options) if a.solver_options else None)
            if a.solver_options:
                r["solver_options"] = json.loads(a.solver_options)
            pts = r.pop("_points", None)
            r.update(dataset=name, n_obs=d.n_obs, n_points=d.n_points, n_cameras=d.n_cameras)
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
            r = run_one(d, "kslack", a.backend, a.budget, k=k, verbose=False)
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


def print_table(results):
    print("\n| data | method | LPs | removed (points) | CPU s | RMS last LP (solver) | RMS refined | total / cold L1 LP |")
    print("|---|---|---|---|---|---|---|---|")
    for key, r in results["runs"].items():
        name, m = key.split("/")
        l1 = results["runs"].get(f"{name}/l1", {})
        ratio = f"{r['seconds'] / l1['first_lp_seconds']:.2f}" if l1.get("complete") and r.get("complete") else ""
        if r.get("complete"):
            print(f"| {name} | {m} | {r['lps']} | {r['removed_obs']} ({r['removed_points']}) | {r['seconds']:.1f} | "
                  f"{r['rms_lp']:.3f} ({r['backend']}) | {r['rms_refined']:.3f} | {ratio} |")
        else:
            print(f"| {name} | {m} | stopped: {r['lps_done']} LPs in {r['seconds']:.0f} s | {r['removed_so_far']} so far | | | | |")
        if name == "dino2" and m in PAPER_DINO:
            p = PAPER_DINO[m]
            print(f"| Dino (paper) | {m} | {p[0]} | {p[1]} ({p[2]}) | {p[3]} | {p[4]} (MOSEK) | | {p[3] / 4.8:.1f} |")


if __name__ == "__main__":
    main()
