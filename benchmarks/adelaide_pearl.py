"""PEARL on the 11 shipped AdelaideRMF homography scenes: misclassification and time.

Per scene: mean / median misclassification (Progressive-X's definition, see
fitmatch.evaluation.misclassification) and seconds per scene over seeded runs
(seeds 0..runs-1), with PEARL's documented defaults; side by side with the anchor
(Progressive-X's AdelaideRMF notebook, one run per scene, on these 11 scenes:
4.63 % mean / 2.30 % median, ~0.08 s per scene). Ablations on the same scenes: no
smoothness, no label cost, 100 / 2000 proposals (500 is the default). Figures: matches
coloured by model (seed 0), energy against time (seeds 0-4).

    PYTHONPATH=src python benchmarks/adelaide_pearl.py [--quick] [--runs 50] [--ablation-runs 10]
    # or one configuration per process, then the table from the saved parts:
    PYTHONPATH=src python benchmarks/adelaide_pearl.py --configs main --runs 50
    PYTHONPATH=src python benchmarks/adelaide_pearl.py --configs no_smooth,no_label,p100,p2000 --ablation-runs 5
    PYTHONPATH=src python benchmarks/adelaide_pearl.py --table-only
    # before/after of the engine's compiled kernels, same scenes and seeds, interleaved:
    PYTHONPATH=src python benchmarks/adelaide_pearl.py --timing --runs 5
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from fitmatch.algorithms import pearl as P
from fitmatch.datasets.image_pairs import ADELAIDE_SCENES, adelaide
from fitmatch.evaluation.misclassification import misclassification

RESULTS = Path(__file__).resolve().parent / "results"
PARTS = RESULTS / "adelaide_pearl_parts"
ANCHOR = {"name": "Progressive-X (NAPSAC, T=4 px, 1 run/scene)", "mean": 4.63, "median": 2.30, "seconds": 0.08}


def configs():
    d = dict(threshold=P.DEFAULT_THRESHOLD, label_cost=P.DEFAULT_LABEL_COST, smoothness=P.DEFAULT_SMOOTHNESS,
             n_proposals=P.DEFAULT_N_PROPOSALS)
    return {"main": ("PEARL (defaults)", d),
            "no_smooth": ("no smoothness (λ=0)", {**d, "smoothness": 0.0}),
            "no_label": ("no label cost (β=0)", {**d, "label_cost": 0.0}),
            "p100": ("100 proposals", {**d, "n_proposals": 100}),
            "p2000": ("2000 proposals", {**d, "n_proposals": 2000})}


def run_config(cfg, scenes, runs, keep_trace=False):
    per = {}
    for name, pair in scenes.items():
        src, dst = pair.matches[:, :2], pair.matches[:, 2:]
        errs, secs, nmod, traces = [], [], [], []
        labels0 = None
        for seed in range(runs):
            t = time.perf_counter()
            r = P.pearl(src, dst, seed=seed, **cfg)
            secs.append(time.perf_counter() - t)
            errs.append(100.0 * misclassification(r.labels, pair.labels))
            nmod.append(len(r.models))
            if keep_trace and seed < 5:
                traces.append((r.times.tolist(), r.energy_trace.sum(axis=1).tolist()))
            if seed == 0:
                labels0 = r.labels.tolist()
        per[name] = dict(mean=float(np.mean(errs)), median=float(np.median(errs)), std=float(np.std(errs)),
                         seconds=float(np.mean(secs)), models_mean=float(np.mean(nmod)),
                         gt_models=int(pair.labels.max()), n=int(len(pair.labels)), errors=errs, seconds_all=secs,
                         models=nmod, traces=traces, labels_seed0=labels0)
        print(f"  {name:16s} mean {per[name]['mean']:6.2f}% median {per[name]['median']:6.2f}% "
              f"{per[name]['seconds']:.2f} s models {per[name]['models_mean']:.1f} (GT {per[name]['gt_models']})",
              flush=True)
    return per


def summary(per):
    means = [v["mean"] for v in per.values()]
    meds = [v["median"] for v in per.values()]
    return dict(mean_of_means=float(np.mean(means)), median_of_means=float(np.median(means)),
                mean_of_medians=float(np.mean(meds)), median_of_medians=float(np.median(meds)),
                seconds=float(np.mean([v["seconds"] for v in per.values()])))


def figures(per, tag):
    from fitmatch.plotting.multimodel import plot_labels

    paths = []
    for name, v in per.items():
        pair = adelaide(name)
        lab = np.asarray(v["labels_seed0"])
        nm = len(np.unique(lab[lab >= 0]))
        paths.append(plot_labels(pair.matches[:, :2], pair.matches[:, 2:], lab,
                                 RESULTS / f"adelaide_{name}_labels.png", pair.image_a, pair.image_b,
                                 title=f"{name}: {nm} models (GT {v['gt_models']}), "
                                       f"misclassification {v['errors'][0]:.2f}% (seed 0, {tag})", dpi=50))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(per)
    cols = 4
    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.8 * rows), squeeze=False)
    for ax, name in zip(axes.ravel(), names):
        for t, e in per[name]["traces"]:
            ax.plot(t, e, marker=".", lw=1)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("s", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    fig.suptitle(f"PEARL energy (data + smooth + label) vs time, seeds 0-4, {tag}", fontsize=10)
    fig.tight_layout()
    p = RESULTS / "adelaide_energy_vs_time.png"
    fig.savefig(p, dpi=70)
    plt.close(fig)
    paths.append(p)
    return paths


def table(parts, quick):
    cf = configs()
    main = parts["main"]
    names = list(main["per_scene"])
    abl = [k for k in cf if k != "main" and k in parts]
    head = "| scene | N | GT models | PEARL mean % | PEARL median % | models (mean) | s/scene | " + \
           " | ".join(f"{cf[a][0]} mean %" for a in abl) + " |"
    lines = [head, "|" + "---|" * (7 + len(abl))]
    for name in names:
        v = main["per_scene"][name]
        lines.append(f"| {name} | {v['n']} | {v['gt_models']} | {v['mean']:.2f} | {v['median']:.2f} | "
                     f"{v['models_mean']:.1f} | {v['seconds']:.2f} | " +
                     " | ".join(f"{parts[a]['per_scene'][name]['mean']:.2f}" for a in abl) + " |")
    s = main["summary"]
    lines.append(f"| **mean over scenes** | | | **{s['mean_of_means']:.2f}** | {s['mean_of_medians']:.2f} | | "
                 f"{s['seconds']:.2f} | " + " | ".join(f"{parts[a]['summary']['mean_of_means']:.2f}" for a in abl) + " |")
    lines.append(f"| **median over scenes** | | | **{s['median_of_means']:.2f}** | {s['median_of_medians']:.2f} | | | " +
                 " | ".join(f"{parts[a]['summary']['median_of_means']:.2f}" for a in abl) + " |")
    lines.append("| s/scene (mean) | | | | | | | " + " | ".join(f"{parts[a]['summary']['seconds']:.2f}" for a in abl) + " |")
    lines.append("| runs per scene | | | " + f"{main['runs']} | | | | " + " | ".join(f"{parts[a]['runs']}" for a in abl) + " |")
    if not quick:
        lines.append(f"| anchor: {ANCHOR['name']} | | | {ANCHOR['mean']:.2f} | {ANCHOR['median']:.2f} (median over scenes) | "
                     f"| ~{ANCHOR['seconds']} | |")
    return "\n".join(lines)


def timing(scenes, runs, quick=False):
    """PEARL defaults with the engine's numpy move construction (before) and the compiled
    kernels (after, ``graphcut._COMPILED``), interleaved per seed; writes adelaide_pearl_timing.json."""
    from fitmatch.engines import graphcut as G

    cfg = configs()["main"][1]
    first = next(iter(scenes.values()))
    for flag in (False, True):  # compile / warm up both paths
        G._COMPILED = flag
        P.pearl(first.matches[:, :2], first.matches[:, 2:], seed=123, **cfg)
    per = {}
    for name, pair in scenes.items():
        src, dst = pair.matches[:, :2], pair.matches[:, 2:]
        rec = {"before": ([], []), "after": ([], [])}
        same = True
        for seed in range(runs):
            got = {}
            for key, flag in (("before", False), ("after", True)):
                G._COMPILED = flag
                t = time.perf_counter()
                r = P.pearl(src, dst, seed=seed, **cfg)
                rec[key][0].append(time.perf_counter() - t)
                rec[key][1].append(100.0 * misclassification(r.labels, pair.labels))
                got[key] = (r.labels, r.energy)
            same &= bool(np.array_equal(got["before"][0], got["after"][0])) and \
                abs(got["before"][1] - got["after"][1]) <= 1e-9 * max(1.0, abs(got["before"][1]))
        per[name] = {k: dict(seconds=float(np.mean(v[0])), seconds_all=v[0], mean=float(np.mean(v[1])),
                             median=float(np.median(v[1])), errors=v[1]) for k, v in rec.items()}
        per[name]["identical"] = same
        b, a = per[name]["before"], per[name]["after"]
        print(f"  {name:16s} before {b['seconds']:.3f} s  after {a['seconds']:.3f} s  "
              f"x{b['seconds'] / a['seconds']:.2f}  mean err {b['mean']:.2f}% / {a['mean']:.2f}%  "
              f"identical {same}", flush=True)
    G._COMPILED = True
    summ = {k: dict(seconds=float(np.mean([v[k]["seconds"] for v in per.values()])),
                    mean_of_means=float(np.mean([v[k]["mean"] for v in per.values()])),
                    median_of_means=float(np.median([v[k]["mean"] for v in per.values()])))
            for k in ("before", "after")}
    lines = ["| scene | before s/scene | after s/scene | speed-up | before mean % | after mean % | identical |",
             "|---|---|---|---|---|---|---|"]
    for name, v in per.items():
        lines.append(f"| {name} | {v['before']['seconds']:.3f} | {v['after']['seconds']:.3f} | "
                     f"{v['before']['seconds'] / v['after']['seconds']:.2f} | {v['before']['mean']:.2f} | "
                     f"{v['after']['mean']:.2f} | {v['identical']} |")
    b, a = summ["before"], summ["after"]
    lines.append(f"| **mean** | {b['seconds']:.3f} | {a['seconds']:.3f} | {b['seconds'] / a['seconds']:.2f} | "
                 f"{b['mean_of_means']:.2f} | {a['mean_of_means']:.2f} | |")
    lines.append(f"| **median over scenes** | | | | {b['median_of_means']:.2f} | {a['median_of_means']:.2f} | |")
    tab = "\n".join(lines)
    print()
    print(tab)
    fn = RESULTS / ("adelaide_pearl_timing_quick.json" if quick else "adelaide_pearl_timing.json")
    fn.write_text(json.dumps({"runs": runs, "config": cfg, "table_markdown": tab, "summary": summ,
                              "per_scene": per}, indent=1) + "\n")
    print(f"wrote {fn}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 scenes, 3 runs, ablations 2 runs, no figures")
    ap.add_argument("--runs", type=int, default=50, help="runs per scene of the main configuration")
    ap.add_argument("--ablation-runs", type=int, default=None, help="default: min(runs, 10)")
    ap.add_argument("--configs", default="main,no_smooth,no_label,p100,p2000")
    ap.add_argument("--table-only", action="store_true", help="only build the table/figures from saved parts")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--timing", action="store_true",
                    help="before/after of the engine's compiled kernels (PEARL defaults, --runs seeds)")
    args = ap.parse_args()
    names = ("barrsmith", "nese", "johnssona") if args.quick else ADELAIDE_SCENES
    runs = 3 if args.quick else args.runs
    abl_runs = 2 if args.quick else (args.ablation_runs or min(args.runs, 10))
    if args.timing:
        timing({n: adelaide(n) for n in names}, runs, quick=args.quick)
        return
    cf = configs()
    pdir = PARTS / ("quick" if args.quick else "full")
    pdir.mkdir(parents=True, exist_ok=True)
    if not args.table_only:
        scenes = {n: adelaide(n) for n in names}
        for key in args.configs.split(","):
            label, cfg = cf[key]
            nr = runs if key == "main" else abl_runs
            print(f"[{label}] {nr} runs/scene", flush=True)
            t0 = time.perf_counter()
            per = run_config(cfg, scenes, nr, keep_trace=(key == "main"))
            part = dict(key=key, label=label, config=cfg, runs=nr, per_scene=per, summary=summary(per),
                        wall_seconds=time.perf_counter() - t0)
            (pdir / f"{key}.json").write_text(json.dumps(part) + "\n")
            s = part["summary"]
            print(f"[{label}] mean {s['mean_of_means']:.2f}% median {s['median_of_means']:.2f}% "
                  f"{s['seconds']:.3f} s/scene ({part['wall_seconds']:.0f} s)", flush=True)
    parts = {k: json.loads((pdir / f"{k}.json").read_text()) for k in cf if (pdir / f"{k}.json").exists()}
    if "main" not in parts:
        print("main configuration not run yet: no table")
        return
    tab = table(parts, args.quick)
    print()
    print(tab)
    figs = [] if (args.no_figures or args.quick) else figures(parts["main"]["per_scene"], cf["main"][0])
    out = {"anchor": ANCHOR, "quick": args.quick, "table_markdown": tab,
           "figures": [str(p.relative_to(RESULTS.parent.parent)) for p in figs],
           "results": {k: {kk: (vv if kk != "per_scene" else
                                {n: {a: b for a, b in d.items() if a not in ("traces", "labels_seed0")}
                                 for n, d in vv.items()})
                           for kk, vv in p.items()} for k, p in parts.items()}}
    RESULTS.mkdir(parents=True, exist_ok=True)
    fn = RESULTS / ("adelaide_pearl_quick.json" if args.quick else "adelaide_pearl.json")
    fn.write_text(json.dumps(out, indent=1, ensure_ascii=False) + "\n")
    print(f"wrote {fn}")


if __name__ == "__main__":
    main()
