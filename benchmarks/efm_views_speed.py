"""Cost of the view stages of :func:`fitmatch.algorithms.efm.images.efm_images`, with and without
the reuse of work already done, measured in the same run on the same inputs.

Per pair (the shipped pairs that reach the view stages: CMP LePoint1, LePoint3, Oxford Graffiti
1->5, 1->6), after the plain run on the plain SIFT features (8000 strongest, T = 2, seed 0):

* stage 2 ("views"): SIFT on the simulated views up to tilt 2 of both images (shared by both
  versions, timed once), their ratio matching and sequential MAGSAC fit (``vp.timings``), then EFM
  with the view proposals, either as one full call (``efm(..., proposals=vp)``: the ``restarts``
  runs without proposals, which repeat the plain run, and the proposals' run) or as the proposals'
  run alone (``proposal_run_only=True``) compared with the plain run's energy (what ``efm_images``
  does);
* stage 3 ("view model", only when stage 2 returns no model): the views up to tilt 4, either all
  simulated again or only those above tilt 2 (``detect_affine(..., above_tilt=2)``) joined with
  stage 2's (``join_features``), then the fit and the polished view model.

The two versions of each step run back to back (order alternating between pairs) and their
outputs are compared for identity (energy, models, matches; view features). Seconds are wall time at
the load average recorded beside them.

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


def same_result(a, b) -> bool:
    return (a.energy == b.energy and np.array_equal(a.matches, b.matches) and np.array_equal(a.labels, b.labels)
            and len(a.models) == len(b.models) and all(np.array_equal(x, y) for x, y in zip(a.models, b.models))
            and all(np.array_equal(x, y) for x, y in zip(a.refined_models, b.refined_models)))


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", nargs="*", default=["LePoint1", "LePoint3"])
    ap.add_argument("--graf", type=int, nargs="*", default=[5, 6])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/results/efm_views_speed.json")
    args = ap.parse_args(argv)

    from fitmatch.algorithms.efm import efm
    from fitmatch.algorithms.efm.images import view_model_result
    from fitmatch.algorithms.view_proposals import detect_affine, fit_view_proposals, join_features
    from fitmatch.datasets.image_pairs import cmp_homogr, oxford_graf
    from fitmatch.features import detect, load_gray

    T, seed, view_features = 2.0, args.seed, 4000
    rows = []
    names = [("cmp", p) for p in args.pairs] + [("graf", n) for n in args.graf]
    for k, (kind, name) in enumerate(names):
        pair = cmp_homogr(name) if kind == "cmp" else oxford_graf(name)
        g1, g2 = load_gray(pair.image_a), load_gray(pair.image_b)
        f1, f2 = detect(g1, 8000), detect(g2, 8000)
        row = {"pair": pair.name, "n_features": [len(f1), len(f2)], "loadavg": [os.getloadavg()[0]], "seconds": {}}
        sec = row["seconds"]
        plain, sec["plain"] = timed(lambda: efm(f1, f2, threshold=T, seed=seed))
        row["plain_models"] = len(plain.models)
        (a1, a2), sec["views_detect"] = timed(lambda: (detect_affine(g1, 2.0, max_features=view_features),
                                                       detect_affine(g2, 2.0, max_features=view_features)))
        vp, sec["views_match_fit"] = timed(lambda: fit_view_proposals(a1, a2, T, seed=seed))
        row["view_features"] = [len(a1), len(a2)]
        row["view_matches"], row["view_inliers"] = vp.n_matches, vp.inliers
        sec["views_match"], sec["views_fit"] = vp.timings["match"], vp.timings["fit"]

        def full():
            return efm(f1, f2, threshold=T, seed=seed, proposals=vp)

        def reuse():
            only = efm(f1, f2, threshold=T, seed=seed, proposals=vp, proposal_run_only=True)
            return only if only.energy < plain.energy else plain
        order = [("full", full), ("reuse", reuse)][:: 1 if k % 2 == 0 else -1]
        out = {}
        for tag, fn in order:
            out[tag], sec[f"views_efm_{tag}"] = timed(fn)
        row["views_identical"] = same_result(out["full"], out["reuse"])
        res = out["reuse"]
        row["views_models"] = len(res.models)
        if vp.models and not res.models:  # stage 3
            def all_views():
                return (detect_affine(g1, 4.0, max_features=view_features),
                        detect_affine(g2, 4.0, max_features=view_features))

            def new_views():
                return (join_features(a1, detect_affine(g1, 4.0, max_features=view_features, above_tilt=2.0)),
                        join_features(a2, detect_affine(g2, 4.0, max_features=view_features, above_tilt=2.0)))
            order = [("full", all_views), ("reuse", new_views)][:: 1 if k % 2 == 0 else -1]
            wide = {}
            for tag, fn in order:
                wide[tag], sec[f"view_model_detect_{tag}"] = timed(fn)
            row["view_model_identical_features"] = all(
                np.array_equal(x.xy, y.xy) and np.array_equal(x.descriptors, y.descriptors)
                for x, y in zip(wide["full"], wide["reuse"]))
            vp4, sec["view_model_match_fit"] = timed(lambda: fit_view_proposals(*wide["reuse"], T, seed=seed))
            if vp4.models:
                _, sec["view_model_polish"] = timed(lambda: view_model_result(res, f1, f2, vp4.models[0]))
        row["loadavg"].append(os.getloadavg()[0])
        for tag in ("full", "reuse"):
            sec[f"stages_{tag}"] = (sec["views_detect"] + sec["views_match_fit"] + sec[f"views_efm_{tag}"]
                                    + sec.get(f"view_model_detect_{tag}", 0.0) + sec.get("view_model_match_fit", 0.0)
                                    + sec.get("view_model_polish", 0.0))
        rows.append(row)
        print(f"{pair.name:14s} plain {sec['plain']:.1f}s | views: detect {sec['views_detect']:.1f} match "
              f"{sec['views_match']:.1f} fit {sec['views_fit']:.1f} efm full {sec['views_efm_full']:.1f} / reuse "
              f"{sec['views_efm_reuse']:.1f} (identical {row['views_identical']})"
              + (f" | view model: detect all {sec['view_model_detect_full']:.1f} / above tilt 2 "
                 f"{sec['view_model_detect_reuse']:.1f} (identical {row['view_model_identical_features']}) match+fit "
                 f"{sec['view_model_match_fit']:.1f} polish {sec.get('view_model_polish', 0.0):.1f}"
                 if "view_model_detect_full" in sec else "")
              + f" | view stages {sec['stages_full']:.1f} -> {sec['stages_reuse']:.1f} s "
              f"({sec['stages_reuse'] / sec['stages_full']:.2f}x; {sec['stages_full'] / sec['plain']:.1f}x -> "
              f"{sec['stages_reuse'] / sec['plain']:.1f}x plain)  load {row['loadavg'][0]:.1f}-{row['loadavg'][1]:.1f}",
              flush=True)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"command": " ".join(sys.argv), "rows": rows}, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
