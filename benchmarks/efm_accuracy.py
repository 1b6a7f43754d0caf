"""Accuracy of EFM's final homography on the CMP hand-checked points, against single-model peers.

Per CMP pair (feature cap 8000, SIFT contrast 0.04, T = 2, ``--seeds`` seeded default ``efm`` runs,
results cached in ``--cache``), every model EFM returns and its final refits
(:func:`fitmatch.algorithms.efm.final_refit.final_homography` from the one-model matching of all
features at radius ``k·T``), all scored by the mean transfer error ``||H a - b||`` (px) on the pair's
hand-checked points:

* ``efm``: as returned; ``ml``: Gold Standard (Sampson) fit on EFM's own matches of the model;
* ``lsq<k>``: ``final_fit="lsq"`` (re-matching alternated with summed-STE refits, then a
  squared-STE least-squares refit: what ``final_refit=k`` did alone);
* ``ml<k>``: ``final_fit="ml"`` (Gold Standard fit, re-matched until the matching repeats);
* ``mltrim<k>``: ``final_fit="ml-trim"`` (the same, matches beyond 3.03 robust sigmas dropped);
* ``sigma<k>``: ``final_fit="sigma"`` (MAGSAC++ sigma-consensus weights);
* single-model peers on the SBR 0.8 matches of the same features, at 1 / 2 / 3 px: OpenCV
  USAC_MAGSAC, PoseLib, pycolmap, and fitmatch.find_homography (2 px).

"main" is the returned model with most matches; "best" the returned model closest to the
hand-checked points (is the hand-checked plane among the returned models?); "points" the model
``EFMResult.model_index_for`` picks from the image-1 positions of the hand-checked points (what a
user who points at the plane of interest gets). The default call's
``res.main_model`` is the ``ml2`` variant of the main model (``final_refit=2, final_fit="ml"``;
checked against ``res.refined_models`` whenever the run is not from an older cache). Per model,
also its support at 2T (matches of the refit's one-model matching) and the area of the convex
hull of its matched left points, for the choice of the main model.

Printed: per pair the main model's error under each variant and each peer; then over the pairs
where EFM returns a model, the median of each; and the leave-one-pair-out choice of the final fit
(for each pair, the variant with the lowest median over the *other* pairs, scored on it; a
pair's seeds leave together), and the same choice among the peer settings.

    PYTHONPATH=src python benchmarks/efm_accuracy.py [--pairs ...] [--seeds 1] [--quick]

Writes benchmarks/results/efm_accuracy.json.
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

from robust_homography import m_cv2, m_find, m_poselib, m_pycolmap  # noqa: E402

PAIRS = ["Boston", "BostonLib", "BruggeSquare", "BruggeTower", "LePoint1", "LePoint3", "boat", "graf"]
RADII = (1.5, 2.0, 3.0, 4.0)
FITS = (("lsq", "lsq"), ("ml", "ml"), ("mltrim", "ml-trim"), ("sigma", "sigma"))
PEER_THRESHOLDS = (1.0, 2.0, 3.0)
#: The default call's refit, ``efm(..., final_refit=2, final_fit="ml")`` (``res.main_model``).
DOCUMENTED = "ml2"


def features(name, cap):
    from fitmatch.datasets.image_pairs import cmp_homogr
    from fitmatch.features import detect

    p = cmp_homogr(name)
    return p, detect(p.image_a, cap), detect(p.image_b, cap)


def source_digest() -> str:
    """A short hash of the fitmatch sources in use, so that cached runs of other code are not reused."""
    import hashlib

    import fitmatch

    h = hashlib.sha1()
    root = Path(fitmatch.__file__).parent
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def run_efm(name, cap, seed, cache: Path, kwargs, f1, f2):
    """EFM's result (models, matches, labels, seconds), cached as npz per (sources, pair, seed, kwargs)."""
    from fitmatch.algorithms.efm import efm

    key = "_".join([source_digest(), name, str(cap), str(seed)] + [f"{k}={v}" for k, v in sorted(kwargs.items())])
    f = cache / f"{key}.npz"
    if f.exists():
        z = np.load(f, allow_pickle=False)
        return {"models": list(z["models"]), "matches": z["matches"], "labels": z["labels"],
                "seconds": float(z["seconds"]),
                "refined_models": list(z["refined_models"]) if "refined_models" in z.files else None}
    t = time.perf_counter()
    res = efm(f1, f2, seed=seed, **kwargs)
    sec = time.perf_counter() - t
    models = np.array(res.models).reshape(-1, 3, 3)
    refined = np.array(res.refined_models).reshape(-1, 3, 3)
    cache.mkdir(parents=True, exist_ok=True)
    np.savez(f, models=models, refined_models=refined, matches=res.matches, labels=res.labels, seconds=sec)
    return {"models": list(models), "matches": res.matches, "labels": res.labels, "seconds": sec,
            "refined_models": list(refined)}


def hull_area(xy):
    """Area (px^2) of the convex hull of points ``xy`` (0 for fewer than 3)."""
    if len(xy) < 3:
        return 0.0
    from scipy.spatial import ConvexHull

    return float(ConvexHull(xy).volume)


def variants(P, H, matches):
    """Final refits of EFM's model ``H`` (see the module docstring): name -> (H, seconds)."""
    from fitmatch.algorithms.efm.final_refit import final_homography
    from fitmatch.geometry.homography_ml import refine_homography

    out = {"efm": (np.asarray(H, float), 0.0)}
    t = time.perf_counter()
    out["ml"] = (refine_homography(P.xy1[matches[:, 0]], P.xy2[matches[:, 1]], H, cost="sampson")
                 if len(matches) >= 4 else H, time.perf_counter() - t)
    for k in RADII:
        for short, fit in FITS:
            t = time.perf_counter()
            G = final_homography(P, H, k * P.T, fit)
            out[f"{short}{k:g}"] = (G, time.perf_counter() - t)
    return out


def peers(src, dst):
    """Single-model peers on the SBR matches: name -> (H or None, inliers, seconds)."""
    import cv2

    meths = {}
    for thr in PEER_THRESHOLDS:
        meths[f"USAC_MAGSAC{thr:g}"] = m_cv2("USAC_MAGSAC", thr)
        meths[f"PoseLib{thr:g}"] = m_poselib(thr)
        meths[f"pycolmap{thr:g}"] = m_pycolmap(thr)
    meths["find_homography2"] = m_find(2.0)
    out = {}
    for name, run in meths.items():
        cv2.setRNGSeed(0)
        t = time.perf_counter()
        try:
            H, mask, _ = run(src, dst) if len(src) >= 4 else (None, np.zeros(0, bool), {})
        except Exception as exc:  # a peer that raises has no model on this pair
            print(f"  {name}: {type(exc).__name__}: {exc}", flush=True)
            H, mask = None, np.zeros(0, bool)
        out[name] = (H, int(np.sum(mask)), time.perf_counter() - t)
    return out


#: Rules for the main model among EFM's returned models: name -> score of one model's statistics
#: (higher wins; ties: the first model). "matches" is ``res.main_model``'s rule.
MAIN_RULES = {
    "matches": lambda x: x["matches"],
    "support_1T": lambda x: x["support_1T"],
    "support_2T": lambda x: x["support_2T"],
    "within_1T_of_2T": lambda x: x["within_1T_of_2T"],
    "hull_area": lambda x: x["hull_area"],
    "hull_area_2T": lambda x: x["hull_area_2T"],
    "low_median_ste_2T": lambda x: -x["median_ste_2T"],
    "share_1T_of_2T": lambda x: x["within_1T_of_2T"] / max(x["support_2T"], 1),
}


def main_rule_rows(rows, variant=DOCUMENTED):
    """Per run with models: the error of the ``variant`` refit of the model each rule of
    ``MAIN_RULES`` picks, as ``{"pair", "seed", "rules": {name: {"error", "index"}}}``."""
    out = []
    for r in rows:
        if not r["models"]:
            continue
        rules = {}
        for name, score in MAIN_RULES.items():
            i = max(range(len(r["models"])), key=lambda h: (score(r["models"][h]), -h))
            rules[name] = {"index": i, "error": r["models"][i]["variants"][variant]["error"]}
        out.append({"pair": r["pair"], "seed": r["seed"], "rules": rules})
    return out


def leave_one_out_rules(rule_rows):
    """For each pair, the rule with the lowest (median, mean) error over the runs of the other pairs
    (ties: the earlier rule of ``MAIN_RULES``), scored on that pair's runs."""
    names = list(MAIN_RULES)
    out = []
    for r in rule_rows:
        others = [o["rules"] for o in rule_rows if o["pair"] != r["pair"]]

        def key(k):
            e = [o[k]["error"] for o in others]
            return (float(np.median(e)), float(np.mean(e)), names.index(k))
        choice = min(names, key=key)
        out.append({"pair": r["pair"], "seed": r["seed"], "choice": choice, "error": r["rules"][choice]["error"]})
    return out


def leave_one_out(rows, names, field="main"):
    """For each pair, the name with the lowest median error over the rows of the other pairs (all
    their seeds), scored on that pair's rows: a pair's seeds leave together. ``field``: ``"main"``
    (EFM's variants) or ``"peers"`` (the peer settings)."""
    out = []
    for r in rows:
        others = [o for o in rows if o["pair"] != r["pair"]]
        choice = min(names, key=lambda k: (np.median([o[field][k]["error"] for o in others]), names.index(k)))
        out.append({"pair": r["pair"], "seed": r["seed"], "choice": choice, "error": r[field][choice]["error"]})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", nargs="*", default=PAIRS)
    ap.add_argument("--cap", type=int, default=8000)
    ap.add_argument("--threshold", type=float, default=2.0)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--cache", default="/tmp/efm_accuracy_cache")
    ap.add_argument("--quick", action="store_true", help="pairs BostonLib and graf only")
    ap.add_argument("--out", default="benchmarks/results/efm_accuracy.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.pairs = ["BostonLib", "graf"]

    from fitmatch.algorithms.efm.final_refit import model_matching
    from fitmatch.algorithms.efm.result import EFMResult
    from fitmatch.algorithms.efm.problem import Problem
    from fitmatch.features import match_ratio
    from fitmatch.geometry.homography import apply_homography, symmetric_transfer_error

    T = args.threshold
    load = [os.getloadavg()]
    rows = []
    for name in args.pairs:
        p, f1, f2 = features(name, args.cap)
        a, b = p.gt_points[:, :2], p.gt_points[:, 2:]

        def err(H):
            if H is None or not np.all(np.isfinite(H)):
                return float("inf")
            with np.errstate(all="ignore"):
                e = np.linalg.norm(apply_homography(np.asarray(H, float), a) - b, axis=1)
            return float(np.mean(np.where(np.isfinite(e), e, 1e6)))

        m = match_ratio(f1, f2, 0.8)
        base = {k: {"error": err(H), "inliers": n, "seconds": s}
                for k, (H, n, s) in peers(f1.xy[m[:, 0]].astype(np.float64), f2.xy[m[:, 1]].astype(np.float64)).items()}
        P = Problem(f1, f2, T, 0.0, 0.0, 0)
        for seed in range(args.seeds):
            r = run_efm(name, args.cap, seed, Path(args.cache), {"threshold": T}, f1, f2)
            row = {"pair": name, "seed": seed, "n_features": [len(f1), len(f2)], "n_sbr": len(m),
                   "efm_seconds": r["seconds"], "n_models": len(r["models"]), "peers": base, "models": [], "main": {}}
            if r["models"]:
                lab = r["labels"]
                counts = np.bincount(lab, minlength=len(r["models"]))
                for h, H in enumerate(r["models"]):
                    v = variants(P, H, r["matches"][lab == h])
                    if r["refined_models"] is not None:  # the default call's res.refined_models is the ml2 variant
                        assert np.array_equal(r["refined_models"][h], v[DOCUMENTED][0]), (name, seed, h)
                    G = v[DOCUMENTED][0]
                    wl, wr = model_matching(P, G, 2.0 * T)
                    ste = symmetric_transfer_error(G, P.xy1[wl], P.xy2[wr]) if len(wl) else np.zeros(0)
                    row["models"].append({"matches": int(counts[h]), "support_2T": int(len(wl)),
                                          "support_1T": int(len(model_matching(P, G, T)[0])),
                                          "within_1T_of_2T": int(np.sum(ste < T)),
                                          "median_ste_2T": float(np.median(ste)) if len(ste) else float("inf"),
                                          "hull_area": hull_area(f1.xy[r["matches"][lab == h][:, 0]]),
                                          "hull_area_2T": hull_area(f1.xy[wl]),
                                          "variants": {k: {"error": err(G), "seconds": s} for k, (G, s) in v.items()}})
                main_h = int(np.argmax(counts))
                row["main_index"] = main_h
                row["main"] = row["models"][main_h]["variants"]
                row["best_index"] = int(np.argmin([x["variants"]["efm"]["error"] for x in row["models"]]))
                row["best"] = row["models"][row["best_index"]]["variants"]
                # the model a user picks by pointing at the hand-checked points of image 1 (their
                # image-1 positions only): EFMResult.model_index_for
                res = EFMResult(models=r["models"], matches=r["matches"], labels=lab, energy=0.0, energy_trace=[],
                                variant="", initial_matches=np.zeros((0, 2), np.int64),
                                refined_models=r["refined_models"] or r["models"])
                row["points_index"] = res.model_index_for(a, f1)
                row["points"] = row["models"][row["points_index"]]["variants"]
            rows.append(row)
            v = row["main"]
            print(f"{name:12s} s{seed} models {row['n_models']} matches {[x['matches'] for x in row['models']]} "
                  f"support at 2T {[x['support_2T'] for x in row['models']]} "
                  f"hull kpx^2 {[round(x['hull_area'] / 1e3) for x in row['models']]} "
                  f"EFM {r['seconds']:.1f}s", flush=True)
            if v:
                print("   main: " + " ".join(f"{k} {x['error']:.2f}" for k, x in v.items()), flush=True)
                if row["points_index"] != main_h:
                    print(f"   model at the hand-checked points of image 1 (#{row['points_index']}, model_index_for): "
                          + " ".join(f"{k} {x['error']:.2f}" for k, x in row["points"].items()), flush=True)
                if row["best_index"] != main_h:
                    print(f"   best returned model (#{row['best_index']}): " +
                          " ".join(f"{k} {x['error']:.2f}" for k, x in row["best"].items()), flush=True)
            print("   peers: " + " ".join(f"{k} {x['error']:.2f}({x['inliers']})" for k, x in base.items()), flush=True)
    load.append(os.getloadavg())

    with_model = [r for r in rows if r["main"]]
    names = list(with_model[0]["main"]) if with_model else []
    peer_names = list(rows[0]["peers"]) if rows else []
    summary = {}
    for k in names:
        summary[k] = {"median": float(np.median([r["main"][k]["error"] for r in with_model])),
                      "median_best_model": float(np.median([r["best"][k]["error"] for r in with_model])),
                      "seconds_per_model": float(np.mean([x["variants"][k]["seconds"] for r in with_model
                                                          for x in r["models"]]))}
    for k in peer_names:
        summary[k] = {"median": float(np.median([r["peers"][k]["error"] for r in with_model]))}
    best_peer = min(peer_names, key=lambda k: summary[k]["median"]) if with_model else None
    for r in with_model:  # the best peer per pair (an oracle over peers and thresholds)
        r["best_peer"] = min(peer_names, key=lambda k: r["peers"][k]["error"])
    lpo = leave_one_out(with_model, names)
    lpo_peers = leave_one_out(with_model, peer_names, "peers") if with_model else []
    # the default's decision alone: the energy's model or the default call's refit (res.main_model)
    lpo_onoff = leave_one_out(with_model, ["efm", DOCUMENTED]) if with_model else []
    fits_only = [k for k in names if k not in ("efm",)]
    rule_rows = main_rule_rows(with_model)
    lpo_rules = leave_one_out_rules(rule_rows) if rule_rows else []
    rule_summary = {k: {"median": float(np.median([x["rules"][k]["error"] for x in rule_rows])),
                        "mean": float(np.mean([x["rules"][k]["error"] for x in rule_rows]))}
                    for k in MAIN_RULES} if rule_rows else {}
    if rule_rows:
        print(f"main-model rules ({DOCUMENTED} refit of the model each rule picks): median / mean over the runs; "
              "per run the index picked")
        for k in MAIN_RULES:
            print(f"  {k:18s} {rule_summary[k]['median']:.3f} / {rule_summary[k]['mean']:.3f}   " +
                  " ".join(f"{x['pair']}s{x['seed']}:{x['rules'][k]['index']}({x['rules'][k]['error']:.2f})"
                           for x in rule_rows if len([m for m in with_model if m['pair'] == x['pair']][0]['models']) > 1))
        print("leave-one-pair-out rule: " + ", ".join(f"{x['pair']}s{x['seed']}:{x['choice']}" for x in lpo_rules) +
              f" -> median {np.median([x['error'] for x in lpo_rules]):.3f}, mean {np.mean([x['error'] for x in lpo_rules]):.3f}")
    if with_model:
        pts = [r["points"][DOCUMENTED]["error"] for r in with_model]
        summary["points_" + DOCUMENTED] = {"median": float(np.median(pts)), "mean": float(np.mean(pts))}
        print(f"model picked by model_index_for(hand-checked points of image 1), {DOCUMENTED}: median "
              f"{np.median(pts):.3f}, mean {np.mean(pts):.3f} (main model: median "
              f"{np.median([r['main'][DOCUMENTED]['error'] for r in with_model]):.3f}, mean "
              f"{np.mean([r['main'][DOCUMENTED]['error'] for r in with_model]):.3f}); per run "
              + " ".join(f"{r['pair']}s{r['seed']}:{r['points'][DOCUMENTED]['error']:.2f}" for r in with_model))
    print("over the pairs where EFM returns a model: median of the mean error per pair (px); main model | best model")
    for k in names:
        s = summary[k]
        print(f"  {k:18s} {s['median']:.3f} | {s['median_best_model']:.3f}   ({1e3 * s['seconds_per_model']:.0f} ms/model)")
    for k in peer_names:
        print(f"  {k:18s} {summary[k]['median']:.3f}")
    if with_model:
        print(f"best peer (lowest median, one setting): {best_peer} {summary[best_peer]['median']:.3f}")
        print("leave-one-pair-out choice: " + ", ".join(f"{x['pair']}:{x['choice']}" for x in lpo) +
              f" -> median {np.median([x['error'] for x in lpo]):.3f}")
        print(f"leave-one-pair-out choice between efm and {DOCUMENTED}: " +
              ", ".join(f"{x['pair']}:{x['choice']}" for x in lpo_onoff[::args.seeds]) +
              f" -> median {np.median([x['error'] for x in lpo_onoff]):.3f}")
        print("leave-one-pair-out choice among the peer settings: " +
              ", ".join(f"{x['pair']}:{x['choice']}" for x in lpo_peers) +
              f" -> median {np.median([x['error'] for x in lpo_peers]):.3f}")
        print(f"per pair: EFM as returned / {DOCUMENTED} (final_refit=2, final_fit='ml') / CV choice, main model "
              f"and best returned model | best peer setting {best_peer} | best peer per pair")
        for r, x in zip(with_model, lpo):
            bp = r["best_peer"]
            m, b = r["main"], r["best"]
            print(f"  {r['pair']:12s} s{r['seed']} main {m['efm']['error']:.2f} / {m[DOCUMENTED]['error']:.2f} / {x['error']:.2f}"
                  f"   best #{r['best_index']} {b['efm']['error']:.2f} / {b[DOCUMENTED]['error']:.2f} / "
                  f"{b[x['choice']]['error']:.2f}   | {r['peers'][best_peer]['error']:.2f} | {bp} {r['peers'][bp]['error']:.2f}")
        for k in ("efm", DOCUMENTED):
            n_set = sum(r["main"][k]["error"] <= r["peers"][best_peer]["error"] for r in with_model)
            n_any = sum(r["main"][k]["error"] <= r["peers"][r["best_peer"]]["error"] for r in with_model)
            print(f"  {k}: main model <= {best_peer} on {n_set}/{len(with_model)} runs, <= the best peer per pair "
                  f"on {n_any}/{len(with_model)}")
    out = {"command": " ".join(sys.argv), "loadavg": load, "threshold": T, "cap": args.cap, "rows": rows,
           "summary": summary, "best_peer": best_peer, "leave_one_pair_out": lpo,
           "leave_one_pair_out_median": float(np.median([x["error"] for x in lpo])) if lpo else None,
           "leave_one_pair_out_peers": lpo_peers,
           "leave_one_pair_out_refit_on_off": lpo_onoff,
           "leave_one_pair_out_refit_on_off_median": float(np.median([x["error"] for x in lpo_onoff])) if lpo_onoff else None,
           "leave_one_pair_out_peers_median": float(np.median([x["error"] for x in lpo_peers])) if lpo_peers else None,
           "fits": fits_only, "documented": DOCUMENTED,
           "main_rules": rule_summary, "main_rule_rows": rule_rows, "leave_one_pair_out_main_rule": lpo_rules,
           "leave_one_pair_out_main_rule_median": float(np.median([x["error"] for x in lpo_rules])) if lpo_rules else None,
           "leave_one_pair_out_main_rule_mean": float(np.mean([x["error"] for x in lpo_rules])) if lpo_rules else None}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
