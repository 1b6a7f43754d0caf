"""Figures 5a, 5b, 6 and 7/8 of Isack & Boykov on Oxford Graffiti (our data; the paper used
Merton College I for 5-6).

    PYTHONPATH=src python benchmarks/efm_figures.py [--pair 2] [--sizes 50 150 300] [--seeds 4]

Writes benchmarks/results/efm_fig5a.png, efm_fig5b.png, efm_fig6.png, efm_fig7_ef.png,
efm_fig7_efm.png and efm_figures.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from fitmatch.algorithms.efm import efm
from fitmatch.datasets.image_pairs import oxford_graf
from fitmatch.evaluation.ground_truth import ground_truth
from fitmatch.evaluation.roc import roc_attributes
from fitmatch.features import detect, match_ratio
from fitmatch.plotting.efm import plot_energy_histograms, plot_energy_time, plot_roc_scatter
from fitmatch.plotting.matches import plot_matches


def shrink_png(path, limit=300_000):
    """Re-save a PNG above ``limit`` bytes with a 256-colour palette (repository size rule)."""
    from PIL import Image

    path = Path(path)
    if path.stat().st_size > limit:
        Image.open(path).convert("RGB").quantize(256).save(path, optimize=True)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pair", type=int, default=2)
    ap.add_argument("--match-pair", type=int, default=3, help="pair drawn for Fig. 7/8")
    ap.add_argument("--sizes", type=int, nargs="*", default=[50, 150, 300])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--outdir", default="benchmarks/results")
    ap.add_argument("--label-cost", default=None,
                    help="efm(label_cost=...): a number or a rule name (support, n/50, ...); default: efm's")
    args = ap.parse_args(argv)
    beta = args.label_cost
    if beta is not None:
        try:
            beta = float(beta)
        except ValueError:
            pass
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)
    pair = oxford_graf(args.pair)
    f1, f2 = detect(pair.image_a), detect(pair.image_b)
    gt = ground_truth(f1, f2, [pair.H], threshold=2.0, n_restarts=3)
    sbr = []
    for r in np.linspace(0.5, 0.95, 10):
        roc = roc_attributes(match_ratio(f1, f2, float(r)), gt.matches, len(f1), len(f2))
        sbr.append((float(r), roc.FPR, roc.TPR))
    pts, energies, traces = [], {}, {}
    for L in args.sizes:
        for s in range(args.seeds):
            res = efm(f1, f2, seed=s, n_proposals=L, restarts=1, label_cost=beta)  # single runs, as the paper's Fig. 5/6
            roc = roc_attributes(res.matches, gt.matches, len(f1), len(f2))
            pts.append((roc.FPR, roc.TPR, res.energy))
            energies.setdefault(L, []).append(res.energy)
            traces.setdefault(f"|L|={L}", []).append(res.energy_trace)
            print(f"|L|={L} seed {s}: E={res.energy:.1f} TPR={roc.TPR:.3f} FPR={roc.FPR:.2e}", flush=True)
    plot_roc_scatter(pts, sbr, out=out / "efm_fig5a.png", title=f"graf 1->{args.pair}: EFM runs vs SBR")
    plot_energy_histograms(energies, out=out / "efm_fig5b.png")
    plot_energy_time({k: [[s for s in tr if s["step"] != "E2 of EFM1 result"] for tr in v]
                      for k, v in traces.items()}, out=out / "efm_fig6.png")
    mp = oxford_graf(args.match_pair)
    g1, g2 = detect(mp.image_a), detect(mp.image_b)
    ef = efm(g1, g2, variant="ef", sbr=0.8, seed=0, label_cost=beta)
    fm = efm(g1, g2, variant="efm2", seed=0, restarts=1, label_cost=beta)
    plot_matches(mp.image_a, mp.image_b, g1.xy, g2.xy, ef.matches, ef.labels,
                 title=f"EF (SBR 0.8): {len(ef.matches)} matches", out=out / "efm_fig7_ef.png", max_lines=300)
    plot_matches(mp.image_a, mp.image_b, g1.xy, g2.xy, fm.matches, fm.labels,
                 title=f"EFM: {len(fm.matches)} matches", out=out / "efm_fig7_efm.png", max_lines=300)
    for name in ("efm_fig7_ef.png", "efm_fig7_efm.png"):
        shrink_png(out / name)
    (out / "efm_figures.json").write_text(json.dumps(
        {"command": " ".join(sys.argv), "roc_points": pts, "sbr_curve": sbr,
         "final_energies": {str(k): v for k, v in energies.items()},
         "fig7": {"pair": args.match_pair, "ef_matches": len(ef.matches), "efm_matches": len(fm.matches)}},
        indent=1))
    print("wrote figures to", out)


if __name__ == "__main__":
    main()
