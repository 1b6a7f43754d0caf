"""Figures of the fit-&-match work: matches on the images (Figs. 7/8), ROC scatter (Fig. 5a),
energy histograms (Fig. 5b) and energy against time (Fig. 6). matplotlib, Agg backend."""

from __future__ import annotations

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_matches(image_a, image_b, xy1, xy2, matches, labels=None, title="", out=None, max_lines=400, ax=None):
    """Side-by-side images with matches drawn as lines coloured by model (Figs. 7/8).

    Parameters
    ----------
    image_a, image_b : ndarray (grey or BGR) or path
    xy1, xy2 : ndarray (n1, 2), (n2, 2)
    matches : ndarray (k, 2) int
    labels : ndarray (k,), optional
    out : path, optional
        Write a PNG there.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.zeros((20, 30), np.uint8); xy = np.array([[1., 2.], [5., 6.]])
    >>> fig = plot_matches(a, a, xy, xy, np.array([[0, 0], [1, 1]]))
    >>> fig.axes[0].get_title()
    ''
    """
    from fitmatch.features import load_gray

    plt = _plt()
    A, B = load_gray(image_a), load_gray(image_b)
    h = max(A.shape[0], B.shape[0])
    canvas = np.zeros((h, A.shape[1] + B.shape[1]), np.uint8)
    canvas[: A.shape[0], : A.shape[1]] = A
    canvas[: B.shape[0], A.shape[1]:] = B
    if ax is None:
        fig, ax = plt.subplots(figsize=(12, 12 * h / canvas.shape[1] + 0.5))
    else:
        fig = ax.figure
    ax.imshow(canvas, cmap="gray")
    m = np.asarray(matches, int).reshape(-1, 2)
    lab = np.zeros(len(m), int) if labels is None else np.asarray(labels, int)
    cmap = plt.get_cmap("tab10")
    sel = np.arange(len(m))
    if len(m) > max_lines:
        sel = np.random.default_rng(0).choice(len(m), max_lines, replace=False)
    for i in sel:
        p, q = xy1[m[i, 0]], xy2[m[i, 1]]
        ax.plot([p[0], q[0] + A.shape[1]], [p[1], q[1]], "-", lw=0.5, color=cmap(lab[i] % 10), alpha=0.7)
    for k in np.unique(lab):
        s = m[lab == k]
        ax.plot(xy1[s[:, 0], 0], xy1[s[:, 0], 1], ".", ms=2, color=cmap(k % 10))
        ax.plot(xy2[s[:, 1], 0] + A.shape[1], xy2[s[:, 1], 1], ".", ms=2, color=cmap(k % 10))
    ax.set_title(title)
    ax.set_axis_off()
    if out is not None:
        fig.savefig(out, dpi=80, bbox_inches="tight")
    return fig


def plot_roc_scatter(efm_points, sbr_curve, out=None, title="ROC: EFM runs vs SBR matching"):
    """Fig. 5a: TPR against FPR of EFM runs coloured by final energy, with the SBR curve.

    ``efm_points``: list of (FPR, TPR, energy); ``sbr_curve``: list of (ratio, FPR, TPR).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    if sbr_curve:
        s = np.array(sbr_curve, float)
        ax.plot(s[:, 1], s[:, 2], "k.-", label="SBR matching")
        for r, x, y in s[:: max(1, len(s) // 6)]:
            ax.annotate(f"{r:.2f}", (x, y), fontsize=7)
    if efm_points:
        e = np.array(efm_points, float)
        sc = ax.scatter(e[:, 0], e[:, 1], c=e[:, 2], cmap="jet", s=18, label="EFM runs")
        fig.colorbar(sc, ax=ax, label="final energy")
    ax.set_xlabel("FPR")
    ax.set_ylabel("TPR")
    ax.set_title(title)
    ax.legend(loc="lower right")
    if out is not None:
        fig.savefig(out, dpi=90, bbox_inches="tight")
    return fig


def plot_energy_histograms(energies_by_size: dict, out=None):
    """Fig. 5b: histograms of final energies for each initial proposal count |L|."""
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
    """Fig. 6: energy against time; ``traces`` maps a label to a list of energy traces."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    cmap = plt.get_cmap("tab10")
    for i, (k, runs) in enumerate(traces.items()):
        for j, tr in enumerate(runs):
            t = [s["seconds"] for s in tr]
            e = [s["energy"] for s in tr]
            ax.plot(t, e, "-", color=cmap(i % 10), alpha=0.5, label=str(k) if j == 0 else None)
    ax.set_xlabel("seconds")
    ax.set_ylabel("energy")
    ax.legend()
    if out is not None:
        fig.savefig(out, dpi=90, bbox_inches="tight")
    return fig
