"""Why EFM misses a plane of the Table-2 scene: energy or search?

For each threshold T, on the scene of ``efm_table2.py`` (default Merton College I 001 -> 002, the
two facades, exact plane-induced starts):

* the section-4 ground truth per plane (P_k), and the energy E1 (7) of the GAP solution over the
  label set made of the ground-truth models: with both planes, with either alone, and with none.
  ``saving_k = E1(other plane only) - E1(both) + beta`` is what plane k's model saves in data
  cost; it pays its label cost when ``saving_k > beta``;
* the initial support: SBR (0.8) matches within T (STE) of each ground-truth model;
* proposals hitting each plane: of ``--samples`` local minimal samples of the SBR matches
  (PEARL's sampler, 2 rounds of inlier DLT), how many map the plane's ground-truth left points
  to within T (median) of its ground-truth model; and whether the polish stage's proposals do;
* per seed, one EFM1 run (``restarts=1``; the first phase of efm2, same seeds) with the default beta or ``--label-cost``
  x T: its final E1, models, ground-truth matches recovered per plane, and E1 - E1(GT models):
  > 0 means a lower-energy solution exists (search failure), <= 0 that the energy prefers the result.

    PYTHONPATH=src python benchmarks/efm_table2_diagnose.py [--scene merton] [--seeds 10] [--thresholds 1 2 3]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from fitmatch.algorithms import efm as efm_mod
from fitmatch.algorithms.efm import efm
from fitmatch.algorithms.efm_candidates import all_model_candidates
from fitmatch.assignment import gap
from fitmatch.evaluation.ground_truth import ground_truth
from fitmatch.evaluation.roc import tp_per_model
from fitmatch.features import appearance_ok, match_ratio
from fitmatch.geometry.homography import apply_homography, symmetric_transfer_error


def scene_setup(scene, pair, margin, max_features):
    from fitmatch.evaluation.multi_model import adelaide_scene, merton_scene

    s = (merton_scene(tuple(pair), n_planes=2, margin=margin, max_features=max_features) if scene == "merton"
         else adelaide_scene(scene, margin=margin, max_features=max_features))
    return s.name, s.f1, s.f2, s.regions, s.starts


def _keys(m, n_right):
    m = np.asarray(m, np.int64).reshape(-1, 2)
    return m[:, 0] * n_right + m[:, 1]


def main(argv=None):
    from fitmatch.problems.multi_homography import inlier_dlt_refine, sample_homographies

    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="merton")
    ap.add_argument("--pair", type=int, nargs=2, default=[1, 2])
    ap.add_argument("--margin", type=float, default=15.0)
    ap.add_argument("--max-features", type=int, default=0)
    ap.add_argument("--thresholds", type=float, nargs="*", default=[1.0, 2.0, 3.0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--samples", type=int, default=300)
    ap.add_argument("--label-cost", type=float, default=None, help="beta / T (default: EFM's rule)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    out_path = args.out or f"benchmarks/results/efm_table2_diagnose_{args.scene}.json"
    name, f1, f2, regions, H0 = scene_setup(args.scene, args.pair, args.margin, args.max_features)
    n1, n2 = len(f1), len(f2)
    out = {"command": " ".join(sys.argv), "scene": name, "n_features": [n1, n2], "thresholds": {}}
    d1 = np.asarray(f1.descriptors, np.float64)
    d2 = np.asarray(f2.descriptors, np.float64)
    print(f"{name}: |F_l|={n1} |F_r|={n2}", flush=True)
    for T in args.thresholds:
        beta = T * min(n1, n2) / 50.0 if args.label_cost is None else args.label_cost * T
        gt = ground_truth(f1, f2, H0, threshold=T, regions=regions, n_restarts=5, seed=0)
        K = len(gt.models)
        Pk = np.bincount(gt.labels, minlength=K).tolist()
        per_model = all_model_candidates(gt.models, f1.xy, f2.xy, d1, d2, T)
        li, ri, mi, c = efm_mod._triplets(per_model)

        def e1(subset):
            if not subset:
                return T * max(n1, n2)
            r = gap(n1, n2, li, ri, mi, c, T, n_models=K, models=list(subset))
            return r.matching_cost + beta * len(np.unique(r.match_model[r.match_model >= 0]))

        e_both = e1(range(K))
        e_single = [e1([k]) for k in range(K)]
        saving = [e1([j for j in range(K) if j != k]) - e_both + beta for k in range(K)]
        rec = {"beta": beta, "P_per_plane": Pk, "E1_gt_models": e_both, "E1_single": e_single,
               "E1_none": e1([]), "saving_per_plane": saving,
               "mean_D_per_plane": [float(np.mean(symmetric_transfer_error(
                   gt.models[k], f1.xy[gt.matches[gt.labels == k, 0]], f2.xy[gt.matches[gt.labels == k, 1]])))
                   for k in range(K)]}
        init = match_ratio(f1, f2, 0.8)
        init = init[appearance_ok(f1.descriptors[init[:, 0]], f2.descriptors[init[:, 1]])]
        src, dst = f1.xy[init[:, 0]], f2.xy[init[:, 1]]
        rec["sbr_support"] = [int(np.sum(symmetric_transfer_error(gt.models[k], src, dst) < T)) for k in range(K)]
        rng = np.random.default_rng(0)
        props = inlier_dlt_refine(sample_homographies(src, dst, args.samples, rng,
                                                      edges=efm_mod.delaunay_edges(src)), src, dst, T, iterations=2)

        def hits(H, k):
            pts = f1.xy[gt.matches[gt.labels == k, 0]]
            return float(np.median(np.linalg.norm(apply_homography(H, pts) - apply_homography(gt.models[k], pts),
                                                  axis=1))) < T

        rec["proposals_hitting"] = [int(sum(hits(H, k) for H in props)) for k in range(K)]
        rec["n_proposals"] = len(props)
        print(f" T<={T:g}: beta {beta:.1f} (2beta/T = {2 * beta / T:.0f} matches); P per plane {Pk}; mean D of GT "
              f"matches {np.round(rec['mean_D_per_plane'], 3).tolist()}; E1(GT models) {e_both:.1f}, "
              f"one plane {np.round(e_single, 1).tolist()}, none {rec['E1_none']:.1f}; data saving per plane "
              f"{np.round(saving, 1).tolist()} vs beta {beta:.1f}; SBR support {rec['sbr_support']}; "
              f"proposals hitting {rec['proposals_hitting']} of {len(props)}", flush=True)
        P = efm_mod._Problem(f1, f2, T, beta, 0.25 * T, 0)
        runs = []
        for s in range(args.seeds):
            states = np.random.SeedSequence(s).generate_state(4 * (10 + 1 + 2))
            # efm()'s default polish stage (graduated radii from 8 px, proposals' inlier DLT at 2T, no cascade
            # ranking); the stage before them: start_radius=None, sample_threshold=None
            pol = efm_mod.polished_proposals(P, src, dst, 300, 3, 2.0 * T, np.random.default_rng(int(states[1])),
                                             start_radius=8.0, exclusive=False, sample_threshold=2.0 * T)
            res = efm(f1, f2, threshold=T, seed=s, variant="efm1", label_cost=beta, restarts=1)
            tp = tp_per_model(res.matches, gt.matches, gt.labels, K, n_right=n2).tolist()
            fp = ~np.isin(_keys(res.matches, n2), _keys(gt.matches, n2))
            in_region = np.zeros(len(res.matches), bool)
            for m1, _ in regions:
                in_region |= np.asarray(m1, bool)[res.matches[:, 0]]
            gt_left = np.isin(res.matches[:, 0], gt.matches[:, 0])
            fp_split = {"outside_regions": int(np.sum(fp & ~in_region)),
                        "in_region_left_unmatched_in_gt": int(np.sum(fp & in_region & ~gt_left)),
                        "in_region_other_partner_in_gt": int(np.sum(fp & in_region & gt_left))}
            first_pearl = next(t for t in res.energy_trace if t["step"].startswith("pearl"))
            r = {"seed": s, "E1": res.energy, "E1_minus_gt": res.energy - e_both, "n_models": len(res.models),
                 "TP_per_plane": tp, "FP": int(fp.sum()), "FP_split": fp_split, "first_pearl_models": first_pearl["n_models"],
                 "first_pearl_accepted": first_pearl["accepted"],
                 "polish_hits": [int(sum(hits(H, k) for H in pol)) for k in range(K)], "n_polished": len(pol)}
            runs.append(r)
            print(f"   seed {s}: E1 {res.energy:.1f} (GT models {e_both:.1f}: {r['E1_minus_gt']:+.1f}) models "
                  f"{len(res.models)} TP per plane {tp} / {Pk}; FP {int(fp.sum())} {fp_split}; first PEARL models {r['first_pearl_models']}; "
                  f"polished {len(pol)}, hitting {r['polish_hits']}", flush=True)
        rec["runs"] = runs
        out["thresholds"][f"T<={T:g}"] = rec
        Path(out_path).parent.mkdir(parents=True, exist_ok=True)
        Path(out_path).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
