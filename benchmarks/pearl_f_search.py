"""PEARL-F search diagnosis on AdelaideRMF-F: per scene, the energy PEARL reaches against the energy
of the ground-truth labelling (models re-fitted on each labelled motion) and of PEARL started from
those models (no proposals, no restarts); a search change helps only where the found energy lies
above the ground truth's. Last, per scene over all runs (seeds x configurations): the rank
correlation of final energy and misclassification, and the mean error of the runs that end below
the ground-truth start's energy and of those that end above it.

    PYTHONPATH=src python benchmarks/pearl_f_search.py --seeds 6
    PYTHONPATH=src python benchmarks/pearl_f_search.py --seeds 6 --configs '[{}, {"restarts": 3}]' --name restarts
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from fitmatch.algorithms.pearl import pearl
from fitmatch.datasets.image_pairs import ADELAIDE_F_SCENES, adelaide_fundamental
from fitmatch.engines.graphcut import energy_parts
from fitmatch.evaluation.misclassification import misclassification
from fitmatch.models import get_model
from fitmatch.models.fundamental import eight_point

RESULTS = Path(__file__).resolve().parent / "results"


def truth_energy(src, dst, truth, M):
    """Energy (default T, β, λ) of the ground-truth labelling with each motion's model fitted on its
    matches (8-point, then the model's refinement), and those models."""
    models = []
    for k in sorted(set(truth.tolist()) - {0}):
        m = truth == k
        F = eight_point(src[m], dst[m])
        models.append(M.refine(F, src[m], dst[m], max_nfev=M.refit_nfev))
    D = np.empty((len(src), len(models) + 1))
    D[:, :-1] = M.costs(models, src, dst, cap=10.0 * M.threshold)
    D[:, -1] = M.threshold
    h = np.r_[np.full(len(models), M.label_cost), 0.0]
    edges = M.neighbourhood(src, dst)
    lab = np.where(truth == 0, len(models), truth - 1)
    return sum(energy_parts(D, h, edges, np.full(len(edges), M.smoothness), lab)), models


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--configs", default="[{}]")
    ap.add_argument("--name", default="default")
    ap.add_argument("--scenes", default=",".join(ADELAIDE_F_SCENES))
    a = ap.parse_args()
    configs = json.loads(a.configs)
    M = get_model("fundamental")
    rows = []
    names = a.scenes.split(",")
    secs = np.zeros(len(configs))
    print(f"{'scene':18s} {'E_gt':>8s} {'E_gtstart':>9s} {'err_gts':>7s} | " +
          " | ".join(f"c{c}: dE  err" for c in range(len(configs))))
    for name in names:
        pair = adelaide_fundamental(name)
        src, dst = pair.matches[:, :2], pair.matches[:, 2:]
        e_gt, gt_models = truth_energy(src, dst, pair.labels, M)
        g = pearl(src, dst, model="fundamental", initial_models=gt_models, n_proposals=0, restarts=0, seed=0)
        row = dict(scene=name, e_truth=e_gt, e_truth_start=g.energy,
                   err_truth_start=100 * misclassification(g.labels, pair.labels), configs=[])
        for ci, cfg in enumerate(configs):
            es, errs, ts = [], [], []
            for seed in range(a.seeds):
                t = time.perf_counter()
                r = pearl(src, dst, model="fundamental", seed=seed, **cfg)
                ts.append(time.perf_counter() - t)
                es.append(r.energy)
                errs.append(100 * misclassification(r.labels, pair.labels))
            secs[ci] += sum(ts)
            row["configs"].append(dict(energy=float(np.mean(es)), error=float(np.mean(errs)),
                                       energies=es, errors=errs, seconds=float(np.sum(ts))))
        rows.append(row)
        print(f"{name:18s} {e_gt:8.1f} {g.energy:9.1f} {row['err_truth_start']:7.2f} | " +
              " | ".join(f"{c['energy'] - g.energy:+7.1f} {c['error']:5.2f}" for c in row["configs"]), flush=True)
    print(f"{'mean':18s} {'':8s} {'':9s} {np.mean([r['err_truth_start'] for r in rows]):7.2f} | " +
          " | ".join(f"{np.mean([r['configs'][c]['energy'] - r['e_truth_start'] for r in rows]):+7.1f} "
                     f"{np.mean([r['configs'][c]['error'] for r in rows]):5.2f}" for c in range(len(configs))))
    print(f"{'scene':18s} {'runs':>4s} {'rho(E,err)':>10s} {'err E<E_gts':>11s} {'err E>=E_gts':>12s}")
    for row in rows:
        e = np.concatenate([c["energies"] for c in row["configs"]]) - row["e_truth_start"]
        x = np.concatenate([c["errors"] for c in row["configs"]])
        rho = float(spearmanr(e, x)[0]) if len(e) > 2 and np.ptp(e) > 0 and np.ptp(x) > 0 else float("nan")
        lo = x[e < 0].mean() if np.any(e < 0) else float("nan")
        hi = x[e >= 0].mean() if np.any(e >= 0) else float("nan")
        row.update(rho=rho, error_below=float(lo), error_above=float(hi), n_below=int(np.sum(e < 0)))
        print(f"{row['scene']:18s} {len(e):4d} {rho:10.2f} {lo:8.2f} ({np.sum(e < 0):2d}) {hi:8.2f} ({np.sum(e >= 0):2d})")
    print("seconds per config:", " ".join(f"{s:.1f}" for s in secs), " load", os.getloadavg())
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / f"pearl_f_search_{a.name}.json"
    out.write_text(json.dumps(dict(seeds=a.seeds, configs=configs, rows=rows, seconds=secs.tolist(),
                                   load=os.getloadavg()), indent=1))
    print("wrote", out)


if __name__ == "__main__":
    main()
