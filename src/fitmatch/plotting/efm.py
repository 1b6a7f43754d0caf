"""Figures of the fit-&-match work: ROC scatter (Fig. 5a), energy histograms (Fig. 5b) and energy
against time (Fig. 6). matplotlib, Agg backend. Matches on the images (Figs. 7/8):
:func:`fitmatch.plotting.matches.plot_matches`."""

from __future__ import annotations

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_roc_scatter(efm_points, sbr_curve, out=None, title="ROC: EFM runs vs SBR matching"):
    """Fig. 5a: TPR against FPR of EFM runs coloured by final energy, with the SBR curve.

    Parameters
    ----------
    efm_points : list of (FPR, TPR, energy)
        One point per EFM run.
    sbr_curve : list of (ratio, FPR, TPR)
        The ratio-test (SBR) matching curve; every sixth ratio is annotated.
    out : str or Path, optional
        Write a PNG there.
    title : str

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> fig = plot_roc_scatter([(0.1, 0.8, 5.0), (0.2, 0.9, 4.0)], [(0.6, 0.05, 0.5), (0.8, 0.2, 0.7)])
    >>> fig.axes[0].get_xlabel()
    'false positive rate'
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    if sbr_curve:
        s = np.array(sbr_curve, float)
        ax.plot(s[:, 1], s[:, 2], "k.-", label="SBR matching (numbers: ratio)")
        for r, x, y in s[:: max(1, len(s) // 6)]:
            ax.annotate(f"{r:.2f}", (x, y), fontsize=7)
    if efm_points:
        e = np.array(efm_points, float)
        sc = ax.scatter(e[:, 0], e[:, 1], c=e[:, 2], cmap="jet", s=18, label="EFM runs")
        fig.colorbar(sc, ax=ax, label="final energy")
    ax.set_xlabel("false positive rate")
    ax.set_ylabel("true positive rate")
    ax.set_title(title)
    ax.legend(loc="lower right")
    if out is not None:
        fig.savefig(out, dpi=90, bbox_inches="tight")
    return fig


def plot_energy_histograms(energies_by_size: dict, out=None):
    """Fig. 5b: histograms of final energies for each initial proposal count |L|.

    Examples
    --------
    >>> fig = plot_energy_histograms({10: [5.0, 6.0, 5.5], 100: [4.0, 4.5]})
    >>> [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    ['|L|=10', '|L|=100']
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    cmap = plt.get_cmap("coolwarm_r")
    keys = sorted(energies_by_size)
    allv = np.concatenate([np.asarray(energies_by_size[k], float) for k in keys])
    bins = np.linspace(allv.min(), allv.max() + 1e-9, 20)
    for i, k in enumerate(keys):
        ax.hist(energies_by_size[k], bins=bins, alpha=0.5, color=cmap(i / max(1, len(keys) - 1)), label=f"|L|={k}")
    ax.set_xlabel("final energy")
    ax.set_ylabel("runs")
    ax.legend()
    if out is not None:
        fig.savefig(out, dpi=90, bbox_inches="tight")
    return fig


def plot_energy_time(traces: dict, out=None):
    """Fig. 6: energy against time; ``traces`` maps a label to a list of energy traces, each a
    list of ``{"seconds": ..., "energy": ...}`` steps.

    Examples
    --------
    >>> fig = plot_energy_time({"EFM2": [[{"seconds": 0.0, "energy": 9.0}, {"seconds": 1.0, "energy": 7.0}]]})
    >>> fig.axes[0].get_xlabel()
    'time (s)'
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    cmap = plt.get_cmap("tab10")
    for i, (k, runs) in enumerate(traces.items()):
        for j, tr in enumerate(runs):
            t = [s["seconds"] for s in tr]
            e = [s["energy"] for s in tr]
            ax.plot(t, e, "-", color=cmap(i % 10), alpha=0.5, label=str(k) if j == 0 else None)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("energy")
    ax.legend()
    if out is not None:
        fig.savefig(out, dpi=90, bbox_inches="tight")
    return fig
