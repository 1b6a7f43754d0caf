"""EFM on large real photographs: time split and peak memory against the number of SIFT
features, and accuracy on the CMP hand-checked points next to OpenCV USAC_MAGSAC.

Part A (scaling): one CMP pair (default Boston, the only shipped pair whose image A exceeds 35k
SIFT features: 43.5k / 28.1k at contrast threshold 0.005), capped at 1k, 2k, 5k, 10k, 20k, 35k
strongest features per image and uncapped (cap 0); one EFM (efm2, defaults) run per cap in its own
subprocess (peak RSS = ru_maxrss of that process, also recorded after detection).
Part B (accuracy): every CMP pair at the CLI's default cap (8000), EFM vs USAC_MAGSAC on the SBR 0.8
matches of the same features: transfer error ||H a - b|| (px) on the hand-checked points.
Part C (--knobs): the bounding knobs' effect on accuracy and time: feature cap (2000, 4000, 8000,
all) and max_candidates (1, 3; 0 = unlimited is the cap-8000 run) on --knob-pairs.

    PYTHONPATH=src python benchmarks/efm_scale.py [--caps 1000 2000 ...] [--pairs ...] [--knobs] [--quick]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _status_mb(key):
    """VmRSS / VmHWM of this process from /proc (Linux), MB; None elsewhere."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _reset_peak_rss():
    """Reset VmHWM (Linux >= 4.0: write 5 to /proc/self/clear_refs); True if it worked."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def one_run(pair_name, cap, contrast, seed=0, polish=None, max_candidates=0, label_cost=None, views=False,
            view_cap=4000):
    import cv2

    from fitmatch.algorithms.efm import efm
    from fitmatch.datasets.image_pairs import cmp_homogr
    from fitmatch.features import detect, match_ratio
    from fitmatch.geometry.homography import apply_homography

    pair = cmp_homogr(pair_name)
    a, b = pair.gt_points[:, :2], pair.gt_points[:, 2:]

    def err(H):
        return np.linalg.norm(apply_homography(H, a) - b, axis=1)

    t = time.perf_counter()
    f1 = detect(pair.image_a, cap, contrast_threshold=contrast)
    f2 = detect(pair.image_b, cap, contrast_threshold=contrast)
    t_feat = time.perf_counter() - t
    rss_features = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    # EFM's own peak: VmHWM reset after detection (SIFT on a 1368x1712 image dominates ru_maxrss)
    rss_efm_start = _status_mb("VmRSS")
    reset_ok = _reset_peak_rss()
    kw = {} if polish is None else {"polish_proposals": polish}
    if max_candidates:
        kw["max_candidates"] = max_candidates
    if label_cost is not None:
        kw["label_cost"] = label_cost
    vp, t_views = None, 0.0
    if views:
        from fitmatch.algorithms.view_proposals import view_proposals

        t = time.perf_counter()
        vp = view_proposals(pair.image_a, pair.image_b, 2.0, seed=seed, max_features=view_cap)
        t_views = time.perf_counter() - t
        kw["proposals"] = vp
    t = time.perf_counter()
    res = efm(f1, f2, seed=seed, variant="efm2", **kw)
    t_efm = time.perf_counter() - t
    rss_efm_peak = _status_mb("VmHWM") if reset_ok else None
    out = {"pair": pair_name, "cap": cap, "contrast": contrast, "max_candidates": max_candidates,
           "polish": polish, "label_cost": label_cost, "peak_rss_after_features_mb": rss_features,
           "rss_at_efm_start_mb": rss_efm_start, "peak_rss_during_efm_mb": rss_efm_peak,
           "n_features": [len(f1), len(f2)], "seconds_features": t_feat,
           "seconds_efm": t_efm, "timings": res.timings, "n_matches": len(res.matches),
           "n_models": len(res.models), "n_initial_matches": len(res.initial_matches),
           "views": views, "view_cap": view_cap if views else None, "seconds_views": t_views}
    if vp is not None:
        out["view_features"] = list(vp.n_features)
        out["view_inliers"] = vp.inliers
        out["view_timings"] = vp.timings
        # the simulated-view fit on its own (ASIFT + MAGSAC), as a baseline
        out["view_model_errors_mean"] = [float(err(H).mean()) for H in vp.models]
    if res.models:
        main = int(np.argmax(np.bincount(res.labels)))
        e = err(res.models[main])
        out["efm_error_mean"], out["efm_error_max"] = float(e.mean()), float(e.max())
        # oracle choice (for multi-plane scenes): the model closest to the hand-checked points
        best = min((err(H) for H in res.models), key=lambda x: float(x.mean()))
        out["efm_best_model_error_mean"], out["efm_best_model_error_max"] = float(best.mean()), float(best.max())
    else:
        out["efm_error_mean"] = out["efm_error_max"] = float("inf")
    t = time.perf_counter()
    m = match_ratio(f1, f2, 0.8)
    cv2.setRNGSeed(seed)
    H, mask = cv2.findHomography(f1.xy[m[:, 0]], f2.xy[m[:, 1]], cv2.USAC_MAGSAC, 2.0) if len(m) >= 4 else (None, None)
    out["seconds_magsac"] = time.perf_counter() - t
    if H is not None:
        e = err(H)
        out["magsac_error_mean"], out["magsac_error_max"] = float(e.mean()), float(e.max())
        out["magsac_inliers"] = int(mask.sum())
    else:
        out["magsac_error_mean"] = out["magsac_error_max"] = float("inf")
    e = err(pair.H)
    out["reference_H_error_mean"] = float(e.mean())
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--one", nargs=3, metavar=("PAIR", "CAP", "CONTRAST"))
    ap.add_argument("--scale-pair", default="Boston")
    ap.add_argument("--scale-contrast", type=float, default=0.005)
    ap.add_argument("--caps", type=int, nargs="*", default=[1000, 2000, 5000, 10000, 20000, 35000, 0])
    ap.add_argument("--max-candidates", type=int, default=0, help="efm(max_candidates=N) for --one / part B")
    ap.add_argument("--label-cost", type=float, default=None, help="efm(label_cost=B); default: efm's default rule")
    ap.add_argument("--knobs", action="store_true", help="run part C only")
    ap.add_argument("--knob-pairs", nargs="*", default=["Boston", "BostonLib", "graf"])
    ap.add_argument("--knob-caps", type=int, nargs="*", default=[2000, 4000, 8000, 0])
    ap.add_argument("--knob-candidates", type=int, nargs="*", default=[1, 3])
    ap.add_argument("--pairs", nargs="*", default=["Boston", "BostonLib", "BruggeSquare", "BruggeTower",
                                                   "LePoint1", "LePoint3", "boat", "graf"])
    ap.add_argument("--polish", type=int, default=None, help="efm(polish_proposals=N); default: efm's default")
    ap.add_argument("--views", action="store_true",
                    help="efm(proposals=view_proposals(...)) (affine view simulation; its time is 'seconds_views')")
    ap.add_argument("--view-cap", type=int, default=4000, help="SIFT nfeatures per simulated view (--views)")
    ap.add_argument("--skip-scale", action="store_true")
    ap.add_argument("--skip-pairs", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds allowed per EFM subprocess")
    ap.add_argument("--out", default="benchmarks/results/efm_scale.json")
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(one_run(args.one[0], int(args.one[1]), float(args.one[2]), polish=args.polish,
                                 max_candidates=args.max_candidates, label_cost=args.label_cost, views=args.views,
                                 view_cap=args.view_cap)))
        return
    if args.quick:
        args.caps, args.pairs = [1000, 2000], ["LePoint3", "graf"]

    def sub(pair, cap, contrast, max_candidates=None):
        cmd = [sys.executable, __file__, "--one", pair, str(cap), str(contrast),
               "--max-candidates", str(args.max_candidates if max_candidates is None else max_candidates)]
        if args.polish is not None:
            cmd += ["--polish", str(args.polish)]
        if args.label_cost is not None:
            cmd += ["--label-cost", str(args.label_cost)]
        if args.views:
            cmd += ["--views", "--view-cap", str(args.view_cap)]
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
        except subprocess.TimeoutExpired:
            return {"pair": pair, "cap": cap, "error": f"did not finish within {args.timeout} s"}
        if r.returncode != 0:
            return {"pair": pair, "cap": cap, "error": r.stderr.strip().splitlines()[-1] if r.stderr else "failed"}
        return json.loads(r.stdout.strip().splitlines()[-1])

    out = {"command": " ".join(sys.argv), "scale": [], "pairs": [], "knobs": []}
    path = Path(args.out)

    def record(section, label, *sub_args):
        """Run one case in its subprocess, append it to the JSON; None (printed) if it failed."""
        r = sub(*sub_args)
        out[section].append(r)
        path.write_text(json.dumps(out, indent=1, default=float))
        if "error" in r:
            print(f"{label} failed: {r['error']}", flush=True)
            return None
        return r

    path.parent.mkdir(parents=True, exist_ok=True)
    if args.knobs:
        args.skip_scale = args.skip_pairs = True
        print("knobs: feature cap and max_candidates (contrast 0.04)")
        print(f"{'pair':12s} {'cap':>6} {'maxc':>4} {'|F_l|':>6} {'|F_r|':>6} {'EFM s':>7} {'EFMpk':>7} {'#m':>5} "
              f"{'err EFM mean/max':>17} {'err MAGSAC mean/max':>19}", flush=True)
        runs = [(p, c, 0) for p in args.knob_pairs for c in args.knob_caps]
        runs += [(p, 8000, m) for p in args.knob_pairs for m in args.knob_candidates]
        for pair, cap, maxc in runs:
            r = record("knobs", f"{pair:12s} {cap:>6} {maxc:>4}", pair, cap, 0.04, maxc)
            if r is None:
                continue
            print(f"{pair:12s} {cap:>6} {maxc:>4} {r['n_features'][0]:>6} {r['n_features'][1]:>6} {r['seconds_efm']:7.1f} "
                  f"{r.get('peak_rss_during_efm_mb') or 0:7.0f} {r['n_matches']:5d} {r['efm_error_mean']:8.2f} / {r['efm_error_max']:6.2f} "
                  f"{r['magsac_error_mean']:9.2f} / {r['magsac_error_max']:6.2f}", flush=True)
    if not args.skip_scale:
        print(f"scaling on {args.scale_pair} (contrast {args.scale_contrast})")
        print(f"{'cap':>6} {'|F_l|':>6} {'|F_r|':>6} {'feat s':>7} {'EFM s':>7} {'pearl':>6} {'cand':>6} {'assign':>6} "
              f"{'polish':>6} {'match0':>6} {'RSS MB':>7} {'EFM0 MB':>7} {'EFMpk MB':>8} {'#m':>5} {'err EFM':>8} "
              f"{'err MAGSAC':>10}",
              flush=True)
        for cap in args.caps:
            r = record("scale", f"{cap:>6}", args.scale_pair, cap, args.scale_contrast)
            if r is None:
                continue
            t = r["timings"]
            print(f"{cap or 'all':>6} {r['n_features'][0]:>6} {r['n_features'][1]:>6} {r['seconds_features']:7.1f} "
                  f"{r['seconds_efm']:7.1f} {t['pearl']:6.1f} {t['candidates']:6.1f} {t['assignment']:6.1f} "
                  f"{t.get('polish', 0.0):6.1f} {t['initial_matching']:6.1f} {r['peak_rss_mb']:7.0f} "
                  f"{r.get('rss_at_efm_start_mb') or 0:7.0f} {r.get('peak_rss_during_efm_mb') or 0:8.0f} {r['n_matches']:5d} "
                  f"{r['efm_error_mean']:8.2f} {r['magsac_error_mean']:10.2f}", flush=True)
    if not args.skip_pairs:
        print("CMP pairs, cap 8000 (contrast 0.04): transfer error on hand-checked points, px (mean / max)")
        for name in args.pairs:
            r = record("pairs", f"{name:12s}", name, 8000, 0.04)
            if r is None:
                continue
            print(f"{name:12s} |F| {r['n_features']} EFM {r['efm_error_mean']:.2f} / {r['efm_error_max']:.2f} "
                  f"({r['n_matches']} matches, {r['n_models']} models, {r['seconds_efm']:.1f}s)  MAGSAC "
                  f"{r['magsac_error_mean']:.2f} / {r['magsac_error_max']:.2f}  ref H {r['reference_H_error_mean']:.2f}"
                  + (f"  views {r['view_features']} inliers {r['view_inliers']} errors "
                     f"{[round(x, 2) for x in r['view_model_errors_mean']]} ({r['seconds_views']:.1f}s); "
                     f"best EFM model {r.get('efm_best_model_error_mean', float('inf')):.2f}" if r.get("views") else ""),
                  flush=True)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
