"""PEARL on the 11 shipped AdelaideRMF homography scenes: misclassification and time.

Per scene: mean / median misclassification (Progressive-X's definition, see
fitmatch.evaluation.misclassification) and seconds per scene over seeded runs
(seeds 0..runs-1), with PEARL's documented defaults; side by side with the anchor
(Progressive-X's AdelaideRMF notebook, one run per scene, on these 11 scenes:
4.63 % mean / 2.30 % median, ~0.08 s per scene). Ablations on the same scenes: no
smoothness, no label cost, 100 / 500 / 2000 proposals. Figures: matches coloured by model
(seed 0), energy against time.

    PYTHONPATH=src python benchmarks/adelaide_pearl.py [--quick] [--runs 50] [--ablation-runs 10]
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
ANCHOR = {"name": "Progressive-X (NAPSAC, T=4 px, 1 run/scene)", "mean": 4.63, "median": 2.30, "seconds": 0.08}


def configs():
    d = dict(threshold=P.DEFAULT_THRESHOLD, label_cost=P.DEFAULT_LABEL_COST, smoothness=P.DEFAULT_SMOOTHNESS,
             n_proposals=P.DEFAULT_N_PROPOSALS)
    out = {"pearl (defaults)": d,
           "no smoothness (λ=0)": {**d, "smoothness": 0.0},
           "no label cost (β=0)": {**d, "label_cost": 0.0}}
    for n in (100, 500, 2000):
        if n != d["n_proposals"]:
            out[f"{n} proposals"] = {**d, "n_proposals": n}
    return out


def run_config(cfg, scenes, runs, keep_trace=False):
    per = {}
    for name, pair in scenes.items():
        src, dst = pair.matches[:, :2], pair.matches[:, 2:]
        errs, secs, nmod, traces = [], [], [], []
        for seed in range(runs):
            t = time.perf_counter()
            r = P.pearl(src, dst, seed=seed, **cfg)
            secs.append(time.perf_counter() - t)
            errs.append(100.0 * misclassification(r.labels, pair.labels))
            nmod.append(len(r.models))
            if keep_trace and seed < 5:
                traces.append((r.times.tolist(), r.energy_trace.sum(axis=1).tolist()))
            if seed == 0:
                first = r
        per[name] = dict(mean=float(np.mean(errs)), median=float(np.median(errs)), std=float(np.std(errs)),
                         seconds=float(np.mean(secs)), models_mean=float(np.mean(nmod)),
                         gt_models=int(pair.labels.max()), errors=errs, traces=traces, _first=first)
    return per


def summary(per):
    means = [v["mean"] for v in per.values()]
    meds = [v["median"] for v in per.values()]
    return dict(mean_of_means=float(np.mean(means)), median_of_means=float(np.median(means)),
                mean_of_medians=float(np.mean(meds)), median_of_medians=float(np.median(meds)),
                seconds=float(np.mean([v["seconds"] for v in per.values()])))


def figures(per, scenes, tag):
    from fitmatch.plotting.multimodel import plot_energy, plot_labels

    paths = []
    for name, v in per.items():
        pair, r = scenes[name], v["_first"]
        paths.append(plot_labels(pair.matches[:, :2], pair.matches[:, 2:], r.labels,
                                 RESULTS / f"adelaide_{name}_labels.png", pair.image_a, pair.image_b,
                                 title=f"{name}: {len(r.models)} models (GT {v['gt_models']}), "
                                       f"misclassification {v['errors'][0]:.2f}% (seed 0, {tag})", dpi=60))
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
    fig.suptitle(f"PEARL energy vs time (seeds 0-4, {tag})", fontsize=10)
    fig.tight_layout()
    p = RESULTS / "adelaide_energy_vs_time.png"
    fig.savefig(p, dpi=70)
    plt.close(fig)
    paths.append(p)
    del plot_energy
    return paths


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 scenes, 3 runs, ablations 2 runs")
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--ablation-runs", type=int, default=None, help="default: min(runs, 10)")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    names = ("barrsmith", "nese", "johnssona") if args.quick else ADELAIDE_SCENES
    runs = 3 if args.quick else args.runs
    abl_runs = 2 if args.quick else (args.ablation_runs or min(args.runs, 10))
    scenes = {n: adelaide(n) for n in names}
    cfgs = configs()
    results = {}
    t_all = time.perf_counter()
    for i, (cname, cfg) in enumerate(cfgs.items()):
        nr = runs if i == 0 else abl_runs
        t0 = time.perf_counter()
        per = run_config(cfg, scenes, nr, keep_trace=(i == 0))
        results[cname] = dict(config=cfg, runs=nr, per_scene=per, summary=summary(per))
        s = results[cname]["summary"]
        print(f"[{cname}] {nr} runs/scene: mean {s['mean_of_means']:.2f}% median {s['median_of_means']:.2f}% "
              f"{s['seconds']:.3f} s/scene ({time.perf_counter() - t0:.0f} s)", flush=True)
    main_name = next(iter(cfgs))
    main_per = results[main_name]["per_scene"]
    # table
    abl = list(cfgs)[1:]
    head = f"| scene | N | GT models | PEARL mean % | PEARL median % | models | s/scene | " + \
           " | ".join(f"{a} mean %" for a in abl) + " |"
    lines = [head, "|" + "---|" * (7 + len(abl))]
    for name in names:
        v = main_per[name]
        lines.append(f"| {name} | {len(scenes[name].labels)} | {v['gt_models']} | {v['mean']:.2f} | {v['median']:.2f} | "
                     f"{v['models_mean']:.1f} | {v['seconds']:.2f} | " +
                     " | ".join(f"{results[a]['per_scene'][name]['mean']:.2f}" for a in abl) + " |")
    s = results[main_name]["summary"]
    lines.append(f"| **mean over scenes** | | | **{s['mean_of_means']:.2f}** | {s['mean_of_medians']:.2f} | | "
                 f"{s['seconds']:.2f} | " + " | ".join(f"{results[a]['summary']['mean_of_means']:.2f}" for a in abl) + " |")
    lines.append(f"| **median over scenes** | | | **{s['median_of_means']:.2f}** | {s['median_of_medians']:.2f} | | | " +
                 " | ".join(f"{results[a]['summary']['median_of_means']:.2f}" for a in abl) + " |")
    if not args.quick:
        lines.append(f"| anchor: {ANCHOR['name']} | | | {ANCHOR['mean']:.2f} | | | ~{ANCHOR['seconds']} | |")
    table = "\n".join(lines)
    print()
    print(table)
    print(f"\nruns/scene: main {runs}, ablations {abl_runs}; total {time.perf_counter() - t_all:.0f} s")
    figs = [] if args.no_figures else figures(main_per, scenes, main_name)
    out = {"anchor": ANCHOR, "quick": args.quick, "runs": runs, "ablation_runs": abl_runs, "table_markdown": table,
           "figures": [str(p.relative_to(RESULTS.parent.parent)) for p in figs]}
    out["results"] = {c: dict(config=r["config"], runs=r["runs"], summary=r["summary"],
                              per_scene={n: {k: v for k, v in d.items() if not k.startswith("_") and k != "traces"}
                                         for n, d in r["per_scene"].items()})
                      for c, r in results.items()}
    RESULTS.mkdir(parents=True, exist_ok=True)
    fn = RESULTS / ("adelaide_pearl_quick.json" if args.quick else "adelaide_pearl.json")
    fn.write_text(json.dumps(out, indent=1, ensure_ascii=False) + "\n")
    print(f"wrote {fn}")


if __name__ == "__main__":
    main()
