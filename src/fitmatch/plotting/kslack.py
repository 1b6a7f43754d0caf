"""Figures for K-slack: line panels (Figs. 1-3), match plots, K sweeps (Fig. 5), mosaics (Fig. 6)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def line_panels(x, y, panels, path, eps=None, truth=None):
    """One panel per K: data, the first LP's line and its potential outliers O (circled, as
    Fig. 3), the final model (dashed) and all removed data (crosses).

    Parameters
    ----------
    x, y : ndarray (N,)
    panels : list of (title, first_w, first_O, result)
        ``first_w`` the first LP's (slope, intercept), ``first_O`` its potential outliers,
        ``result`` a KSlackResult.
    path : str or Path
    eps : float, optional
        Draws the +-eps band around the final model.
    truth : ndarray of bool, optional
        Planted outliers, drawn as hollow squares.
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4), squeeze=False)
    xs = np.linspace(x.min(), x.max(), 2)
    for ax, (title, w0, O, res) in zip(axes[0], panels):
        ax.plot(x, y, "k.", ms=5, label="data")
        if truth is not None:
            ax.plot(x[truth], y[truth], "s", mfc="none", mec="0.6", ms=7, label="planted outlier")
        ax.plot(xs, w0[0] * xs + w0[1], "b-", lw=1.2, label="first LP")
        ax.plot(x[O], y[O], "o", mfc="none", mec="r", ms=11, mew=1.3, label="O (first LP)")
        wf = res.model
        ax.plot(xs, wf[0] * xs + wf[1], "g--", lw=1.2, label="final model")
        if eps is not None:
            ax.fill_between(xs, wf[0] * xs + wf[1] - eps, wf[0] * xs + wf[1] + eps, color="g", alpha=0.12)
        rem = ~res.inliers
        ax.plot(x[rem], y[rem], "x", color="r", ms=5, label="removed (all rounds)")
        ax.set_title(f"{title}: |O|={len(O)}, removed {rem.sum()}, {res.n_lps} LPs", fontsize=9)
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def match_plot(src, dst, inliers, path, title="", truth=None):
    """Displacement vectors src -> dst: kept (green) and removed (red)."""
    fig, ax = plt.subplots(figsize=(6, 5))
    for mask, col, lab in ((inliers, "g", "kept"), (~inliers, "r", "removed")):
        if mask.any():
            ax.quiver(src[mask, 0], src[mask, 1], dst[mask, 0] - src[mask, 0], dst[mask, 1] - src[mask, 1],
                      color=col, angles="xy", scale_units="xy", scale=1, width=0.002, label=lab)
    if truth is not None:
        ax.plot(src[truth, 0], src[truth, 1], "s", mfc="none", mec="0.5", ms=4, label="planted outlier")
    ax.invert_yaxis()
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def k_sweep(records, path, title=""):
    """Fig. 5: CPU s, RMS on the kept data, % removed and #LPs against K/N (%).

    ``records``: dicts with keys ``name``, ``k_frac``, ``seconds``, ``rms``, ``removed_pct``, ``n_lps``.
    """
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    for name in sorted({r["name"] for r in records}):
        rs = sorted((r for r in records if r["name"] == name), key=lambda r: r["k_frac"])
        kx = [100 * r["k_frac"] for r in rs]
        for ax, key in zip(axes, ("seconds", "rms", "removed_pct", "n_lps")):
            ax.plot(kx, [r[key] for r in rs], "o-", ms=3, label=name)
    for ax, lab in zip(axes, ("CPU s", "RMS on kept data (px)", "% removed", "# LPs")):
        ax.set_xlabel("K (% of N)")
        ax.set_ylabel(lab)
    axes[0].set_yscale("log")
    axes[3].set_yscale("log")
    axes[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def mosaic(img_a, img_b, H, path, title="", max_side=600):
    """Fig. 6: image A (path or RGB array) warped by H into B's frame, blended with B."""
    from fitmatch.plotting.homography import mosaic as mosaic_array

    out = mosaic_array(img_a, img_b, H, max_side=max_side, fit=True)
    fig, ax = plt.subplots(figsize=(5, 5 * out.shape[0] / out.shape[1]))
    ax.imshow(out)
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
