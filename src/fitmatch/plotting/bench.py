"""Figures of benchmark results (tidy tables from :mod:`fitmatch.bench.runner`), matplotlib Agg.

Examples
--------
>>> import tempfile, pandas as pd
>>> from pathlib import Path
>>> df = pd.DataFrame({"label": ["a", "a", "b", "b"], "param.K": [1, 2, 1, 2], "rms": [1., .5, 2., 1.]})
>>> p = line_figure(df, "param.K", ["rms"], "label", "demo", Path(tempfile.mkdtemp()) / "f.png")
>>> p.stat().st_size > 1000
True
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def line_figure(df, x: str, ys: list[str], series: str, title: str, path: Path, logy: bool = False,
                dpi: int = 90) -> Path:
    """One panel per metric in ``ys``: mean over seeds (error bar = std) against ``x``, a line per
    value of ``series``."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(ys), figsize=(4.2 * len(ys), 3.4), squeeze=False)
    for ax, y in zip(axes[0], ys):
        if y not in df or x not in df:
            ax.text(0.5, 0.5, f"no column {y if y not in df else x!r}", ha="center", transform=ax.transAxes)
            continue
        for name, g in df.groupby(series, sort=True):
            g = g[np.isfinite(g[y].astype(float))]
            if g.empty:
                continue
            s = g.groupby(x)[y].agg(["mean", "std"]).sort_index()
            ax.errorbar(s.index.astype(float) if _numeric(s.index) else s.index.astype(str), s["mean"],
                        yerr=s["std"].fillna(0), marker="o", ms=3, capsize=2, label=str(name))
        ax.set_xlabel(x.removeprefix("param."))
        ax.set_ylabel(y)
        if logy:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def hist_figure(df, column: str, series: str, title: str, path: Path, dpi: int = 90) -> Path:
    """Histogram of ``column`` per value of ``series`` (overlaid)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.4))
    if column in df:
        vals = df[column].astype(float)
        finite = vals[np.isfinite(vals)]
        bins = np.histogram_bin_edges(finite, bins=20) if len(finite) else 10
        for name, g in df.groupby(series, sort=True):
            v = g[column].astype(float)
            ax.hist(v[np.isfinite(v)], bins=bins, alpha=0.6, label=str(name))
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, f"no column {column!r}", ha="center", transform=ax.transAxes)
    ax.set_xlabel(column)
    ax.set_ylabel("tasks")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return Path(path)


def _numeric(index) -> bool:
    try:
        index.astype(float)
        return True
    except (TypeError, ValueError):
        return False
