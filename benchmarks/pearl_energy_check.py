"""Does an energy rank the ground truth of AdelaideRMF-F better? Per pair and PEARL energy setting:

* ``found``: PEARL's labelling (seeds 0..S-1), its energy and misclassification;
* ``gt``: the ground-truth labelling itself with each motion's F (8-point, then LM on the
  Sampson distance of its own matches), its energy under the same setting;
* ``gt start``: PEARL started from those F (no proposals, no restarts): the nearest local
  minimum of the setting's energy to the ground truth, its energy and misclassification.

An energy is the limit on a pair when the found labelling's energy is at most the ground-truth
start's while its error is higher; the search is the limit when the ground-truth start ends lower.
The mean error of the ground-truth starts is what the energy would give with a perfect search near
the ground truth.

    PYTHONPATH=src python benchmarks/pearl_energy_check.py --seeds 3 \\
        --configs '[{}, {"smoothness": 2.0, "outlier_smoothness": 0.5}]' --out benchmarks/results/pearl_energy_check.json
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from fitmatch.algorithms.pearl import pearl
from fitmatch.datasets.image_pairs import ADELAIDE_F_SCENES, adelaide_fundamental
from fitmatch.engines.graphcut import energy_parts
from fitmatch.evaluation.misclassification import misclassification
from fitmatch.models import get_model
from fitmatch.models.fundamental import eight_point, refine_fundamental


def ground_truth_models(src, dst, labels):
    return [refine_fundamental(eight_point(src[labels == k], dst[labels == k]), src[labels == k], dst[labels == k])
            for k in range(1, labels.max() + 1)]


def labelling_energy(src, dst, labels, models, cfg):
    """(data, smooth, label) of ``labels`` (-1 outlier, else an index into ``models``) under
    pearl's energy with the options ``cfg`` (the F defaults otherwise)."""
    M = get_model("fundamental")
    T = cfg.get("threshold", M.threshold)
    beta = cfg.get("label_cost", M.label_cost)
    lam = cfg.get("smoothness", M.smoothness)
    os_ = cfg.get("outlier_smoothness", 1.0)
    D = np.empty((len(src), len(models) + 1))
    D[:, :-1] = M.costs(models, src, dst, cap=10.0 * T)
    D[:, -1] = T
    h = np.r_[np.full(len(models), float(beta)), 0.0]
    edges = M.neighbourhood(src, dst)
    lab = np.where(labels < 0, len(models), labels)
    lw = None if os_ == 1.0 else np.r_[np.ones(len(models)), os_]
    return energy_parts(D, h, edges, np.full(len(edges), lam), lab, lw)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--configs", default="[{}]")
    ap.add_argument("--scenes", nargs="*", default=list(ADELAIDE_F_SCENES))
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    configs = json.loads(a.configs)
    rows = []
    for name in a.scenes:
        pair = adelaide_fundamental(name)
        src, dst, gt = pair.matches[:, :2], pair.matches[:, 2:], pair.labels
        Fs = ground_truth_models(src, dst, gt)
        for ci, cfg in enumerate(configs):
            e_gt = sum(labelling_energy(src, dst, gt - 1, Fs, cfg))
            s = pearl(src, dst, model="fundamental", initial_models=Fs, n_proposals=0, restarts=0, seed=0, **cfg)
            found = [pearl(src, dst, model="fundamental", seed=k, **cfg) for k in range(a.seeds)]
            row = dict(scene=name, config=ci, e_gt=e_gt, e_start=s.energy,
                       err_start=100 * misclassification(s.labels, gt),
                       e_found=[r.energy for r in found],
                       err_found=[100 * misclassification(r.labels, gt) for r in found])
            rows.append(row)
            print(f"{name:17s} cfg {ci}: gt {e_gt:8.1f} start {s.energy:8.1f} ({row['err_start']:5.1f} %)  found "
                  f"{np.mean(row['e_found']):8.1f} ({np.mean(row['err_found']):5.1f} %)", flush=True)
    print("\nconfig | mean err found | mean err gt start | pairs found <= start (energy-limited if worse) | configs")
    for ci, cfg in enumerate(configs):
        rs = [r for r in rows if r["config"] == ci]
        ef = np.mean([np.mean(r["err_found"]) for r in rs])
        es = np.mean([r["err_start"] for r in rs])
        lim = [r["scene"] for r in rs if min(r["e_found"]) <= r["e_start"] + 1e-9
               and np.mean(r["err_found"]) > r["err_start"] + 0.5]
        print(f"{ci} | {ef:.2f} | {es:.2f} | {len(lim)}: {' '.join(lim)} | {json.dumps(cfg)}")
    if a.out:
        Path(a.out).write_text(json.dumps(dict(configs=configs, seeds=a.seeds, rows=rows,
                                               load=os.getloadavg()), indent=1))


if __name__ == "__main__":
    main()
