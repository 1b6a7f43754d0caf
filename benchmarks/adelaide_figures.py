"""Per-scene figures of PEARL on AdelaideRMF: the matches coloured by model over the image pair
(red crosses: outliers), for homographies (11 AdelaideRMF-H scenes) and fundamental matrices
(11 AdelaideRMF-F pairs), at pearl's defaults and seed 0; prints the misclassification per scene.

    PYTHONPATH=src python benchmarks/adelaide_figures.py --model homography
    PYTHONPATH=src python benchmarks/adelaide_figures.py --model fundamental
    PYTHONPATH=src python benchmarks/adelaide_figures.py --model fundamental --scenes breadcube biscuit

Writes ``benchmarks/results/adelaide_{H,F}_<scene>_labels.png`` (the figures of
docs/guide/multi-model.md) and ``benchmarks/results/adelaide_figures_<model>.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from fitmatch.algorithms.pearl import pearl  # noqa: E402
from fitmatch.datasets.image_pairs import (ADELAIDE_F_SCENES, ADELAIDE_SCENES, adelaide,  # noqa: E402
                                           adelaide_fundamental)
from fitmatch.evaluation.misclassification import misclassification  # noqa: E402
from fitmatch.plotting.multimodel import plot_labels  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def draw(model: str, data: dict, cfg: dict, seed: int = 0) -> list[dict]:
    """One figure per scene of ``data`` (name -> labelled pair) with ``pearl(**cfg)``; a row per scene."""
    rows = []
    for name, pair in data.items():
        t = time.perf_counter()
        r = pearl(pair.matches[:, :2], pair.matches[:, 2:], model=model, seed=seed, **cfg)
        sec = time.perf_counter() - t
        err = 100.0 * misclassification(r.labels, pair.labels)
        what = "defaults" if not cfg else ", ".join(f"{k}={v}" for k, v in cfg.items())
        p = plot_labels(pair.matches[:, :2], pair.matches[:, 2:], r.labels,
                        RESULTS / f"adelaide_{model[0].upper()}_{name}_labels.png", pair.image_a, pair.image_b,
                        title=f"{name} ({model}): {len(r.models)} models (GT {int(pair.labels.max())}), "
                              f"misclassification {err:.1f}% (seed {seed}, {what})", dpi=50)
        rows.append(dict(scene=name, n_matches=len(pair.labels), n_models=len(r.models),
                         gt_models=int(pair.labels.max()), misclassification=err, seconds=sec,
                         figure=str(Path(p).relative_to(RESULTS.parent.parent))))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=("homography", "fundamental"), required=True)
    ap.add_argument("--scenes", nargs="*", default=None, help="scene names (default: all shipped scenes)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    names = args.scenes or (ADELAIDE_SCENES if args.model == "homography" else ADELAIDE_F_SCENES)
    load = adelaide if args.model == "homography" else adelaide_fundamental
    load0 = os.getloadavg()
    rows = draw(args.model, {n: load(n) for n in names}, {}, args.seed)
    print("| scene | N | models (GT) | misclassification % | s | figure |\n|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} | {r['n_matches']} | {r['n_models']} ({r['gt_models']}) | "
              f"{r['misclassification']:.2f} | {r['seconds']:.2f} | {r['figure']} |")
    out = RESULTS / f"adelaide_figures_{args.model}.json"
    if args.scenes is None:
        out.write_text(json.dumps(dict(model=args.model, seed=args.seed, rows=rows, loadavg_before=load0,
                                       loadavg_after=os.getloadavg()), indent=1) + "\n")
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
