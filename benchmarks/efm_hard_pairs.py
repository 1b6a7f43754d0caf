"""The automatic policy of :func:`fitmatch.algorithms.efm.images.efm_images` on every shipped CMP
pair and Oxford Graffiti 1->5, 1->6: which stage answers, how far its models are from the
reference, and what each stage costs.

Error: CMP, mean transfer error ``||H a - b||`` (px) on the hand-checked points of
``res.main_model`` (the refined model with most matches, "main") and of the closest of
``res.refined_models`` ("best"), and of the energy's models (``res.models``: "main_energy", "best_energy"); Graffiti, the median distance
(px) between the model's map and H1toNp over a 20 px grid of image 1 (``grid_error`` of
benchmarks/efm_table1.py). Goal: best <= 3 px on every pair.

    PYTHONPATH=src python benchmarks/efm_hard_pairs.py [--pairs ...] [--graf 5 6] [--seed 0] [--quick]

Writes benchmarks/results/efm_hard_pairs.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from efm_table1 import grid_error  # noqa: E402

from fitmatch.algorithms.efm.images import efm_images  # noqa: E402
from fitmatch.datasets.image_pairs import CMP_PAIRS, cmp_homogr, oxford_graf  # noqa: E402
from fitmatch.geometry.homography import apply_homography  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", nargs="*", default=list(CMP_PAIRS))
    ap.add_argument("--graf", type=int, nargs="*", default=[5, 6])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="LePoint1, LePoint3 only")
    ap.add_argument("--out", default="benchmarks/results/efm_hard_pairs.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.pairs, args.graf = ["LePoint1", "LePoint3"], []
    rows = []
    names = [("cmp", p) for p in args.pairs] + [("graf", n) for n in args.graf]
    print(f"{'pair':14s} {'policy':11s} {'main':>7} {'best':>7} {'main_e':>7} {'best_e':>7} {'#m':>5} {'models':>6}  "
          "seconds per stage", flush=True)
    for kind, name in names:
        pair = cmp_homogr(name) if kind == "cmp" else oxford_graf(name)
        load = os.getloadavg()[0]
        r = efm_images(pair.image_a, pair.image_b, seed=args.seed)
        res = r.result
        if kind == "cmp":
            a, b = pair.gt_points[:, :2], pair.gt_points[:, 2:]

            def err(H):
                with np.errstate(all="ignore"):
                    return float(np.mean(np.linalg.norm(apply_homography(H, a) - b, axis=1)))
        else:
            def err(H):
                return grid_error([H], pair.H, r.f1.image_shape, r.f2.image_shape)
        main_err = best_err = main_e = best_e = float("inf")
        if res.models:
            main_err = err(res.main_model)
            best_err = min(err(H) for H in res.refined_models)
            main_e = err(res.models[int(np.argmax(np.bincount(res.labels)))])
            best_e = min(err(H) for H in res.models)
        row = {"pair": pair.name, "policy": r.policy, "main_error": main_err, "best_error": best_err,
               "main_energy_error": main_e, "best_energy_error": best_e,
               "n_matches": len(res.matches), "n_models": len(res.models), "seconds": r.timings,
               "n_features": [len(r.f1), len(r.f2)], "loadavg": load, "view_tilt": r.view_tilt,
               "view_inliers": None if r.view_proposals is None else r.view_proposals.inliers}
        rows.append(row)
        print(f"{pair.name:14s} {r.policy:11s} {main_err:7.2f} {best_err:7.2f} {main_e:7.2f} {best_e:7.2f} {len(res.matches):5d} {len(res.models):6d}  "
              + " ".join(f"{k} {v:.1f}" for k, v in r.timings.items()) + f"  (load {load:.1f})", flush=True)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"command": " ".join(sys.argv), "rows": rows}, indent=1, default=float))
    ok = sum(r["best_error"] <= 3.0 for r in rows)
    print(f"best model within 3 px: {ok} / {len(rows)}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
