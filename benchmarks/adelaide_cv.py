"""PEARL on AdelaideRMF-H (11 scenes) and AdelaideRMF-F (11 pairs): defaults by leave-one-scene-out
cross-validation, in-sample and cross-validated misclassification, time per scene against
sequential OpenCV USAC_MAGSAC on the same scene, figures per scene.

Per model class, every configuration of a small grid (threshold T, label cost β, smoothness λ and,
for F, the polish radius) is run on every scene with seeds 0..S-1. In-sample: the configuration
with the lowest mean (over scenes) of the per-scene mean misclassification, scored on all scenes.
Cross-validated: for each scene, the configuration chosen on the other scenes, scored on the held-out
scene; mean and median over scenes. Misclassification: best one-to-one matching of predicted to
ground-truth labels, outliers a class (fitmatch.evaluation.misclassification).

Peer, same process and scenes: sequential OpenCV USAC_MAGSAC (threshold 1 px, at most 6 models, a
model kept while it has at least ``min_inliers`` inliers), time per scene and misclassification.

    PYTHONPATH=src python benchmarks/adelaide_cv.py --model fundamental --seeds 3
    PYTHONPATH=src python benchmarks/adelaide_cv.py --model homography --seeds 3
    PYTHONPATH=src python benchmarks/adelaide_cv.py --model fundamental --quick
    # no grid: misclassification at the defaults and the timing against OpenCV only:
    PYTHONPATH=src python benchmarks/adelaide_cv.py --model homography --seeds 3 --defaults-only
    # figures and the peer from the saved grid:
    PYTHONPATH=src python benchmarks/adelaide_cv.py --model fundamental --seeds 3 --report-only
    # one more parameter, the others fixed at the grid's choice, leave-one-scene-out over its values:
    PYTHONPATH=src python benchmarks/adelaide_cv.py --model fundamental --sweep polish_radius=1,2,3 --sweep-seeds 10
    # whole configurations against each other, leave-one-scene-out over the list:
    PYTHONPATH=src python benchmarks/adelaide_cv.py --model fundamental --sweep-seeds 3 \\
        --configs '[{}, {"restarts": 0}]' --configs-name restarts
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import time
from pathlib import Path

import cv2
import numpy as np

from adelaide_figures import draw
from fitmatch.algorithms.pearl import pearl
from fitmatch.datasets.image_pairs import ADELAIDE_F_SCENES, ADELAIDE_SCENES, adelaide, adelaide_fundamental
from fitmatch.evaluation.misclassification import misclassification

RESULTS = Path(__file__).resolve().parent / "results"

GRIDS = {
    "homography": dict(threshold=[10.0, 20.0, 30.0], label_cost=[100.0, 200.0, 400.0], smoothness=[0.5, 1.0, 2.0]),
    "fundamental": dict(threshold=[3.0, 4.0, 5.0, 6.0], label_cost=[40.0, 60.0], smoothness=[0.3, 1.0, 2.0]),
}
ANCHORS = {  # published means over all 19 pairs (%), from the issue; and the measured OpenCV figure
    "homography": [("LNR (learned)", 2.91), ("consensus clustering, Barath et al. CVPR 2023", 3.1),
                   ("CONSAC", 5.2), ("MultiLink", 5.5), ("Progressive-X", 6.5)],
    "fundamental": [("consensus clustering, Barath et al. CVPR 2023", 5.0), ("LNR (learned)", 5.75),
                    ("MultiLink", 8.6), ("PARSAC", 8.73), ("Progressive-X", 10.7), ("Multi-X", 17.1),
                    ("PEARL as run by others", 29.5)],
}


def scenes(model, quick):
    if model == "homography":
        names = ("barrsmith", "nese", "johnssona") if quick else ADELAIDE_SCENES
        return {n: adelaide(n) for n in names}
    names = ("biscuit", "breadcube", "toycubecar") if quick else ADELAIDE_F_SCENES
    return {n: adelaide_fundamental(n) for n in names}


def grid(model, quick):
    g = GRIDS[model]
    if quick:
        g = {k: v[:2] if k in ("threshold", "label_cost") else v[:1] for k, v in g.items()}
    keys = list(g)
    return [dict(zip(keys, vals)) for vals in itertools.product(*(g[k] for k in keys))]


def sequential_usac(src, dst, model, threshold=1.0, max_models=6, min_inliers=None, seed=0):
    """Labels (-1 outlier) from OpenCV USAC_MAGSAC run again and again on the matches not yet explained."""
    cv2.setRNGSeed(seed)
    n = len(src)
    s = 4 if model == "homography" else 7
    min_inliers = 2 * s if min_inliers is None else min_inliers
    labels = np.full(n, -1, np.int64)
    left = np.arange(n)
    for k in range(max_models):
        if len(left) < max(min_inliers, 8):
            break
        a, b = src[left].astype(np.float64), dst[left].astype(np.float64)
        if model == "homography":
            M, mask = cv2.findHomography(a, b, cv2.USAC_MAGSAC, threshold, maxIters=10000, confidence=0.999)
        else:
            M, mask = cv2.findFundamentalMat(a, b, cv2.USAC_MAGSAC, threshold, 0.999, 10000)
        if M is None or mask is None:
            break
        inl = mask.ravel().astype(bool)
        if inl.sum() < min_inliers:
            break
        labels[left[inl]] = k
        left = left[~inl]
    return labels


def run_grid(model, data, configs, seeds, previous=None, save=None):
    """Every configuration on every scene and seed; rows of ``previous`` (an earlier grid file with
    the same seeds) are reused for the configurations it has; ``save(rows)`` after each configuration
    (an interrupted grid resumes from the saved rows)."""
    rows = []
    old = {}
    if previous is not None and previous.get("seeds") == seeds:
        for r in previous["rows"]:
            old.setdefault(json.dumps(previous["configs"][r["config"]], sort_keys=True), []).append(r)
    for ci, cfg in enumerate(configs):
        t0 = time.perf_counter()
        key = json.dumps(cfg, sort_keys=True)
        if key in old and {r["scene"] for r in old[key]} >= set(data):
            rows += [dict(r, config=ci) for r in old[key] if r["scene"] in data]
            continue
        for name, pair in data.items():
            src, dst = pair.matches[:, :2], pair.matches[:, 2:]
            for seed in range(seeds):
                t = time.perf_counter()
                r = pearl(src, dst, model=model, seed=seed, **cfg)
                rows.append(dict(config=ci, scene=name, seed=seed, seconds=time.perf_counter() - t,
                                 error=100.0 * misclassification(r.labels, pair.labels), n_models=len(r.models)))
        if save is not None:
            save(rows)
        err = np.mean([r["error"] for r in rows if r["config"] == ci])
        print(f"  config {ci + 1}/{len(configs)} {cfg}: mean error {err:.2f}% ({time.perf_counter() - t0:.0f} s)",
              flush=True)
    return rows


def per_scene_means(rows, n_configs, names):
    E = np.full((n_configs, len(names)), np.nan)
    for ci in range(n_configs):
        for j, n in enumerate(names):
            E[ci, j] = np.mean([r["error"] for r in rows if r["config"] == ci and r["scene"] == n])
    return E


def cross_validate(E):
    """In-sample choice and leave-one-scene-out errors from the (configs, scenes) matrix of mean errors."""
    best = int(np.argmin(E.mean(axis=1)))
    cv, chosen = [], []
    for j in range(E.shape[1]):
        others = np.delete(E, j, axis=1).mean(axis=1)
        c = int(np.argmin(others))
        chosen.append(c)
        cv.append(float(E[c, j]))
    return best, np.asarray(cv), chosen


def peer(model, data, seeds):
    out = {}
    for name, pair in data.items():
        src, dst = pair.matches[:, :2], pair.matches[:, 2:]
        errs, secs = [], []
        for seed in range(seeds):
            t = time.perf_counter()
            lab = sequential_usac(src, dst, model, seed=seed)
            secs.append(time.perf_counter() - t)
            errs.append(100.0 * misclassification(lab, pair.labels))
        out[name] = dict(error=float(np.mean(errs)), seconds=float(np.mean(secs)))
    return out


def timing(model, data, cfg, seeds):
    """PEARL with ``cfg`` and the peer interleaved per scene and seed (same load): wall-clock
    medians and process CPU-time medians (all threads; steadier than wall time on a shared machine)."""
    out = {}
    for name, pair in data.items():
        src, dst = pair.matches[:, :2], pair.matches[:, 2:]
        tp, to, cp, co = [], [], [], []
        for seed in range(seeds):
            t, c = time.perf_counter(), time.process_time()
            pearl(src, dst, model=model, seed=seed, **cfg)
            tp.append(time.perf_counter() - t)
            cp.append(time.process_time() - c)
            t, c = time.perf_counter(), time.process_time()
            sequential_usac(src, dst, model, seed=seed)
            to.append(time.perf_counter() - t)
            co.append(time.process_time() - c)
        out[name] = dict(pearl=float(np.median(tp)), opencv=float(np.median(to)),
                         ratio=float(np.median(tp) / np.median(to)), pearl_cpu=float(np.median(cp)),
                         opencv_cpu=float(np.median(co)), ratio_cpu=float(np.median(cp) / np.median(co)))
    return out


def figures(model, data, cfg):
    return [r["figure"] for r in draw(model, data, cfg)]


def sweep(model, data, base, param, values, seeds):
    """Leave-one-scene-out choice of ``param`` among ``values`` with the rest of ``base`` fixed."""
    names = list(data)
    E = np.zeros((len(values), len(names)))
    S = np.zeros_like(E)
    for i, v in enumerate(values):
        for j, n in enumerate(names):
            pair = data[n]
            errs, secs = [], []
            for seed in range(seeds):
                t = time.perf_counter()
                r = pearl(pair.matches[:, :2], pair.matches[:, 2:], model=model, seed=seed, **{**base, param: v})
                secs.append(time.perf_counter() - t)
                errs.append(100.0 * misclassification(r.labels, pair.labels))
            E[i, j], S[i, j] = np.mean(errs), np.mean(secs)
        print(f"  {param}={v}: mean {E[i].mean():.2f}% median {np.median(E[i]):.2f}% {S[i].mean():.3f} s", flush=True)
    best, cv, chosen = cross_validate(E)
    return dict(model=model, base=base, param=param, values=values, seeds=seeds, per_scene=E.tolist(),
                seconds=S.tolist(), chosen_in_sample=values[best], in_sample_mean=float(E[best].mean()),
                in_sample_median=float(np.median(E[best])), cv=cv.tolist(), cv_mean=float(cv.mean()),
                cv_median=float(np.median(cv)), chosen_per_held_out_scene={n: values[c] for n, c in zip(names, chosen)},
                scenes=names, loadavg=os.getloadavg())


def compare_configs(model, data, configs, seeds):
    """Leave-one-scene-out choice among whole configurations (pearl keyword sets, ``{}`` = the
    defaults): for each held-out scene the configuration with the lowest mean error on the others."""
    names = list(data)
    first = data[names[0]]
    pearl(first.matches[:, :2], first.matches[:, 2:], model=model, seed=99, n_proposals=20)  # compile
    E = np.zeros((len(configs), len(names)))
    S = np.zeros_like(E)
    for i, cfg in enumerate(configs):
        for j, n in enumerate(names):
            pair = data[n]
            errs, secs = [], []
            for seed in range(seeds):
                t = time.perf_counter()
                r = pearl(pair.matches[:, :2], pair.matches[:, 2:], model=model, seed=seed, **cfg)
                secs.append(time.perf_counter() - t)
                errs.append(100.0 * misclassification(r.labels, pair.labels))
            E[i, j], S[i, j] = np.mean(errs), np.mean(secs)
        print(f"  {json.dumps(cfg)}: mean {E[i].mean():.2f}% median {np.median(E[i]):.2f}% {S[i].mean():.3f} s/scene",
              flush=True)
    best, cv, chosen = cross_validate(E)
    lines = ["| configuration | mean % | median % | s/scene |", "|---|---|---|---|"]
    lines += [f"| `{json.dumps(c)}` | {E[i].mean():.2f} | {np.median(E[i]):.2f} | {S[i].mean():.3f} |"
              for i, c in enumerate(configs)]
    tab = "\n".join(lines)
    return dict(model=model, configs=configs, seeds=seeds, per_scene=E.tolist(), seconds=S.tolist(), scenes=names,
                chosen_in_sample=configs[best], in_sample_mean=float(E[best].mean()),
                in_sample_median=float(np.median(E[best])), cv=cv.tolist(), cv_mean=float(cv.mean()),
                cv_median=float(np.median(cv)), chosen_per_held_out_scene={n: configs[c] for n, c in zip(names, chosen)},
                loadavg=os.getloadavg(), table_markdown=tab)


def defaults_only(model, data, seeds, tseeds, tag, load0):
    """Misclassification at pearl's defaults and the interleaved timing against OpenCV."""
    names = list(data)
    first = data[names[0]]
    pearl(first.matches[:, :2], first.matches[:, 2:], model=model, seed=99, n_proposals=20)  # compile
    err = {}
    for n in names:
        pair = data[n]
        err[n] = float(np.mean([100.0 * misclassification(
            pearl(pair.matches[:, :2], pair.matches[:, 2:], model=model, seed=s).labels, pair.labels)
            for s in range(seeds)]))
    tim = timing(model, data, {}, tseeds)
    load1 = os.getloadavg()
    lines = ["| scene | N | PEARL % (defaults) | PEARL s | OpenCV s | ratio | PEARL CPU s | OpenCV CPU s | CPU ratio |",
             "|---|---|---|---|---|---|---|---|---|"]
    for n in names:
        t = tim[n]
        lines.append(f"| {n} | {len(data[n].labels)} | {err[n]:.2f} | {t['pearl']:.3f} | {t['opencv']:.3f} | "
                     f"{t['ratio']:.1f} | {t['pearl_cpu']:.3f} | {t['opencv_cpu']:.3f} | {t['ratio_cpu']:.1f} |")
    ratios = [tim[n]["ratio"] for n in names]
    cratios = [tim[n]["ratio_cpu"] for n in names]
    sp, so = sum(tim[n]["pearl"] for n in names), sum(tim[n]["opencv"] for n in names)
    cp, co = sum(tim[n]["pearl_cpu"] for n in names), sum(tim[n]["opencv_cpu"] for n in names)
    lines.append(f"| **mean** | | **{np.mean(list(err.values())):.2f}** | {sp / len(names):.3f} | "
                 f"{so / len(names):.3f} | {np.median(ratios):.1f} (median), {sp / so:.1f} (total) | "
                 f"{cp / len(names):.3f} | {co / len(names):.3f} | {np.median(cratios):.1f} (median), "
                 f"{cp / co:.1f} (total) |")
    tab = "\n".join(lines)
    print(tab)
    out = dict(model=model, seeds=seeds, timing_seeds=tseeds, misclassification=err,
               mean=float(np.mean(list(err.values()))), median=float(np.median(list(err.values()))),
               timing=tim, median_ratio=float(np.median(ratios)), total_ratio=sp / so,
               median_ratio_cpu=float(np.median(cratios)), total_ratio_cpu=cp / co,
               loadavg_before=load0, loadavg_after=load1, table_markdown=tab)
    fn = RESULTS / f"adelaide_cv_{tag}_defaults.json"
    fn.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {fn} (load average {load0} -> {load1})")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=("homography", "fundamental"), required=True)
    ap.add_argument("--seeds", type=int, default=3, help="seeds per scene and configuration")
    ap.add_argument("--timing-seeds", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="3 scenes, 4 configurations, 1 seed")
    ap.add_argument("--report-only", action="store_true", help="reuse the saved grid rows")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--sweep", default=None, help="PARAM=V1,V2,...: leave-one-scene-out over one more parameter, "
                                                  "the others at the saved grid's in-sample choice")
    ap.add_argument("--sweep-seeds", type=int, default=10)
    ap.add_argument("--defaults-only", action="store_true",
                    help="no grid: misclassification at pearl's defaults (--seeds per scene) and the timing "
                         "against OpenCV; writes adelaide_cv_<model>_defaults.json")
    ap.add_argument("--configs", default=None,
                    help="JSON list of pearl keyword sets ({} = defaults): leave-one-scene-out choice among them "
                         "(--sweep-seeds seeds); writes adelaide_cv_<model>_configs_<name>.json")
    ap.add_argument("--configs-name", default="compare")
    args = ap.parse_args()
    seeds = 1 if args.quick else args.seeds
    data = scenes(args.model, args.quick)
    names = list(data)
    configs = grid(args.model, args.quick)
    tag = f"{args.model}{'_quick' if args.quick else ''}"
    raw = RESULTS / f"adelaide_cv_{tag}_rows.json"
    if args.configs:
        res = compare_configs(args.model, data, json.loads(args.configs), args.sweep_seeds)
        fn = RESULTS / f"adelaide_cv_{tag}_configs_{args.configs_name}.json"
        fn.write_text(json.dumps(res, indent=1) + "\n")
        print(res["table_markdown"])
        print(f"chosen {res['chosen_in_sample']}: in-sample mean {res['in_sample_mean']:.2f}% (median "
              f"{res['in_sample_median']:.2f}%), CV mean {res['cv_mean']:.2f}% (median {res['cv_median']:.2f}%); wrote {fn}")
        return
    if args.sweep:
        param, vals = args.sweep.split("=")
        base = json.loads((RESULTS / f"adelaide_cv_{tag}.json").read_text())["chosen_in_sample"]
        base = {k: v for k, v in base.items() if k != param}
        values = [int(v) if v.lstrip("-").isdigit() else float(v) for v in vals.split(",")]
        res = sweep(args.model, data, base, param, values, args.sweep_seeds)
        fn = RESULTS / f"adelaide_cv_{tag}_sweep_{param}.json"
        fn.write_text(json.dumps(res, indent=1) + "\n")
        print(f"{param}: chosen {res['chosen_in_sample']} in-sample mean {res['in_sample_mean']:.2f}% "
              f"(median {res['in_sample_median']:.2f}%), CV mean {res['cv_mean']:.2f}% (median {res['cv_median']:.2f}%); "
              f"wrote {fn}")
        return
    load0 = os.getloadavg()
    if args.defaults_only:
        defaults_only(args.model, data, seeds, 1 if args.quick else args.timing_seeds, tag, load0)
        return
    if args.report_only and raw.exists():
        rows = json.loads(raw.read_text())["rows"]
    else:
        # warm up the compiled kernels
        first = data[names[0]]
        pearl(first.matches[:, :2], first.matches[:, 2:], model=args.model, seed=99, n_proposals=20)
        t0 = time.perf_counter()
        RESULTS.mkdir(parents=True, exist_ok=True)

        def save(rows):
            raw.write_text(json.dumps(dict(configs=configs[:rows[-1]["config"] + 1], seeds=seeds, rows=rows,
                                           wall_seconds=time.perf_counter() - t0)) + "\n")

        rows = run_grid(args.model, data, configs, seeds, json.loads(raw.read_text()) if raw.exists() else None, save)
        save(rows)
    E = per_scene_means(rows, len(configs), names)
    best, cv, chosen = cross_validate(E)
    peer_res = peer(args.model, data, seeds)
    tseeds = 1 if args.quick else args.timing_seeds
    tim = timing(args.model, data, configs[best], tseeds)
    load1 = os.getloadavg()
    lines = [f"| scene | N | GT models | in-sample % | CV % (config chosen without the scene) | "
             f"OpenCV seq. USAC_MAGSAC % | PEARL s | OpenCV s | ratio |", "|---|---|---|---|---|---|---|---|---|"]
    for j, n in enumerate(names):
        t = tim[n]
        lines.append(f"| {n} | {len(data[n].labels)} | {int(data[n].labels.max())} | {E[best, j]:.2f} | {cv[j]:.2f} "
                     f"({'same' if chosen[j] == best else configs[chosen[j]]}) | {peer_res[n]['error']:.2f} | "
                     f"{t['pearl']:.3f} | {t['opencv']:.3f} | {t['ratio']:.1f} |")
    ratios = [tim[n]["ratio"] for n in names]
    lines.append(f"| **mean** | | | **{E[best].mean():.2f}** | **{cv.mean():.2f}** | "
                 f"{np.mean([peer_res[n]['error'] for n in names]):.2f} | "
                 f"{np.mean([tim[n]['pearl'] for n in names]):.3f} | {np.mean([tim[n]['opencv'] for n in names]):.3f} | "
                 f"{np.median(ratios):.1f} (median) |")
    lines.append(f"| **median** | | | {np.median(E[best]):.2f} | {np.median(cv):.2f} | "
                 f"{np.median([peer_res[n]['error'] for n in names]):.2f} | | | |")
    for a, v in ANCHORS[args.model]:
        lines.append(f"| anchor (19 pairs, published): {a} | | | {v} | | | | | |")
    tab = "\n".join(lines)
    print(f"\nchosen on all scenes: {configs[best]} ({seeds} seeds per scene and configuration, "
          f"{len(configs)} configurations)\n")
    print(tab)
    figs = [] if (args.quick or args.no_figures) else figures(args.model, data, configs[best])
    out = dict(model=args.model, seeds=seeds, timing_seeds=tseeds, configs=configs, chosen_in_sample=configs[best],
               chosen_per_held_out_scene={n: configs[c] for n, c in zip(names, chosen)},
               in_sample={n: float(E[best, j]) for j, n in enumerate(names)},
               cross_validated={n: float(cv[j]) for j, n in enumerate(names)},
               in_sample_mean=float(E[best].mean()), in_sample_median=float(np.median(E[best])),
               cv_mean=float(cv.mean()), cv_median=float(np.median(cv)), per_config_mean=E.mean(axis=1).tolist(),
               opencv=peer_res, timing=tim, loadavg_before=load0, loadavg_after=load1, anchors=ANCHORS[args.model],
               table_markdown=tab, figures=figs)
    fn = RESULTS / f"adelaide_cv_{tag}.json"
    fn.write_text(json.dumps(out, indent=1, ensure_ascii=False) + "\n")
    print(f"wrote {fn} (load average {load0} -> {load1})")


if __name__ == "__main__":
    main()
