"""Per-run time of EFM (default call) on Oxford Graffiti 1->2, with its time split (``res.timings``)
and the machine's load average beside each run.

    PYTHONPATH=src python benchmarks/efm_speed.py [--reps 2] [--pair 2]

Writes benchmarks/results/efm_speed.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from fitmatch import efm
from fitmatch.datasets.image_pairs import oxford_graf
from fitmatch.features import detect


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pair", type=int, default=2)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/efm_speed.json")
    args = ap.parse_args(argv)
    p = oxford_graf(args.pair)
    f1, f2 = detect(p.image_a), detect(p.image_b)
    efm(f1, f2, seed=1)  # compilation and caches
    rows = []
    for _ in range(args.reps):
        t = time.perf_counter()
        r = efm(f1, f2, seed=0)
        s = time.perf_counter() - t
        rows.append({"seconds": s, "loadavg": os.getloadavg()[0], "timings": r.timings, "energy": r.energy,
                     "n_matches": len(r.matches)})
        print(f"{s:6.2f} s (load {os.getloadavg()[0]:.1f})  " +
              " ".join(f"{k} {v:.2f}" for k, v in r.timings.items() if v) + f"  E {r.energy:.3f} #m {len(r.matches)}",
              flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"command": " ".join(sys.argv), "n_features": [len(f1), len(f2)],
                                          "rows": rows}, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
