"""Leave-one-scene-out over the union of saved ``adelaide_cv.py --configs`` runs (same model, seeds
and scenes): the per-scene rows are read back, a configuration present in several runs is kept
once (its rows must agree), and the choice is repeated over all of them.

    PYTHONPATH=src python benchmarks/adelaide_cv_union.py --model fundamental energy6 support6 support6b

``--set NAME:INDEX:KEY=VALUE`` corrects a saved configuration's keyword set for display and
de-duplication (e.g. an option whose default changed after the run).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from adelaide_cv import RESULTS, cross_validate


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True, choices=("homography", "fundamental"))
    ap.add_argument("names", nargs="+", help="--configs-name of each saved run")
    ap.add_argument("--set", action="append", default=[], help="NAME:INDEX:KEY=VALUE (VALUE as JSON)")
    a = ap.parse_args()
    fix = {}
    for s in a.set:
        name, idx, kv = s.split(":", 2)
        k, v = kv.split("=", 1)
        fix.setdefault((name, int(idx)), {})[k] = json.loads(v)
    configs, rows, scenes, seeds = [], [], None, None
    for name in a.names:
        d = json.loads((RESULTS / f"adelaide_cv_{a.model}_configs_{name}.json").read_text())
        if scenes is None:
            scenes, seeds = d["scenes"], d["seeds"]
        if d["scenes"] != scenes or d["seeds"] != seeds:
            raise SystemExit(f"{name}: other scenes or seeds than {a.names[0]}")
        for i, (c, e) in enumerate(zip(d["configs"], d["per_scene"])):
            c = dict(c, **fix.get((name, i), {}))
            if c in configs:
                if not np.allclose(rows[configs.index(c)], e):
                    raise SystemExit(f"{name}: {json.dumps(c)} disagrees with an earlier run")
                continue
            configs.append(c)
            rows.append(e)
    E = np.array(rows)
    best, cv, chosen = cross_validate(E)
    print("| configuration | mean % | " + " | ".join(scenes) + " |")
    print("|---|---|" + "---|" * len(scenes))
    for c, e in zip(configs, E):
        print(f"| `{json.dumps(c)}` | {e.mean():.2f} | " + " | ".join(f"{x:.1f}" for x in e) + " |")
    print(f"\n{len(configs)} configurations, {seeds} seeds: in-sample {json.dumps(configs[best])} "
          f"{E[best].mean():.2f} %; leave-one-scene-out {cv.mean():.2f} % (median {np.median(cv):.2f} %)")
    for n, c in zip(scenes, chosen):
        print(f"  held out {n}: {json.dumps(configs[c])} {cv[scenes.index(n)]:.1f} %")


if __name__ == "__main__":
    main()
