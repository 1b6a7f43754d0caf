"""``fitmatch demo``: both methods on data it generates itself (no downloads).

1. The 2-D line example of Figs. 1-3 (N = 38, 35% outliers, eps = 0.05): panels for
   K = 1, 5 and N with the first LP's potential outliers circled.
2. A synthetic homography (N = 300, 20% outliers, eps = 2 px): K-slack with K = 10% and
   K = N, and the robust pipeline :func:`fitmatch.find_homography`.
3. Multi-model fitting: PEARL on three planted planes with gross outliers.
4. Joint fitting & matching: EFM against second-best-ratio matching on a synthetic pair
   with repetitive texture (many true matches that the ratio test rejects).
"""

from __future__ import annotations

import time
from pathlib import Path

import click
import numpy as np


def fig1_line_data(seed: int = 0, n: int = 38, outlier_frac: float = 0.35, eps: float = 0.05):
    """Line data in the spirit of Figs. 1-3: inliers within 0.8 eps of y = 0.6 x + 0.2 on
    [0, 1], outliers uniform in the unit box but more than 3 eps off the line.

    Returns
    -------
    x, y : ndarray (n,)
    outlier : ndarray of bool (n,)

    Examples
    --------
    >>> x, y, out = fig1_line_data()
    >>> len(x), int(out.sum())
    (38, 13)
    """
    rng = np.random.default_rng(seed)
    n_out = int(round(outlier_frac * n))
    x = rng.uniform(0, 1, n)
    y = 0.6 * x + 0.2 + rng.uniform(-0.8 * eps, 0.8 * eps, n)
    out = np.zeros(n, dtype=bool)
    out[rng.choice(n, n_out, replace=False)] = True
    for i in np.flatnonzero(out):
        while True:
            yi = rng.uniform(0, 1)
            if abs(yi - (0.6 * x[i] + 0.2)) > 3 * eps:
                y[i] = yi
                break
    return x, y, out


def synthetic_homography(seed: int = 0, n: int = 300, outlier_frac: float = 0.2, noise: float = 1.0):
    """Matches between two 640x480 views related by a fixed H; outliers displaced 20-200 px.

    Examples
    --------
    >>> src, dst, out, H = synthetic_homography(n=20)
    >>> src.shape, dst.shape, int(out.sum()), float(H[2, 2])
    ((20, 2), (20, 2), 4, 1.0)
    """
    from fitmatch.geometry.homography import apply_homography

    rng = np.random.default_rng(seed)
    H = np.array([[0.92, 0.12, 25.0], [-0.07, 1.03, 12.0], [2.0e-4, -1.0e-4, 1.0]])
    src = np.c_[rng.uniform(0, 640, n), rng.uniform(0, 480, n)]
    dst = apply_homography(H, src) + rng.uniform(-noise, noise, (n, 2))
    out = np.zeros(n, dtype=bool)
    out[rng.choice(n, int(round(outlier_frac * n)), replace=False)] = True
    ang = rng.uniform(0, 2 * np.pi, out.sum())
    dst[out] += rng.uniform(20, 200, out.sum())[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    return src, dst, out, H


def run_demo(out_dir: Path, seed: int = 0):
    """Run both demo parts, write the PNGs, return the summary rows."""
    import fitmatch
    from fitmatch.geometry.homography import transfer_error
    from fitmatch.plotting.kslack import line_panels, match_plot

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    eps = 0.05
    x, y, truth = fig1_line_data(seed, eps=eps)
    prob = fitmatch.LineFit(x, y, eps)
    panels = []
    for label, k in (("K=1 (1-slack)", 1), ("K=5", 5), ("K=N (L1)", "all")):
        t = time.perf_counter()
        res = fitmatch.kslack(prob, k=k, keep_w=True)
        sec = time.perf_counter() - t
        first = res.rounds[0]
        panels.append((label, first.w, first.potential_outliers, res))
        rem = ~res.inliers
        rows.append(dict(case="line N=38", K=label, lps=res.n_lps, first_O=len(first.potential_outliers),
                         removed=int(rem.sum()), recall=(rem & truth).sum() / truth.sum(),
                         precision=(rem & truth).sum() / max(rem.sum(), 1), seconds=sec,
                         error=float(np.abs(res.model - [0.6, 0.2]).max())))
    line_panels(x, y, panels, out_dir / "line_k_panels.png", eps=eps, truth=truth)
    src, dst, truth_h, H = synthetic_homography(seed)
    hp = fitmatch.Homography(src, dst, 2.0)
    for label, k in (("K=10%", 0.1), ("K=N (L1)", "all")):
        t = time.perf_counter()
        res = fitmatch.kslack(hp, k=k)
        sec = time.perf_counter() - t
        rem = ~res.inliers
        grid = np.stack(np.meshgrid(np.linspace(0, 640, 9), np.linspace(0, 480, 7)), -1).reshape(-1, 2)
        from fitmatch.geometry.homography import apply_homography

        err = float(transfer_error(res.model, grid, apply_homography(H, grid)).max())
        rows.append(dict(case="homography N=300", K=label, lps=res.n_lps, first_O=len(res.rounds[0].potential_outliers),
                         removed=int(rem.sum()), recall=(rem & truth_h).sum() / truth_h.sum(),
                         precision=(rem & truth_h).sum() / max(rem.sum(), 1), seconds=sec, error=err))
        tag = "k10" if k == 0.1 else "kN"
        match_plot(src, dst, res.inliers, out_dir / f"homography_{tag}.png",
                   title=f"K-slack {label}: removed {rem.sum()} of {len(src)}, max grid error {err:.2f} px",
                   truth=truth_h)
    t = time.perf_counter()
    H_fh, mask, info = fitmatch.find_homography(src, dst, eps=2.0)
    sec = time.perf_counter() - t
    rem = ~mask
    err = float(transfer_error(H_fh, grid, apply_homography(H, grid)).max())
    rows.append(dict(case="homography N=300", K="find_homography", lps=info.n_lps,
                     first_O=0, removed=int(rem.sum()), recall=(rem & truth_h).sum() / truth_h.sum(),
                     precision=(rem & truth_h).sum() / max(rem.sum(), 1), seconds=sec, error=err))
    return rows


def run_multimodel_demo(out_dir: Path, seed: int = 0):
    """PEARL on planted planes and EFM vs ratio matching on a synthetic pair; returns rows."""
    import fitmatch
    from fitmatch.datasets.synthetic import synthetic_pair
    from fitmatch.datasets.synthetic import planted_planes
    from fitmatch.evaluation.misclassification import misclassification
    from fitmatch.evaluation.roc import roc_attributes
    from fitmatch.features import match_ratio
    from fitmatch.plotting.multimodel import plot_labels

    out_dir = Path(out_dir)
    rows = []
    src, dst, labels, Hs = planted_planes(seed)
    t = time.perf_counter()
    res = fitmatch.pearl(src, dst, seed=seed)
    sec = time.perf_counter() - t
    err = misclassification(res.labels, labels)
    rows.append(dict(case=f"{len(Hs)} planes + {int((labels == 0).sum())} outliers", method="PEARL",
                     models=len(res.models), quality=f"misclassified {100 * err:.1f}%", seconds=sec))
    plot_labels(src, dst, res.labels, out_dir / "pearl_planes.png",
                title=f"PEARL: {len(res.models)} models, misclassification {100 * err:.1f}%")
    f1, f2, H, gt = synthetic_pair(n=300, seed=seed, repeated=60)
    m = match_ratio(f1, f2, 0.8)
    roc = roc_attributes(m, gt, len(f1), len(f2))
    rows.append(dict(case=f"pair, {len(gt)} true matches", method="SBR 0.8", models=0,
                     quality=f"TPR {roc.TPR:.2f}, FP {roc.FP}", seconds=0.0))
    t = time.perf_counter()
    res = fitmatch.efm(f1, f2, threshold=2.0, seed=seed)
    sec = time.perf_counter() - t
    roc = roc_attributes(res.matches, gt, len(f1), len(f2))
    rows.append(dict(case=f"pair, {len(gt)} true matches", method="EFM2", models=len(res.models),
                     quality=f"TPR {roc.TPR:.2f}, FP {roc.FP}", seconds=sec))
    plot_labels(f1.xy[res.matches[:, 0]], f2.xy[res.matches[:, 1]], res.labels, out_dir / "efm_pair.png",
                title=f"EFM: {len(res.matches)} matches, TPR {roc.TPR:.2f}")
    return rows


@click.command()
@click.option("--out", "out_dir", default="fitmatch-demo", show_default=True, type=click.Path(file_okay=False),
              help="Folder for the PNGs.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the generated data.")
@click.option("--quiet", "-q", "quiet", is_flag=True, help="No progress messages on stderr (the tables still print).")
def demo(out_dir, seed, quiet):
    """Both methods on generated data: K-slack (line, homography), find_homography, PEARL, EFM."""
    from rich.console import Console
    from rich.table import Table

    from fitmatch.cli.common import Reporter
    from fitmatch.io import check_output_dir

    check_output_dir(out_dir, "--out")
    t = time.perf_counter()
    console = Console(width=120)
    rep = Reporter(quiet)
    rep.say("running K-slack on generated line and homography data ...")
    rows = run_demo(Path(out_dir), seed)
    table = Table(title="fitmatch demo: K-slack outlier removal")
    for col in ("case", "K", "#LPs", "|O| 1st LP", "removed", "outlier recall", "precision", "model error", "s"):
        table.add_column(col, justify="right" if col not in ("case", "K") else "left")
    for r in rows:
        table.add_row(r["case"], r["K"], str(r["lps"]), str(r["first_O"]), str(r["removed"]), f"{r['recall']:.2f}",
                      f"{r['precision']:.2f}", f"{r['error']:.3g}", f"{r['seconds']:.2f}")
    console.print(table)
    console.print("model error: line = max |w - (0.6, 0.2)|; homography = max transfer error (px) to the true H "
                  "on a 9x7 grid over image 1")
    rep.say("running PEARL and EFM on generated multi-plane matches and a synthetic feature pair ...")
    mm = run_multimodel_demo(Path(out_dir), seed)
    table = Table(title="fitmatch demo: multi-model fitting and joint fitting & matching")
    for col in ("data", "method", "models", "quality", "s"):
        table.add_column(col, justify="left" if col in ("data", "method", "quality") else "right")
    for r in mm:
        table.add_row(r["case"], r["method"], str(r["models"]), r["quality"], f"{r['seconds']:.2f}")
    console.print(table)
    console.print(f"PNGs in {out_dir}/: line_k_panels.png, homography_k10.png, homography_kN.png, "
                  f"pearl_planes.png, efm_pair.png ({time.perf_counter() - t:.1f} s)")
