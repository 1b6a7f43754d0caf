"""The default label cost β of :func:`fitmatch.efm`, measured on the shipped pairs.

Rules compared (T = the threshold, n = min(|F_l|, |F_r|)):
``n/50``: β = T·n/50 (the rule before); ``n/100``: β = T·n/100; ``25T``: β = 25·T (a model must
save ≈ 50 matches' worth of T/2, whatever the number of features); ``support``: the scene-dependent
rule of :mod:`fitmatch.algorithms.label_cost` (``max(10·T, 0.45·S_max)``, computed per seed, as
``efm(label_cost="support", seed=s)`` does); ``supportF`` (e.g. ``support0.3``, ``support0.2``): fraction F
instead of 0.45.

Pairs: Oxford Graffiti 1->2, 1->3, 1->4 (TPR / FP / GQ against the section-4 ground truth from
H1toNp, 41 restarts as in efm_table1), AdelaideRMF oldclassicswing (2 planes; TP against the
two-region ground truth of efm_table2, models found), CMP Boston, boat, BruggeTower (feature cap
8000; mean error of the main model on the hand-checked points, px).

    PYTHONPATH=src python benchmarks/efm_beta.py [--seeds 3] [--rules n/50 n/100 25T support] [--merton]
        [--graf-pairs 5 6] [--cmp Boston BostonLib boat graf BruggeTower BruggeSquare LePoint1 LePoint3]

(``--graf --cmp --no-adelaide --merton``: Merton College I only, the other Table-2 scene.)

Writes benchmarks/results/efm_beta.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from fitmatch.algorithms.efm import efm
from fitmatch.evaluation.ground_truth import ground_truth
from fitmatch.evaluation.roc import gq_per_model, roc_attributes
from fitmatch.features import detect


def beta_of(rule, T, f1, f2, seed=0):
    from fitmatch.algorithms.label_cost import label_cost_rule

    n = min(len(f1), len(f2))
    if rule.startswith("support"):
        return label_cost_rule(rule, f1, f2, T, seed=seed)
    if rule.startswith("n/"):
        return T * n / float(rule[2:])
    return {"25T": 25.0 * T}[rule]


def marginal_savings(res, f1, f2, T=2.0):
    """Per model of an EFM result: its marginal data saving (data cost of the GAP over the other
    models minus that over all of them: what dropping it costs before β) and its saving alone."""
    from fitmatch.algorithms import efm as efm_mod
    from fitmatch.algorithms.efm_candidates import all_model_candidates
    from fitmatch.assignment import gap

    n1, n2, K = len(f1), len(f2), len(res.models)
    if K == 0:
        return [], []
    pm = all_model_candidates(res.models, f1.xy, f2.xy, np.asarray(f1.descriptors, float),
                              np.asarray(f2.descriptors, float), T)
    li, ri, mi, c = efm_mod._triplets(pm)

    def data(sub):
        return gap(n1, n2, li, ri, mi, c, T, n_models=K, models=list(sub)).matching_cost if sub else T * max(n1, n2)

    full = data(range(K))
    return ([float(data([j for j in range(K) if j != k]) - full) for k in range(K)],
            [float(T * max(n1, n2) - data([k])) for k in range(K)])


def graf_cases(pairs, n_restarts=41):
    from fitmatch.datasets.image_pairs import oxford_graf

    for n in pairs:
        p = oxford_graf(n)
        f1, f2 = detect(p.image_a), detect(p.image_b)
        gt = ground_truth(f1, f2, [p.H], threshold=2.0, n_restarts=n_restarts, seed=0,
                          start_sigma=[1.0, 2.0, 4.0, 8.0])
        yield f"graf1-{n}", f1, f2, gt, None


def adelaide_case(scene="oldclassicswing"):
    from fitmatch.evaluation.multi_model import adelaide_scene

    # 7.5 px: the regions of the measurements in docs/log/efm.md (grown by matplotlib's radius 15,
    # a stroke width, before the scenes moved to fitmatch.evaluation.multi_model; see efm_table2.py)
    s = adelaide_scene(scene, margin=7.5)
    gt = s.ground_truth(threshold=2.0, n_restarts=5, seed=0)
    return scene, s.f1, s.f2, gt, None


def merton_case(pair=(1, 2)):
    """Merton College I with its two facades (exact plane-induced starts, efm_table2 --scene merton)."""
    from fitmatch.evaluation.multi_model import merton_scene

    s = merton_scene(tuple(pair), n_planes=2)
    gt = s.ground_truth(threshold=2.0, n_restarts=5, seed=0)
    return s.name, s.f1, s.f2, gt, None


def cmp_case(name, cap=8000):
    from fitmatch.datasets.image_pairs import cmp_homogr

    p = cmp_homogr(name)
    f1, f2 = detect(p.image_a, cap), detect(p.image_b, cap)
    return name, f1, f2, None, p.gt_points


def summarize(paths):
    """Table per (case, rule) from efm_beta JSON files: runs, β, models, TPR mean, FP mean, GQ
    median per GT model, or the CMP errors (main model / best model, px)."""
    rows = [r for p in paths for r in json.loads(Path(p).read_text())["rows"]]
    keys = list(dict.fromkeys((r["case"], r["rule"]) for r in rows))
    print("| case | rule | runs | β | models | TPR mean | FP mean | GQ median per GT model | error main / best px |")
    print("|---|---|---|---|---|---|---|---|---|")
    for case, rule in keys:
        rr = [r for r in rows if r["case"] == case and r["rule"] == rule]
        b = [r["beta"] for r in rr]
        beta = f"{min(b):.1f}" if max(b) - min(b) < 0.05 else f"{min(b):.1f}–{max(b):.1f}"
        models = "/".join(str(r["n_models"]) for r in rr)
        if "TPR" in rr[0]:
            gq = np.median(np.array([r["GQ"] for r in rr], float), axis=0)
            tpr = f"{np.mean([r['TPR'] for r in rr]):.4f}"
            fp = f"{np.mean([r['FP'] for r in rr]):.1f}"
            gqs = " / ".join(f"{g:.4f}" for g in gq)
            err = "–"
        else:
            tpr = fp = gqs = "–"
            err = "; ".join(f"{r['error_mean']:.2f} / {r.get('best_model_error_mean', float('inf')):.2f}" for r in rr)
        print(f"| {case} | {rule} | {len(rr)} | {beta} | {models} | {tpr} | {fp} | {gqs} | {err} |")


def main(argv=None):
    from fitmatch.geometry.homography import apply_homography

    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--rules", nargs="*", default=["n/50", "n/100", "25T"])
    ap.add_argument("--graf", type=int, nargs="*", default=[2, 3, 4])
    ap.add_argument("--cmp", nargs="*", default=["Boston", "boat", "BruggeTower"])
    ap.add_argument("--graf-pairs", type=int, nargs="*", default=[],
                    help="extra Graffiti pairs (5 6) with an 11-restart ground truth (as efm_table1_56)")
    ap.add_argument("--cmp-seeds", type=int, default=1)
    ap.add_argument("--marginals", action="store_true",
                    help="record each model's marginal / alone data saving and S_max (label_cost.strongest_savings)")
    ap.add_argument("--restarts", type=int, default=None, help="efm(restarts=N); default: efm's default (3)")
    ap.add_argument("--no-adelaide", action="store_true", help="leave out oldclassicswing")
    ap.add_argument("--merton", action="store_true", help="add Merton College I 001->002 (two facades)")
    ap.add_argument("--out", default="benchmarks/results/efm_beta.json")
    ap.add_argument("--summary", nargs="*", default=None, help="only print the table of these JSON files")
    args = ap.parse_args(argv)
    if args.summary is not None:
        summarize(args.summary)
        return
    out = {"command": " ".join(sys.argv), "rows": []}
    cases = list(graf_cases(args.graf)) + list(graf_cases(args.graf_pairs, n_restarts=11)) + ([] if args.no_adelaide else [adelaide_case()]) + \
        ([merton_case()] if args.merton else []) + [cmp_case(c) for c in args.cmp]
    for name, f1, f2, gt, pts in cases:
        for rule in args.rules:
            for s in range(args.cmp_seeds if pts is not None else args.seeds):
                t = time.perf_counter()
                beta = beta_of(rule, 2.0, f1, f2, seed=s)
                t_beta = time.perf_counter() - t
                res = efm(f1, f2, threshold=2.0, label_cost=beta, seed=s, restarts=args.restarts)
                row = {"case": name, "rule": rule, "beta": beta, "seed": s, "seconds": time.perf_counter() - t,
                       "seconds_beta": t_beta,
                       "n_models": len(res.models), "n_matches": len(res.matches), "energy": res.energy,
                       "n_features": [len(f1), len(f2)]}
                if args.marginals:
                    from fitmatch.algorithms.label_cost import strongest_savings

                    row["counts"] = np.bincount(res.labels, minlength=len(res.models)).tolist()
                    row["marginal_saving"], row["alone_saving"] = marginal_savings(res, f1, f2)
                    row["S_max"] = float(strongest_savings(f1, f2, 2.0, seed=0)[0])
                if gt is not None:
                    roc = roc_attributes(res.matches, gt.matches, len(f1), len(f2))
                    g = gq_per_model(res.models, gt.models, f1.xy, f2.xy, gt.matches, gt.labels)
                    row.update(P=roc.P, TP=roc.TP, FP=roc.FP, TPR=roc.TPR, GQ=[float(x) for x in g])
                else:
                    if res.models:
                        main_h = int(np.argmax(np.bincount(res.labels)))
                        e = np.linalg.norm(apply_homography(res.models[main_h], pts[:, :2]) - pts[:, 2:], axis=1)
                        row["error_mean"] = float(e.mean())
                        row["model_errors"] = [float(np.linalg.norm(apply_homography(H, pts[:, :2]) - pts[:, 2:],
                                                                    axis=1).mean()) for H in res.models]
                        row["best_model_error_mean"] = min(float(np.linalg.norm(apply_homography(H, pts[:, :2]) - pts[:, 2:],
                                                                                axis=1).mean()) for H in res.models)
                    else:
                        row["error_mean"] = float("inf")
                out["rows"].append(row)
                print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()
                               if k != "n_features"), flush=True)
                Path(args.out).parent.mkdir(parents=True, exist_ok=True)
                Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
