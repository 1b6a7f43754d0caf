"""CPU time of PEARL-F candidate settings (n_proposals, consensus_runs, no restarts) against the
former defaults (500 proposals, 2 restarts, 1 run) and sequential OpenCV USAC_MAGSAC, all
interleaved per pair and seed in one process (process CPU time, median over seeds 0..1 per pair).
The keys name the candidates of pearl_consensus_runs.py (``--ratios`` there).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src FITMATCH_DATA=... python benchmarks/pearl_consensus_cost.py
    # homographies (AdelaideRMF-H; against the H default, 300 proposals, 1 run; results/pearl_consensus/homography/):
    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src FITMATCH_DATA=... python benchmarks/pearl_consensus_cost.py homography
"""
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from adelaide_cv import sequential_usac
from fitmatch.algorithms.pearl import pearl
from fitmatch.datasets.image_pairs import ADELAIDE_F_SCENES, ADELAIDE_SCENES, adelaide, adelaide_fundamental
MODEL = sys.argv[1] if len(sys.argv) > 1 else "fundamental"
OUT = Path(__file__).resolve().parent / "results" / "pearl_consensus"
# per model class: the reference single run and (proposals, consensus runs) of the candidates
SETTINGS = {
    "homography": ("np300_r0", dict(n_proposals=300, restarts=0), ((300, (2, 3)), (200, (2, 3)), (100, (2, 3)))),
    "fundamental": ("defaults", dict(n_proposals=500, restarts=2), ((200, (4, 5)), (150, (4, 5)), (100, (5, 6)))),
}
name, base, grid = SETTINGS[MODEL]
ref = f"{name}|R1|energy"
cfgs = {ref: dict(base, consensus_runs=1)}
for npr, Rs in grid:
    for R in Rs:
        cfgs[f"np{npr}_r0|R{R}|vote"] = dict(n_proposals=npr, restarts=0, consensus_runs=R)
if MODEL == "homography":
    data = {n: adelaide(n) for n in ADELAIDE_SCENES}
    OUT = OUT / "homography"
else:
    data = {n: adelaide_fundamental(n) for n in ADELAIDE_F_SCENES}
p = next(iter(data.values()))
for c in cfgs.values():   # compile every path first (the restarts' samplers too)
    pearl(p.matches[:, :2], p.matches[:, 2:], model=MODEL, seed=99, **{**c, "n_proposals": 20})
T = {k: [] for k in list(cfgs) + ["opencv"]}
for n, p in data.items():
    s_, d_ = p.matches[:, :2], p.matches[:, 2:]
    tt = {k: [] for k in T}
    for seed in range(2):
        for k, c in cfgs.items():
            t = time.process_time(); pearl(s_, d_, model=MODEL, seed=seed, **c); tt[k].append(time.process_time() - t)
        t = time.process_time(); sequential_usac(s_, d_, MODEL, seed=seed); tt["opencv"].append(time.process_time() - t)
    for k in T: T[k].append(float(np.median(tt[k])))
    print(n, {k: round(v[-1], 3) for k, v in T.items()}, flush=True)
oc = np.array(T["opencv"])
out = {k: dict(median_ratio=float(np.median(np.array(v) / oc)), total_ratio=float(sum(v) / oc.sum()), rel_old=float(sum(v) / sum(T[ref]))) for k, v in T.items()}
print(json.dumps(out, indent=1)); print(os.getloadavg())
fn = OUT / "cpu_cost_candidates.json"
fn.write_text(json.dumps(dict(per_pair=T, summary=out, loadavg=os.getloadavg()), indent=1) + "\n")
