"""Cost of the view stages of :func:`fitmatch.algorithms.efm.images.efm_images` against the same
stages without its reuse of work and without its tilt levels, measured in the same run on the
same inputs, with the error of what each returns.

Per pair (the shipped pairs that reach the view stages: CMP LePoint1, LePoint3, Oxford Graffiti
1->5, 1->6; SIFT 8000 strongest, T = 2, seed 0):

* "all at once": stage 2 simulates every view up to tilt 2 of both images at once, fits their
  ratio matches (sequential MAGSAC) and makes one full EFM call with the view proposals
  (``efm(..., proposals=vp)``: the ``restarts`` runs without proposals, which repeat the plain run,
  then the proposals' run); stage 3 (only when stage 2 returns no model) simulates every view up to
  tilt 4 again, fits, and polishes the strongest view model;
* ``efm_images`` (the default call): stage 2 simulates the tilt levels in turn (the image and
  tilt √2, then 2), each joined with the lower ones, and stops at the first level whose proposals
  give EFM a model; it makes only the proposals' run (``proposal_run_only``) against the plain
  run's energy; stage 3 simulates only the views above stage 2's.

Both run back to back (order alternating between pairs); the plain run is timed once for both.
Error: CMP, mean transfer error (px) on the hand-checked points; Graffiti, the median distance to
H1toNp's map over a 20 px grid (benchmarks/efm_table1.py). Seconds are wall time at the load
average recorded beside them.

    PYTHONPATH=src python benchmarks/efm_views_speed.py [--pairs LePoint1 LePoint3] [--graf 5 6]

Writes benchmarks/results/efm_views_speed.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from efm_table1 import grid_error  # noqa: E402


def all_at_once(g1, g2, f1, f2, plain, T, seed, max_tilt=2.0, fallback_tilt=4.0, view_features=4000):
    """Stages 2 and 3 without reuse and without tilt levels: (result, policy, seconds per stage)."""
    from fitmatch.algorithms.efm import efm
    from fitmatch.algorithms.efm.images import view_model_result
    from fitmatch.algorithms.view_proposals import detect_affine, fit_view_proposals

    sec = {}
    t = time.perf_counter()
    a1, a2 = detect_affine(g1, max_tilt, max_features=view_features), detect_affine(g2, max_tilt,
                                                                                 max_features=view_features)
    vp = fit_view_proposals(a1, a2, T, seed=seed)
    res = efm(f1, f2, threshold=T, seed=seed, proposals=vp) if vp.models else plain
    sec["views"] = time.perf_counter() - t
    if res.models:
        return res, "views", sec
    t = time.perf_counter()
    a1, a2 = detect_affine(g1, fallback_tilt, max_features=view_features), detect_affine(
        g2, fallback_tilt, max_features=view_features)
    vp = fit_view_proposals(a1, a2, T, seed=seed)
    policy = "none"
    if vp.models:
        res = view_model_result(res, f1, f2, vp.models[0])
        policy = "view model" if res.models else "none"
    sec["view_model"] = time.perf_counter() - t
    return res, policy, sec


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", nargs="*", default=["LePoint1", "LePoint3"])
    ap.add_argument("--graf", type=int, nargs="*", default=[5, 6])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/results/efm_views_speed.json")
    args = ap.parse_args(argv)

    from fitmatch.algorithms.efm import efm
    from fitmatch.algorithms.efm.images import efm_images
    from fitmatch.datasets.image_pairs import cmp_homogr, oxford_graf
    from fitmatch.features import detect, load_gray
    from fitmatch.geometry.homography import apply_homography

    T, seed = 2.0, args.seed
    rows = []
    names = [("cmp", p) for p in args.pairs] + [("graf", n) for n in args.graf]
    print(f"{'pair':10s} {'version':12s} {'stage':10s} {'main':>6} {'best':>6} {'tilt':>5}  views s  view model s  "
          "stages s  x plain  load", flush=True)
    for k, (kind, name) in enumerate(names):
        pair = cmp_homogr(name) if kind == "cmp" else oxford_graf(name)
        g1, g2 = load_gray(pair.image_a), load_gray(pair.image_b)
        f1, f2 = detect(g1, 8000), detect(g2, 8000)
        if kind == "cmp":
            a, b = pair.gt_points[:, :2], pair.gt_points[:, 2:]

            def err(H):
                return float(np.mean(np.linalg.norm(apply_homography(H, a) - b, axis=1)))
        else:
            def err(H):
                return grid_error([H], pair.H, f1.image_shape, f2.image_shape)
        load = [os.getloadavg()[0]]
        t = time.perf_counter()
        plain = efm(f1, f2, threshold=T, seed=seed)
        plain_s = time.perf_counter() - t
        row = {"pair": pair.name, "n_features": [len(f1), len(f2)], "plain_seconds": plain_s,
               "plain_models": len(plain.models), "versions": {}}

        def old():
            res, policy, sec = all_at_once(g1, g2, f1, f2, plain, T, seed)
            return res, policy, sec, 4.0 if "view_model" in sec else 2.0

        def new():
            r = efm_images(g1, g2, seed=seed)
            return r.result, r.policy, {s: r.timings[s] for s in ("views", "view_model") if s in r.timings}, r.view_tilt
        for tag, fn in [("all at once", old), ("efm_images", new)][:: 1 if k % 2 == 0 else -1]:
            res, policy, sec, tilt = fn()
            stages = sum(sec.values())
            v = {"policy": policy, "seconds": sec, "stages_seconds": stages, "times_plain": stages / plain_s,
                 "view_tilt": tilt, "n_models": len(res.models),
                 "main_error": err(res.main_model) if res.models else float("inf"),
                 "best_error": min(err(H) for H in res.refined_models) if res.models else float("inf")}
            row["versions"][tag] = v
            load.append(os.getloadavg()[0])
            print(f"{pair.name:10s} {tag:12s} {policy:10s} {v['main_error']:6.2f} {v['best_error']:6.2f} {tilt:5.2f}  "
                  f"{sec.get('views', 0):7.1f}  {sec.get('view_model', 0):12.1f}  {stages:8.1f}  {stages / plain_s:7.1f}  "
                  f"{load[-1]:.1f}", flush=True)
        row["loadavg"] = load
        old_s, new_s = row["versions"]["all at once"]["stages_seconds"], row["versions"]["efm_images"]["stages_seconds"]
        row["ratio"] = new_s / old_s
        print(f"{pair.name:10s} view stages: efm_images / all at once = {row['ratio']:.2f} "
              f"(plain run {plain_s:.1f} s)", flush=True)
        rows.append(row)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"command": " ".join(sys.argv), "rows": rows}, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
