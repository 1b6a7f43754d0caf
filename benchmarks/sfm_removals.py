"""What K-slack and L1 remove on the synthetic scale scene, against its planted truth (issue 4).

    PYTHONPATH=src python benchmarks/sfm_removals.py [--quick] [--size 10000] [--methods kslack,l1]
        [--scene-args '{"views": [4, 6]}'] [--tag NAME] [--out PATH]

Builds the scene of ``benchmarks/sfm_scale.py`` (``scene_for``; ``--scene-args`` overrides its
keyword arguments), runs each method (K-slack K = 10%, L1 = ``k="all"``) with eps 2 px and depth
[0.1, 100] (Clarabel), then inlier restoration, and classifies every removed observation:

* planted outlier (and its planted offset), or inlier;
* inlier error at the ground truth above eps (cannot happen when noise < eps);
* removed by an LP (in some round's O) or as a dependent (its point was left with one observation);
* for inliers in O: tied with ``s^K`` (the K-th largest slack, within ``tie_rtol``) or above it,
  and whether their point carries a planted outlier;
* inliers of points made unobservable, and of those, points that had >= 2 inliers
  (the planted truth keeps them).

The "oracle" row is the smallest removal the planted truth allows: the planted outliers plus the
inliers of points with fewer than 2 inliers (the ground truth fits the rest within 0.3 px, so the
maximum consensus keeps at least that many). Writes benchmarks/results/sfm_removals.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"
EPS, DEPTH, TIE_RTOL = 2.0, (0.1, 100.0), 1e-6


def tight_slacks(prob, w, data):
    """max(0, max_r A_r w - b_r) of ``data`` (the engine's tight slack)."""
    r = prob.rows()
    v = r.A @ w - r.b
    s = np.zeros(prob.n_data)
    np.maximum.at(s, r.owner, v)
    return s[data]


def classify(prob, scene, planted, res, rest):
    """Counts of the removal set of one run (res: KSlackResult, rest: Restoration)."""
    point = prob.point
    n_pts = prob.n_points
    removed = ~res.inliers
    inl = ~planted
    true_err = scene.reprojection_errors()
    pt_has_out = np.bincount(point[planted], minlength=n_pts) > 0
    inl_per_pt = np.bincount(point[inl], minlength=n_pts)
    in_O = np.zeros(prob.n_data, bool)
    dep = np.zeros(prob.n_data, bool)
    tied = np.zeros(prob.n_data, bool)
    rounds = []
    for r in res.rounds:
        O = r.potential_outliers
        in_O[O] = True
        dep[r.dependent] = True
        row = {"lp": r.index, "n_data": r.n_data, "k": r.k, "seconds": r.seconds, "O": int(len(O)),
               "dependent": int(len(r.dependent)), "O_outliers": int(planted[O].sum()),
               "O_inliers": int((~planted[O]).sum()), "dependent_inliers": int((~planted[r.dependent]).sum())}
        if r.w is not None and len(O):
            alive_before = np.r_[O, np.flatnonzero(res.inliers)]
            for q in res.rounds[r.index + 1:]:
                alive_before = np.r_[alive_before, q.removed]
            data = np.unique(alive_before)
            s = tight_slacks(prob, r.w, data)
            pos = s > 1e-7
            kk = min(r.k, int(pos.sum()))
            sk = float(np.sort(s[pos])[::-1][kk - 1]) if kk else 0.0
            sO = tight_slacks(prob, r.w, O)
            t = sO < sk * (1 + TIE_RTOL)
            tied[O[t]] = True
            row.update(s_K=sk, O_above=int((~t).sum()), O_tied=int(t.sum()),
                       O_tied_inliers=int((t & ~planted[O]).sum()),
                       O_above_inliers=int((~t & ~planted[O]).sum()))
        rounds.append(row)
    lost_pts = np.asarray(prob.removed_points(res.inliers))
    lost = np.zeros(n_pts, bool)
    lost[lost_pts] = True
    rem_in = removed & inl
    out = {
        "removed": int(removed.sum()),
        "removed_pct": 100.0 * removed.mean(),
        "lps": res.n_lps,
        "seconds": res.seconds,
        "planted_outliers": int(planted.sum()),
        "planted_removed": int((removed & planted).sum()),
        "planted_kept": int((~removed & planted).sum()),
        "planted_kept_offsets_px": np.round(true_err[~removed & planted], 2).tolist()[:50],
        "planted_kept_on_points_with_2_kept_obs": int((~removed & planted & (np.bincount(
            point[res.inliers], minlength=n_pts)[point] == 2)).sum()),
        "inliers_removed": int(rem_in.sum()),
        "inliers_true_err_gt_eps": int((inl & (true_err > EPS)).sum()),
        "inliers_removed_in_O": int((rem_in & in_O).sum()),
        "inliers_removed_in_O_tied": int((rem_in & in_O & tied).sum()),
        "inliers_removed_in_O_point_has_outlier": int((rem_in & in_O & pt_has_out[point]).sum()),
        "inliers_removed_in_O_point_clean": int((rem_in & in_O & ~pt_has_out[point]).sum()),
        "inliers_removed_dependent": int((rem_in & dep).sum()),
        "inliers_removed_point_has_outlier": int((rem_in & pt_has_out[point]).sum()),
        "points": int(n_pts),
        "points_with_outlier": int(pt_has_out.sum()),
        "points_lost": int(lost.sum()),
        "points_lost_with_ge2_inliers": int((lost & (inl_per_pt >= 2)).sum()),
        "inliers_of_lost_points": int((rem_in & lost[point]).sum()),
        "inliers_of_lost_points_with_ge2_inliers": int((rem_in & lost[point] & (inl_per_pt[point] >= 2)).sum()),
        "rounds": rounds,
    }
    if rest is not None:
        out["after_restoration"] = {
            "removed": int((~rest.inliers).sum()),
            "removed_pct": 100.0 * (~rest.inliers).mean(),
            "planted_removed": int((~rest.inliers & planted).sum()),
            "inliers_removed": int((~rest.inliers & inl).sum()),
            "points_lost": int(rest.removed_points_after),
            "restored_obs_kept_points": rest.restored_obs_kept_points,
            "restored_obs_removed_points": rest.restored_obs_removed_points,
            # errors (px) of the inliers still removed, under the restored model: how far they miss eps
            "inliers_removed_err_px_q10_50_90": np.round(np.quantile(
                rest.model.errors[~rest.inliers & inl], [0.1, 0.5, 0.9]), 3).tolist()
            if (~rest.inliers & inl).any() else [],
        }
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3000 observations")
    ap.add_argument("--size", type=int, default=10000)
    ap.add_argument("--methods", default="kslack,l1")
    ap.add_argument("--scene-args", default="{}", help="JSON keyword arguments for scene_for")
    ap.add_argument("--backend", default="clarabel")
    ap.add_argument("--tag", default=None, help="key in the JSON (default: size and scene args)")
    ap.add_argument("--out", default=str(OUT / "sfm_removals.json"))
    a = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    import fitmatch
    from fitmatch.algorithms.restoration import restore_inliers
    from sfm_scale import scene_for

    m = 3000 if a.quick else a.size
    sargs = json.loads(a.scene_args)
    scene, planted = scene_for(m, **sargs)
    prob = fitmatch.KnownRotationSfM(scene.obs, scene.K, scene.R, EPS, DEPTH)
    inl = ~planted
    n_pts = prob.n_points
    inl_per_pt = np.bincount(prob.point[inl], minlength=n_pts)
    obs_per_pt = np.bincount(prob.point, minlength=n_pts)
    oracle = planted | (inl_per_pt[prob.point] < 2)
    true_err = scene.reprojection_errors()
    entry = {"scene_args": sargs, "n_obs": int(prob.n_data), "n_points": int(n_pts),
             "n_cameras": int(scene.n_cameras), "obs_per_point_mean": float(obs_per_pt.mean()),
             "planted": int(planted.sum()),
             "max_inlier_true_err_px": float(true_err[inl].max()),
             "min_outlier_true_err_px": float(true_err[planted].min()) if planted.any() else None,
             "oracle_removed": int(oracle.sum()), "oracle_removed_pct": 100.0 * oracle.mean(),
             "oracle_inliers_removed": int((oracle & inl).sum()),
             "points_lt2_inliers": int((inl_per_pt < 2).sum()), "methods": {}}
    print(f"scene {scene.name}: {prob.n_data} obs, {n_pts} points, {scene.n_cameras} cameras, "
          f"{entry['obs_per_point_mean']:.2f} obs/point, planted {entry['planted']} "
          f"({100 * planted.mean():.1f}%), max inlier error at truth {entry['max_inlier_true_err_px']:.3f} px; "
          f"oracle removal {entry['oracle_removed']} ({entry['oracle_removed_pct']:.1f}%)", flush=True)
    for meth in a.methods.split(","):
        k = 0.1 if meth == "kslack" else "all"
        t0 = time.perf_counter()
        res = fitmatch.kslack(prob, k=k, backend=a.backend, keep_w=True)
        rest = restore_inliers(prob, res.model, res.inliers)
        c = classify(prob, scene, planted, res, rest)
        c["wall_s_incl_restoration"] = time.perf_counter() - t0
        entry["methods"][meth] = c
        c["removed_index_sum"] = int(np.flatnonzero(~res.inliers).sum())  # identity check of the set
        entry["methods"][meth]["_removed"] = np.flatnonzero(~res.inliers)
        print(f"{meth}: {c['lps']} LPs, {c['seconds']:.1f} s, removed {c['removed']} ({c['removed_pct']:.1f}%): "
              f"planted {c['planted_removed']}/{c['planted_outliers']}, inliers {c['inliers_removed']} "
              f"(in O {c['inliers_removed_in_O']}, of which tied {c['inliers_removed_in_O_tied']}, on points "
              f"with an outlier {c['inliers_removed_in_O_point_has_outlier']}; dependent "
              f"{c['inliers_removed_dependent']}); points lost {c['points_lost']} (with >= 2 inliers "
              f"{c['points_lost_with_ge2_inliers']}); after restoration {c['after_restoration']['removed']} "
              f"({c['after_restoration']['removed_pct']:.1f}%)", flush=True)
        for r in c["rounds"]:
            print("   ", {k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}, flush=True)
    meths = list(entry["methods"])
    if len(meths) == 2:
        r1, r2 = (set(entry["methods"][q]["_removed"].tolist()) for q in meths)
        entry["overlap"] = {"both": len(r1 & r2), f"only_{meths[0]}": len(r1 - r2), f"only_{meths[1]}": len(r2 - r1),
                            f"only_{meths[0]}_planted": int(planted[sorted(r1 - r2)].sum()) if r1 - r2 else 0,
                            f"only_{meths[1]}_planted": int(planted[sorted(r2 - r1)].sum()) if r2 - r1 else 0}
        print("overlap:", entry["overlap"])
    for q in meths:
        del entry["methods"][q]["_removed"]
    path = Path(a.out)
    results = json.loads(path.read_text()) if path.exists() else {}
    tag = a.tag or (f"{m}" + (" " + json.dumps(sargs, sort_keys=True) if sargs else ""))
    results[tag] = entry
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
