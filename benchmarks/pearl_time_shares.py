"""Where PEARL's time goes: process CPU time of each step (proposal sampling with its minimal solves,
proposal polish, alpha-expansion, re-estimation, cost matrices) over the AdelaideRMF scenes, seed 0.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/pearl_time_shares.py --model homography

The steps are timed by wrapping the model class's methods and the engine call that pearl makes
(so the shares add up to less than 100 %: the rest is pearl's own bookkeeping). One BLAS thread
keeps idle BLAS threads from adding CPU time. Prints a table and writes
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
from fitmatch.datasets.image_pairs import ADELAIDE_F_SCENES, ADELAIDE_SCENES, adelaide, adelaide_fundamental
from fitmatch.models import MODELS

RESULTS = Path(__file__).resolve().parent / "results"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=("homography", "fundamental"), default="homography")
    args = ap.parse_args()
    spent = collections.Counter()

    def timed(owner, name, key):
        f = getattr(owner, name)

        def g(*a, **k):
            t = time.process_time()
            try:
                return f(*a, **k)
            finally:
                spent[key] += time.process_time() - t
        setattr(owner, name, g)

    cls = MODELS[args.model]
    for name in ("refine", "polish", "solve_minimal", "costs"):
        timed(cls, name, name)
    timed(P, "alpha_expansion", "alpha_expansion")
    timed(P, "sample_models", "sample_models (incl. solve_minimal)")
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
    rows = [(k, v, 100.0 * v / total) for k, v in spent.most_common()]
    print(f"PEARL ({args.model}), {len(data)} scenes, seed 0: {total:.3f} s CPU")
    print("| step | CPU s | share |\n|---|---|---|")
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
