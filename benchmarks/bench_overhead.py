"""Runner overhead per task on a local Dask cluster, and the speed-up from 1 to 2 workers.

Usage::

    PYTHONPATH=src python benchmarks/bench_overhead.py [--quick]

1. Overhead: a grid of N no-op tasks (``debug.sleep`` with 0 s) through ``run_grid`` on an
   already started 2-worker ``LocalCluster``; overhead per task = wall time / N (the whole
   grid: expansion, submission, scheduling, result transfer, the JSONL log, the CSV).
   The same grid in-process is shown for comparison; cluster start-up is reported apart.
2. Speed-up: a grid of >= 20 CPU-bound tasks (``efm.homography`` on a synthetic 600-inlier pair when
   ``fitmatch.efm`` exists, else
   ``homography.ransac`` on a synthetic 600-match pair with 1000 iterations, the heaviest
   task available on main) on a 1-worker and a 2-worker cluster, alternating, 3 rounds
   (1 with --quick); speed-up = median over rounds of wall(1 worker) / wall(2 workers).

Writes ``benchmarks/results/bench_overhead.json``. The machine is shared: the load average
at the start is recorded beside the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _grid(method: str, dataset: str, params: dict, seeds: int, name: str):
    from fitmatch.bench.grid import parse_grid

    p = ", ".join(f"{k} = {json.dumps(v)}" for k, v in params.items())
    return parse_grid(f"[grid]\nname = '{name}'\nseeds = {seeds}\n[[experiment]]\nmethod = '{method}'\n"
                      f"datasets = [{dataset}]\nparams = {{ {p} }}\n", source=name)


_CPU: list = []


def _timed_run(grid, executor=None, scheduler=None):
    """Wall time of run_grid; the tasks' summed CPU seconds are appended to _CPU."""
    from fitmatch.bench.runner import load_records, run_grid

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        s = run_grid(grid, tmp, executor=executor, scheduler=scheduler, progress=False)
        wall = time.perf_counter() - t0
        _CPU.append(sum(r["cpu_s"] for r in load_records(tmp).values()))
    assert s.n_ok == s.n_tasks, (s.n_ok, s.n_tasks, s.failed[:3])
    return wall


def heavy_task():
    """(method, dataset TOML, params, description) of the heaviest task available."""
    from fitmatch.bench.tasks import available

    if "efm.homography" in available() and not available()["efm.homography"].missing():
        return ("efm.homography",
                '{ name = "synthetic_pair", n = 600, seed = 0, n_outliers_left = 120, n_outliers_right = 150 }',
                {"T": 2.0, "n_proposals": 300},
                "efm.homography (EFM2, 300 proposals) on a synthetic 600-inlier pair (fitmatch.algorithms.efm."
                "synthetic_pair), about 1.1 CPU-s per run; a Graffiti EFM run takes minutes")
    return ("homography.ransac", '{ name = "synthetic_homography", n_inliers = 400, n_outliers = 200 }',
            {"iterations": 1000, "threshold": 2.0},
            "homography.ransac (RANSAC + DLT, 1000 iterations, 600 synthetic matches); EFM not available")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer tasks")
    args = ap.parse_args(argv)
    from distributed import Client, LocalCluster

    n_noop = 100 if args.quick else 400
    n_heavy = 20 if args.quick else 24
    rounds = 1 if args.quick else 3
    load = os.getloadavg()
    res = {"load_average_at_start": load, "cpu_count": os.cpu_count(), "quick": args.quick}

    noop = _grid("debug.sleep", '"none"', {"seconds": 0.0}, n_noop, "noop")
    _timed_run(_grid("debug.sleep", '"none"', {"seconds": 0.0}, 4, "warm"), scheduler="inprocess")
    t_inproc = _timed_run(noop, scheduler="inprocess")
    t0 = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        startup = time.perf_counter() - t0
        _timed_run(_grid("debug.sleep", '"none"', {"seconds": 0.0}, 4, "warm"), executor=client.get_executor(pure=False))
        t_dask = _timed_run(noop, executor=client.get_executor(pure=False))
    res["overhead"] = {"n_tasks": n_noop, "cluster_startup_s": startup, "wall_dask_s": t_dask,
                       "per_task_dask_ms": 1000 * t_dask / n_noop, "wall_inprocess_s": t_inproc,
                       "per_task_inprocess_ms": 1000 * t_inproc / n_noop}

    method, ds, params, desc = heavy_task()
    heavy = _grid(method, ds, params, n_heavy, "heavy")
    walls: dict[int, list] = {1: [], 2: []}
    cpus: dict[int, list] = {1: [], 2: []}
    # both clusters live at once; rounds alternate 1 and 2 workers so that the (shared,
    # fluctuating) machine load hits both alike; the speed-up is the median of the round ratios
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as c1, \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c2, \
            Client(c1) as k1, Client(c2) as k2:
        ex = {1: k1.get_executor(pure=False), 2: k2.get_executor(pure=False)}
        for n in (1, 2):
            _timed_run(_grid(method, ds, params, n, "warm"), executor=ex[n])  # imports, numba, data caches
        for r in range(rounds):
            for n in ((1, 2) if r % 2 == 0 else (2, 1)):
                walls[n].append(_timed_run(heavy, executor=ex[n]))
                cpus[n].append(_CPU[-1])
    ratios = [a / b for a, b in zip(walls[1], walls[2])]
    import statistics

    res["speedup"] = {"task": desc, "method": method, "n_tasks": n_heavy, "rounds": rounds,
                      "wall_1_worker_s": walls[1], "wall_2_workers_s": walls[2], "ratios": ratios,
                      "task_cpu_1_worker_s": cpus[1], "task_cpu_2_workers_s": cpus[2],
                      "speedup": statistics.median(ratios), "load_average_at_end": os.getloadavg()}

    o, s = res["overhead"], res["speedup"]
    print(f"{'measure':44s} value")
    print(f"{'local cluster start-up (2 workers)':44s} {o['cluster_startup_s']:.2f} s")
    print(f"{'overhead per task, Dask 2 workers':44s} {o['per_task_dask_ms']:.1f} ms  ({n_noop} no-op tasks)")
    print(f"{'overhead per task, in-process':44s} {o['per_task_inprocess_ms']:.1f} ms")
    print(f"{'heavy grid, 1 worker (per round)':44s} {', '.join(f'{w:.2f}' for w in s['wall_1_worker_s'])} s"
          f"  ({n_heavy} x {method})")
    print(f"{'heavy grid, 2 workers (per round)':44s} {', '.join(f'{w:.2f}' for w in s['wall_2_workers_s'])} s")
    print(f"{'speed-up 1 -> 2 workers (median of rounds)':44s} {s['speedup']:.2f}x  "
          f"(rounds: {', '.join(f'{x:.2f}' for x in s['ratios'])})")
    print(f"{'CPU share obtained (task CPU-s / wall-s)':44s} 1 worker "
          f"{', '.join(f'{c / w:.2f}' for c, w in zip(s['task_cpu_1_worker_s'], s['wall_1_worker_s']))}, "
          f"2 workers {', '.join(f'{c / w:.2f}' for c, w in zip(s['task_cpu_2_workers_s'], s['wall_2_workers_s']))}")
    print(f"load average at start {load[0]:.2f}, at end {s['load_average_at_end'][0]:.2f} (2 cores, shared)")
    out = HERE / "results" / "bench_overhead.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
