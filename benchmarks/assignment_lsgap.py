"""LS-GAP / H-GAP: GAP instances (moves) evaluated per second with recycled solves, vs cold.

    PYTHONPATH=src python benchmarks/assignment_lsgap.py [--quick]

Instance: n features a side (SIFT-like density as in assignment_engine.py), 5 planted
homography-like models (random affine maps) on 5 vertical bands of the image, 30% outliers,
plus decoy models (small perturbations of a planted one) each proposing in a random band of
1/5 of the image; a model proposes, for every left feature in its band, those of the 20 right
points nearest to its prediction that are within T = 15 px and share the feature's descriptor
class (8 classes: the appearance test Q), with D = distance in px; beta = 50.  ``moves/s`` = GAP instances solved by ``ls_gap`` / wall time, capped by
``max_evaluations``; ``cold moves/s`` = the same subsets solved from scratch with ``gap``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from scipy.spatial import cKDTree

from fitmatch.algorithms.gap import _GapOracle, _Triplets
from fitmatch.assignment import gap, h_gap, ls_gap

K_NN = 20


def instance(n, n_models, rng):
    side = 1000.0 * np.sqrt(n / 5000.0)
    xl = rng.uniform(0, side, (n, 2))
    truth = []
    for _ in range(5):
        A = np.eye(2) + rng.normal(0, 0.05, (2, 2))
        truth.append((A, rng.normal(0, 10, 2)))
    region = np.minimum((xl[:, 0] / side * 5).astype(int), 4)
    xr = np.empty_like(xl)
    for h, (A, b) in enumerate(truth):
        sel = region == h
        xr[sel] = xl[sel] @ A.T + b + rng.normal(0, 2.0, (int(sel.sum()), 2))
    out = rng.random(n) < 0.3
    xr[out] = rng.uniform(0, side, (int(out.sum()), 2))
    # appearance: 8 descriptor classes, partners share theirs; Q(p, q) = inf across classes
    cls_l = rng.integers(0, 8, n)
    cls_r = cls_l.copy()
    cls_r[out] = rng.integers(0, 8, int(out.sum()))
    tree = cKDTree(xr)
    models = list(truth)
    while len(models) < n_models:
        A, b = truth[rng.integers(5)]
        models.append((A + rng.normal(0, 0.01, (2, 2)), b + rng.normal(0, 5, 2)))
    li, ri, hi, c = [], [], [], []
    for h, (A, b) in enumerate(models):
        if h < 5:
            rows = np.flatnonzero(region == h)
        else:                         # decoy: proposes in a random window of 1/5 of the image
            x0 = rng.uniform(0, 0.8 * side)
            rows = np.flatnonzero((xl[:, 0] >= x0) & (xl[:, 0] < x0 + side / 5))
        pred = xl[rows] @ A.T + b
        d, j = tree.query(pred, K_NN)
        keep = (d < 15.0) & (cls_r[j] == cls_l[rows][:, None])
        li.append(np.repeat(rows, K_NN)[keep.ravel()])
        ri.append(j.ravel()[keep.ravel()])
        hi.append(np.full(int(keep.sum()), h))
        c.append(d.ravel()[keep.ravel()])
    return (np.concatenate(li), np.concatenate(ri), np.concatenate(hi), np.concatenate(c), 15.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n = 1000, fewer evaluations")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                  "assignment_lsgap.json"))
    args = ap.parse_args(argv)
    rng = np.random.default_rng(1)
    n = 1000 if args.quick else 5000
    cap = 300 if args.quick else 1000
    beta = 50.0
    rows = []
    gap(2, 2, [0], [1], [0], [0.1], 1.0)  # compile / load cache
    for K in (50, 500):
        li, ri, hi, c, T = instance(n, K, rng)
        t0 = time.perf_counter()
        r = ls_gap(n, n, li, ri, hi, c, T, beta, n_models=K, max_evaluations=cap)
        t_ls = time.perf_counter() - t0
        # recycled oracle vs cold solves on the same random walk of label subsets
        trip = _Triplets(n, n, li, ri, hi, c, T, K)
        masks = [rng.random(K) < 5.0 / K for _ in range(30)]
        oracle = _GapOracle(trip, beta, masks[0])
        oracle.energy(masks[0])
        t0 = time.perf_counter()
        rec = [oracle.energy(m)[1] for m in masks[1:]]
        t_rec = (time.perf_counter() - t0) / (len(masks) - 1)
        t0 = time.perf_counter()
        cold = [gap(n, n, li, ri, hi, c, T, n_models=K, models=np.flatnonzero(m)).matching_cost
                for m in masks[1:]]
        t_cold = (time.perf_counter() - t0) / (len(masks) - 1)
        assert np.allclose(rec, cold, atol=1e-6)
        t0 = time.perf_counter()
        rh = h_gap(n, n, li, ri, hi, c, T, beta, n_models=K, max_evaluations=cap)
        t_h = time.perf_counter() - t0
        row = dict(n=n, models=K, triplets=int(li.size), ls_evaluations=r.n_evaluations,
                   ls_seconds=t_ls, ls_moves_per_s=r.n_evaluations / t_ls,
                   ls_accepted=len(r.history), ls_energy=r.energy, ls_models=r.labels.tolist(),
                   h_evaluations=rh.n_evaluations, h_moves_per_s=rh.n_evaluations / t_h,
                   h_energy=rh.energy, random_walk_recycled_per_s=1 / t_rec,
                   random_walk_cold_per_s=1 / t_cold, recycle_speedup=t_cold / t_rec,
                   capped=r.n_evaluations >= cap)
        rows.append(row)
    hdr = (f"{'n':>5} {'models':>6} {'triplets':>9} {'LS evals':>8} {'LS moves/s':>10} {'accepted':>8} "
           f"{'LS energy':>10} {'H moves/s':>9} {'H energy':>10} {'walk rec/s':>10} {'walk cold/s':>11} {'x':>5}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['n']:5d} {r['models']:6d} {r['triplets']:9d} {r['ls_evaluations']:8d} "
              f"{r['ls_moves_per_s']:10.0f} {r['ls_accepted']:8d} {r['ls_energy']:10.1f} "
              f"{r['h_moves_per_s']:9.0f} {r['h_energy']:10.1f} {r['random_walk_recycled_per_s']:10.0f} "
              f"{r['random_walk_cold_per_s']:11.0f} {r['recycle_speedup']:5.1f}")
    print(f"(LS/H capped at {cap} GAP evaluations; 'walk': 30 random label subsets of ~5 models, "
          f"recycled oracle vs cold gap())")
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(dict(quick=args.quick, rows=rows), fh, indent=1)


if __name__ == "__main__":
    main()
