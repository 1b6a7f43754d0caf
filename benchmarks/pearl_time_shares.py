"""Where PEARL's time goes: process CPU time of each step (proposal sampling with its minimal solves,
neighbour lists, proposal polish, alpha-expansion, re-estimation, cost matrices) over the AdelaideRMF
scenes, seed 0, at the model class's defaults.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/pearl_time_shares.py --model homography
    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/pearl_time_shares.py --model fundamental

The steps are timed by wrapping the model class's methods and the functions that pearl calls (so
the shares add up to less than 100 %: the rest is pearl's own bookkeeping). With consensus runs
(``consensus_runs`` > 1, the fundamental default) every step is attributed to its phase: ``run``
(inside one of the R independent runs; ``run: all`` is the runs' total) or ``consensus`` (after
the runs: ``consensus: medoid`` and ``consensus: vote`` choose the labelling,
``consensus: final refits`` re-estimates its models, ``consensus: energy`` evaluates it), and
``setup`` is the work done once before the runs (the neighbour graph). One BLAS thread keeps idle
BLAS threads from adding CPU time. Prints a table and writes
benchmarks/results/pearl_time_shares_<model>.json.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import time
from pathlib import Path

import fitmatch.algorithms.pearl as P
import fitmatch.algorithms.pearl_consensus as PC
import fitmatch.models.base as B
from fitmatch.datasets.image_pairs import ADELAIDE_F_SCENES, ADELAIDE_SCENES, adelaide, adelaide_fundamental
from fitmatch.models import MODELS

RESULTS = Path(__file__).resolve().parent / "results"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=("homography", "fundamental"), default="homography")
    args = ap.parse_args()
    spent = collections.Counter()
    phase = ["setup"]   # "setup" before the runs, "run" inside one, "consensus" after them

    def timed(owner, name, key, set_phase=None):
        f = getattr(owner, name)

        def g(*a, **k):
            before = phase[0]
            if set_phase is not None:
                phase[0] = set_phase
            t = time.process_time()
            try:
                return f(*a, **k)
            finally:
                spent[f"{phase[0]}: {key}"] += time.process_time() - t
                phase[0] = before
        setattr(owner, name, g)

    def timed_runs(f):   # consensus_fit(fit, ...): each call of fit is one run
        def g(fit, seed, runs, settle):
            def fit_timed(rng):
                phase[0] = "run"
                t = time.process_time()
                try:
                    return fit(rng)
                finally:
                    spent["run: all"] += time.process_time() - t
                    phase[0] = "consensus"
            try:
                return f(fit_timed, seed, runs, settle)
            finally:
                phase[0] = "setup"
        return g

    cls = MODELS[args.model]
    for name in ("refine", "polish", "solve_minimal", "costs", "neighbourhood"):
        timed(cls, name, name)
    timed(P, "alpha_expansion", "alpha_expansion")
    timed(P, "sample_models", "sample_models (incl. solve_minimal, neighbour lists)")
    timed(P, "energy_parts", "energy_parts")
    for owner in (B, P):   # the k-hop neighbour lists of local sampling and restarts
        for name in ("neighbour_lists", "neighbour_csr", "sampling_neighbours"):
            if hasattr(owner, name):
                timed(owner, name, name)
    P.consensus_fit = timed_runs(P.consensus_fit)
    timed(PC, "medoid", "medoid")
    timed(PC, "vote", "vote")
    timed(P, "refit_labelling", "final refits")
    names = ADELAIDE_SCENES if args.model == "homography" else ADELAIDE_F_SCENES
    load = adelaide if args.model == "homography" else adelaide_fundamental
    data = [load(n) for n in names]
    P.pearl(data[0].matches[:, :2], data[0].matches[:, 2:], model=args.model, seed=99, n_proposals=20)  # compile
    spent.clear()
    load0 = os.getloadavg()
    total = 0.0
    for pair in data:
        t = time.process_time()
        P.pearl(pair.matches[:, :2], pair.matches[:, 2:], model=args.model, seed=0)
        total += time.process_time() - t
    rows = [(k, v, 100.0 * v / total) for k, v in sorted(spent.items(), key=lambda kv: (kv[0].split(":")[0], -kv[1]))]
    print(f"PEARL ({args.model}), {len(data)} scenes, seed 0: {total:.3f} s CPU "
          f"(load {load0[0]:.2f} -> {os.getloadavg()[0]:.2f})")
    print("| phase: step | CPU s | share |\n|---|---|---|")
    for k, v, sh in rows:
        print(f"| {k} | {v:.3f} | {sh:.1f} % |")
    RESULTS.mkdir(parents=True, exist_ok=True)
    fn = RESULTS / f"pearl_time_shares_{args.model}.json"
    fn.write_text(json.dumps(dict(model=args.model, scenes=list(names), total_cpu_seconds=total,
                                  steps={k: dict(seconds=v, share=sh) for k, v, sh in rows},
                                  blas_threads=os.environ.get("OPENBLAS_NUM_THREADS"),
                                  loadavg_before=load0, loadavg_after=os.getloadavg()), indent=1) + "\n")
    print(f"wrote {fn}")


if __name__ == "__main__":
    main()
