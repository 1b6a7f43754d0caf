"""Why EFM returns no model on CMP BruggeSquare / LePoint1 / LePoint3 (and Graffiti 1->5 / 1->6):
energy or search?

Per pair (feature cap 8000, T = 2, β of ``--rule``: default ``n/50`` = T·min(n)/50, EFM's default
before the ``support`` rule, the β this study is about; ``--rule support`` for the current default):

* reference homography: the CMP ``_model.txt`` model (``cmp_homogr(name).H``; Graffiti: ``H1toNp``),
  and the DLT of the hand-checked points (their mean error under both is printed);
* its section-4 polish (``ground_truth``, ``--gt-restarts`` restarts, σ = 1, 2, 4, 8 px): P matches,
  data saving ``T·max(n) - objective`` (= Σ (T - D) over its matches), E1 with that one model
  (``objective + β``) against E1 with no model (``T·max(n)``): the model pays β iff saving > β;
* chance level (:func:`fitmatch.algorithms.label_cost.chance_savings`): savings of wrong
  homographies (random appearance-gated minimal samples displaced by 40 px), raw and after 5 rounds
  of the section-4 alternation; max and 95 % quantile;
* search: SBR (0.8) matches and how many lie within T of the reference model; of ``--samples``
  PEARL-style minimal samples of the SBR matches (2 rounds of inlier DLT) how many map the GT left
  points to within T (median) of the reference model; the same for EFM's polished proposals
  (``polished_proposals``, as in efm1's first LS-GAP) and their savings;
* per seed one EFM1 run (``restarts=1``) with that β: E1, models, E1 - E1(GT model).

    PYTHONPATH=src python benchmarks/efm_cmp_diagnose.py [--pairs BruggeSquare LePoint1 LePoint3] [--graf 5 6]
        [--seeds 2] [--quick]

Writes benchmarks/results/efm_cmp_diagnose.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from fitmatch.algorithms import efm as efm_mod
from fitmatch.algorithms.efm import efm
from fitmatch.algorithms.label_cost import chance_savings, model_saving
from fitmatch.evaluation.ground_truth import ground_truth
from fitmatch.features import appearance_ok, detect, match_ratio
from fitmatch.geometry.homography import apply_homography, dlt_homography, symmetric_transfer_error


def load(name, cap):
    from fitmatch.datasets.image_pairs import cmp_homogr, oxford_graf

    if name.startswith("graf1-"):
        p = oxford_graf(int(name.split("-")[1]))
        pts = None
    else:
        p = cmp_homogr(name)
        pts = p.gt_points
    f1, f2 = detect(p.image_a, cap), detect(p.image_b, cap)
    return p, f1, f2, pts


def diagnose(name, cap, T, seeds, samples, gt_restarts, n_chance, rule="n/50"):
    from fitmatch.algorithms.label_cost import label_cost_rule
    from fitmatch.problems.multi_homography import inlier_dlt_refine, sample_homographies

    t0 = time.perf_counter()
    p, f1, f2, pts = load(name, cap)
    n1, n2 = len(f1), len(f2)
    beta = label_cost_rule(rule, f1, f2, T, seed=0)
    rec = {"pair": name, "rule": rule, "n_features": [n1, n2], "image_shapes": [list(f1.image_shape or ()), list(f2.image_shape or ())],
           "T": T, "beta": beta}
    H_ref = np.asarray(p.H, float)
    if pts is not None:
        H_dlt = dlt_homography(pts[:, :2], pts[:, 2:])
        rec["gt_point_error_ref"] = float(np.linalg.norm(apply_homography(H_ref, pts[:, :2]) - pts[:, 2:], axis=1).mean())
        rec["gt_point_error_dlt"] = float(np.linalg.norm(apply_homography(H_dlt, pts[:, :2]) - pts[:, 2:], axis=1).mean())
    gt = ground_truth(f1, f2, [H_ref], threshold=T, n_restarts=gt_restarts, seed=0, start_sigma=[1.0, 2.0, 4.0, 8.0])
    H_gt = gt.models[0]
    e_none = T * max(n1, n2)
    saving_gt = e_none - gt.objective[0]
    rec.update(P=len(gt.matches), gt_objective=gt.objective[0], E1_none=e_none, E1_gt_model=gt.objective[0] + beta,
               saving_gt=saving_gt, saving_ref_unpolished=model_saving(H_ref, f1, f2, T),
               mean_D_gt=float(np.mean(symmetric_transfer_error(H_gt, f1.xy[gt.matches[:, 0]], f2.xy[gt.matches[:, 1]])))
               if len(gt.matches) else float("nan"))
    if pts is not None:
        rec["gt_point_error_polished"] = float(np.linalg.norm(apply_homography(H_gt, pts[:, :2]) - pts[:, 2:], axis=1).mean())
    raw = chance_savings(f1, f2, T, n_samples=n_chance, seed=0)
    ref = chance_savings(f1, f2, T, n_samples=n_chance, refine=5, seed=0)
    rec["chance_raw"] = {"max": float(raw.max()), "q95": float(np.quantile(raw, 0.95)), "median": float(np.median(raw))}
    rec["chance_refined"] = {"max": float(ref.max()), "q95": float(np.quantile(ref, 0.95)), "median": float(np.median(ref))}
    # search: SBR matches, proposals near the reference model
    init = match_ratio(f1, f2, 0.8)
    init = init[appearance_ok(f1.descriptors[init[:, 0]], f2.descriptors[init[:, 1]])]
    src, dst = f1.xy[init[:, 0]], f2.xy[init[:, 1]]
    rec["n_sbr"] = len(init)
    rec["sbr_within_T"] = int(np.sum(symmetric_transfer_error(H_gt, src, dst) < T))
    rec["sbr_within_4T"] = int(np.sum(symmetric_transfer_error(H_gt, src, dst) < 4 * T))
    gl = f1.xy[gt.matches[:, 0]] if len(gt.matches) >= 4 else f1.xy

    def near(H):
        with np.errstate(all="ignore"):
            d = np.linalg.norm(apply_homography(H, gl) - apply_homography(H_gt, gl), axis=1)
        return float(np.median(np.where(np.isfinite(d), d, np.inf)))

    rng = np.random.default_rng(0)
    props = sample_homographies(src, dst, samples, rng, edges=efm_mod.delaunay_edges(src)) if len(src) >= 4 else []
    props = inlier_dlt_refine(props, src, dst, T, iterations=2) if props else []
    dist = np.array([near(H) for H in props]) if props else np.zeros(0)
    rec["n_proposals"] = len(props)
    rec["proposals_within_T"] = int(np.sum(dist < T))
    rec["proposals_within_10T"] = int(np.sum(dist < 10 * T))
    P = efm_mod._Problem(f1, f2, T, beta, 0.25 * T, 0)
    runs = []
    for s in range(seeds):
        states = np.random.SeedSequence(s).generate_state(4 * (10 + 1 + 2))
        pol = efm_mod.polished_proposals(P, src, dst, 300, 3, 2.0 * T, np.random.default_rng(int(states[1]))) \
            if len(src) >= 4 else []
        res = efm(f1, f2, threshold=T, seed=s, variant="efm1", restarts=1, label_cost=beta)
        r = {"seed": s, "E1": res.energy, "E1_minus_gt": res.energy - (gt.objective[0] + beta),
             "E1_minus_none": res.energy - e_none, "n_models": len(res.models), "n_matches": len(res.matches),
             "polished_distance": [near(H) for H in pol], "polished_saving": [model_saving(H, f1, f2, T) for H in pol]}
        if pts is not None and res.models:
            main = int(np.argmax(np.bincount(res.labels)))
            r["error_mean"] = float(np.linalg.norm(apply_homography(res.models[main], pts[:, :2]) - pts[:, 2:], axis=1).mean())
        runs.append(r)
    rec["runs"] = runs
    rec["seconds"] = time.perf_counter() - t0
    return rec


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", nargs="*", default=["BruggeSquare", "LePoint1", "LePoint3"])
    ap.add_argument("--graf", type=int, nargs="*", default=[5, 6], help="Graffiti 1->N pairs to add")
    ap.add_argument("--cap", type=int, default=8000)
    ap.add_argument("--threshold", type=float, default=2.0)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--samples", type=int, default=300)
    ap.add_argument("--gt-restarts", type=int, default=11)
    ap.add_argument("--chance-samples", type=int, default=60)
    ap.add_argument("--rule", default="n/50", help="label cost rule (fitmatch.algorithms.label_cost): n/50, support, ...")
    ap.add_argument("--quick", action="store_true", help="one seed, 3 GT restarts, 20 chance samples")
    ap.add_argument("--out", default="benchmarks/results/efm_cmp_diagnose.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.gt_restarts, args.chance_samples = 1, 3, 20
    names = list(args.pairs) + [f"graf1-{n}" for n in args.graf]
    out = {"command": " ".join(sys.argv), "rows": []}
    print(f"{'pair':13s} {'|F_l|/|F_r|':>12} {'beta':>6} {'P':>5} {'saving':>7} {'E1 none':>8} {'E1 GT':>8} "
          f"{'chance raw/ref max':>18} {'SBR (in T)':>11} {'props in T/10T':>14} {'polished dist / saving':>26} "
          f"{'EFM1 E1-GT (models)':>20}", flush=True)
    for name in names:
        r = diagnose(name, args.cap, args.threshold, args.seeds, args.samples, args.gt_restarts, args.chance_samples,
                     args.rule)
        out["rows"].append(r)
        pol = r["runs"][0]
        pol_s = ", ".join(f"{d:.1f}/{s:.0f}" for d, s in zip(pol["polished_distance"], pol["polished_saving"]))
        efm_s = "; ".join(f"{x['E1_minus_gt']:+.1f} ({x['n_models']})" for x in r["runs"])
        print(f"{name:13s} {r['n_features'][0]:>5}/{r['n_features'][1]:<6} {r['beta']:6.1f} {r['P']:5d} {r['saving_gt']:7.1f} "
              f"{r['E1_none']:8.0f} {r['E1_gt_model']:8.1f} {r['chance_raw']['max']:8.1f}/{r['chance_refined']['max']:<8.1f} "
              f"{r['n_sbr']:>5} ({r['sbr_within_T']:>3}) {r['proposals_within_T']:>5}/{r['proposals_within_10T']:<5} "
              f"{pol_s:>26} {efm_s:>20}", flush=True)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
