"""Accuracy of EFM's final homography on the CMP hand-checked points: why it trails USAC_MAGSAC.

Per CMP pair (feature cap 8000, SIFT contrast 0.04, T = 2, ``--seeds`` seeded default ``efm`` runs,
results cached in ``--cache``), the model EFM returns with most matches ("main") and re-fits of it,
all scored by the transfer error ``||H a - b||`` (px) on the pair's hand-checked points:

* ``efm``: as returned;
* ``lsq``: LM on the *squared* symmetric transfer error of EFM's own matches of that model
  (``refit_homography``; EFM's refits minimise the summed, unsquared STE);
* ``rm<k>``: the one-model re-matching of :func:`single_model_refine` from EFM's model at outlier
  cost ``k·T`` (alternating optimal one-to-one assignment over all features and summed-STE refits),
  and ``rm<k>+lsq``: the squared-error refit on those matches;
* ``magsac_efm``: USAC_MAGSAC (2 px) on EFM's matches of that model;
* baselines: USAC_MAGSAC on the SBR 0.8 matches of the same features (``--magsac-thresholds``).

Printed per pair: mean error of each; then the median over pairs and the leave-pairs-out choice
(for each pair, the variant with the lowest median over the *other* pairs, scored on it).

    PYTHONPATH=src python benchmarks/efm_accuracy.py [--pairs ...] [--seeds 1] [--quick]

Writes benchmarks/results/efm_accuracy.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

PAIRS = ["Boston", "BostonLib", "BruggeSquare", "BruggeTower", "LePoint1", "LePoint3", "boat", "graf"]


def features(name, cap):
    from fitmatch.datasets.image_pairs import cmp_homogr
    from fitmatch.features import detect

    p = cmp_homogr(name)
    return p, detect(p.image_a, cap), detect(p.image_b, cap)


def run_efm(name, cap, seed, cache: Path, kwargs):
    """EFM's result (models, matches, labels, seconds), cached as npz per (pair, seed, kwargs)."""
    from fitmatch.algorithms.efm import efm

    key = "_".join([name, str(cap), str(seed)] + [f"{k}={v}" for k, v in sorted(kwargs.items())])
    f = cache / f"{key}.npz"
    if f.exists():
        z = np.load(f, allow_pickle=False)
        return {"models": list(z["models"]), "matches": z["matches"], "labels": z["labels"],
                "seconds": float(z["seconds"])}
    p, f1, f2 = features(name, cap)
    t = time.perf_counter()
    res = efm(f1, f2, seed=seed, **kwargs)
    sec = time.perf_counter() - t
    models = np.array(res.models).reshape(-1, 3, 3)
    cache.mkdir(parents=True, exist_ok=True)
    np.savez(f, models=models, matches=res.matches, labels=res.labels, seconds=sec)
    return {"models": list(models), "matches": res.matches, "labels": res.labels, "seconds": sec}


def variants(f1, f2, H, matches, T):
    """Re-fits of EFM's model ``H`` from its matches (see the module docstring)."""
    import cv2

    from fitmatch.algorithms.efm_candidates import single_model_refine
    from fitmatch.problems.multi_homography import refit_homography

    d1 = np.asarray(f1.descriptors, np.float64)
    d2 = np.asarray(f2.descriptors, np.float64)
    src, dst = f1.xy[matches[:, 0]], f2.xy[matches[:, 1]]
    out = {"efm": (H, len(matches)), "lsq": (refit_homography(H, src, dst, max_nfev=200), len(matches))}
    for k in (1.0, 1.5, 2.0, 3.0):
        r = single_model_refine(H, f1.xy, f2.xy, d1, d2, k * T)
        if r is None:
            continue
        _, Hk, li, ri = r
        out[f"rm{k:g}"] = (np.asarray(Hk) / Hk[2, 2], len(li))
        out[f"rm{k:g}+lsq"] = (refit_homography(Hk, f1.xy[li], f2.xy[ri], max_nfev=200), len(li))
    if len(src) >= 4:
        cv2.setRNGSeed(0)
        Hm, mask = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, 2.0)
        if Hm is not None:
            out["magsac_efm"] = (Hm, int(mask.sum()))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", nargs="*", default=PAIRS)
    ap.add_argument("--cap", type=int, default=8000)
    ap.add_argument("--threshold", type=float, default=2.0)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--magsac-thresholds", type=float, nargs="*", default=[1.0, 2.0, 3.0])
    ap.add_argument("--cache", default="/tmp/efm_accuracy_cache")
    ap.add_argument("--quick", action="store_true", help="pairs BostonLib and graf only")
    ap.add_argument("--out", default="benchmarks/results/efm_accuracy.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.pairs = ["BostonLib", "graf"]
    import cv2

    from fitmatch.features import match_ratio
    from fitmatch.geometry.homography import apply_homography

    T = args.threshold
    rows = []
    for name in args.pairs:
        p, f1, f2 = features(name, args.cap)
        a, b = p.gt_points[:, :2], p.gt_points[:, 2:]

        def err(H):
            with np.errstate(all="ignore"):
                e = np.linalg.norm(apply_homography(np.asarray(H, float), a) - b, axis=1)
            return float(np.mean(np.where(np.isfinite(e), e, 1e6)))

        m = match_ratio(f1, f2, 0.8)
        base = {}
        for thr in args.magsac_thresholds:
            cv2.setRNGSeed(0)
            Hm, mask = cv2.findHomography(f1.xy[m[:, 0]], f2.xy[m[:, 1]], cv2.USAC_MAGSAC, thr) if len(m) >= 4 \
                else (None, None)
            base[f"magsac{thr:g}"] = (err(Hm), int(mask.sum())) if Hm is not None else (float("inf"), 0)
        for seed in range(args.seeds):
            r = run_efm(name, args.cap, seed, Path(args.cache), {"threshold": T})
            row = {"pair": name, "seed": seed, "n_features": [len(f1), len(f2)], "efm_seconds": r["seconds"],
                   "n_models": len(r["models"]), "baselines": {k: {"error": v[0], "inliers": v[1]} for k, v in base.items()},
                   "variants": {}}
            if r["models"]:
                lab = r["labels"]
                main_h = int(np.argmax(np.bincount(lab)))
                H = r["models"][main_h]
                for k, (Hv, n) in variants(f1, f2, H, r["matches"][lab == main_h], T).items():
                    row["variants"][k] = {"error": err(Hv), "matches": n}
                row["best_model_error"] = min(err(G) for G in r["models"])
            rows.append(row)
            v = row["variants"]
            print(f"{name:12s} s{seed} models {row['n_models']} " +
                  " ".join(f"{k} {x['error']:.2f}({x['matches']})" for k, x in v.items()) + " | " +
                  " ".join(f"{k} {x['error']:.2f}({x['inliers']})" for k, x in row["baselines"].items()), flush=True)
    # median over pairs (rows with an EFM model), and leave-one-pair-out choice of variant
    with_model = [r for r in rows if r["variants"]]
    names = sorted({k for r in with_model for k in r["variants"]})
    summary = {}
    for k in names + [f"magsac{t:g}" for t in args.magsac_thresholds]:
        vals = [r["variants"][k]["error"] if k in r["variants"] else r["baselines"][k]["error"] for r in with_model
                if k in r["variants"] or k in r["baselines"]]
        summary[k] = {"median": float(np.median(vals)), "mean": float(np.mean(vals)), "n": len(vals)}
    lpo = []
    for i, r in enumerate(with_model):
        others = [o for j, o in enumerate(with_model) if j != i]
        choice = min(names, key=lambda k: np.median([o["variants"][k]["error"] for o in others if k in o["variants"]]))
        lpo.append({"pair": r["pair"], "seed": r["seed"], "choice": choice, "error": r["variants"][choice]["error"]})
    print("median over pairs with an EFM model (mean error per pair, px):")
    for k, s in summary.items():
        print(f"  {k:12s} median {s['median']:.3f}  mean {s['mean']:.3f}  (n={s['n']})")
    if lpo:
        print(f"leave-one-pair-out choice: {[x['choice'] for x in lpo]} -> median {np.median([x['error'] for x in lpo]):.3f}")
    out = {"command": " ".join(sys.argv), "rows": rows, "summary": summary, "leave_one_pair_out": lpo}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
