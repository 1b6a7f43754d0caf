"""Figures for K-slack: line panels (Figs. 1-3), match plots, K sweeps (Fig. 5), mosaics (Fig. 6)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def line_panels(x, y, panels, path, eps=None, truth=None, *, xlabel: str = "x", ylabel: str = "y"):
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
    xlabel, ylabel : str
        Axis labels (with units where the data have them).

    Examples
    --------
    >>> import tempfile, os
    >>> import fitmatch
    >>> rng = np.random.default_rng(0); x = rng.uniform(0, 1, 30); y = 2 * x + 1 + rng.uniform(-.03, .03, 30)
    >>> out = np.arange(30) < 5; y[out] += 1.0
    >>> res = fitmatch.kslack(fitmatch.LineFit(x, y, eps=0.05), k=5)
    >>> p = os.path.join(tempfile.mkdtemp(), "l.png")
    >>> line_panels(x, y, [("K=5", res.model, np.flatnonzero(~res.inliers), res)], p, eps=0.05, truth=out)
    >>> os.path.exists(p)
    True
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(max(4.2 * len(panels), 8), 4.4), squeeze=False)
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
            ax.fill_between(xs, wf[0] * xs + wf[1] - eps, wf[0] * xs + wf[1] + eps, color="g", alpha=0.12,
                            label="final model ± eps")
        rem = ~res.inliers
        ax.plot(x[rem], y[rem], "x", color="r", ms=5, label="removed (all rounds)")
        ax.set_title(f"{title}: |O|={len(O)}, removed {rem.sum()}, {res.n_lps} LPs", fontsize=9)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 7), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def match_plot(src, dst, inliers, path, title="", truth=None, *, image_a=None, image_b=None,
               max_outliers: int = 300):
    """Matches kept and removed by K-slack, written as a PNG.

    With both images: the pair side by side, kept matches (green) over a faint layer of the
    removed ones (red, at most ``max_outliers``). Without images: displacement arrows
    ``src -> dst`` in image 1's frame, removed (faint red) under kept (green).

    Parameters
    ----------
    src, dst : ndarray (N, 2)
        Matched points in image 1 and image 2 (px).
    inliers : ndarray (N,) of bool
        Kept matches (``KSlackResult.inliers``).
    path : str or Path
        The PNG written.
    title : str
    truth : ndarray (N,) of bool, optional
        Planted outliers, marked with hollow squares (arrow plot only).
    image_a, image_b : path or ndarray, optional
        The two images.
    max_outliers : int
        Removed matches drawn at most on the image pair.

    Examples
    --------
    >>> import tempfile, os
    >>> rng = np.random.default_rng(0); src = rng.uniform(0, 100, (20, 2))
    >>> keep = np.arange(20) > 3
    >>> p = os.path.join(tempfile.mkdtemp(), "m.png")
    >>> match_plot(src, src + 5, keep, p, title="kept 16 of 20")
    >>> os.path.exists(p)
    True
    """
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    inliers = np.asarray(inliers, bool)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if image_a is not None and image_b is not None:
        from fitmatch.plotting.matches import plot_matches

        pair = np.repeat(np.arange(len(src))[:, None], 2, axis=1)
        fig = plot_matches(image_a, image_b, src, dst, pair, np.where(inliers, 0, -1), title=title,
                           max_lines=None, colors=["lime"], alpha=0.8, grey=False, points=False,
                           max_outliers=max_outliers, label_names=["kept"], outlier_name="removed")
        fig.savefig(path, dpi=80, bbox_inches="tight")
        plt.close(fig)
        return
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    n_keep, n_rem = int(inliers.sum()), int((~inliers).sum())
    for mask, col, lab, a, z in ((~inliers, "r", f"removed ({n_rem})", 0.35, 1),
                                 (inliers, "g", f"kept ({n_keep})", 0.9, 2)):
        if mask.any():
            ax.quiver(src[mask, 0], src[mask, 1], dst[mask, 0] - src[mask, 0], dst[mask, 1] - src[mask, 1],
                      color=col, angles="xy", scale_units="xy", scale=1, width=0.002, alpha=a, zorder=z,
                      label=lab)
    if truth is not None:
        ax.plot(src[truth, 0], src[truth, 1], "s", mfc="none", mec="0.4", ms=4,
                label=f"planted outlier ({int(np.sum(truth))})")
    ax.invert_yaxis()
    ax.set_aspect("equal")
    ax.set_xlabel("x (px, image 1)")
    ax.set_ylabel("y (px, image 1)")
    ax.legend(fontsize=8, loc="lower right", framealpha=0.85)
    ax.set_title(title or "match displacements src -> dst", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def k_sweep(records, path, title=""):
    """Fig. 5: CPU s, RMS on the kept data, % removed and #LPs against K/N (%).

    ``records``: dicts with keys ``name``, ``k_frac``, ``seconds``, ``rms``, ``removed_pct``, ``n_lps``.

    Examples
    --------
    >>> import tempfile, os
    >>> recs = [{"name": "a", "k_frac": f, "seconds": 1 / f, "rms": 1.0, "removed_pct": 30, "n_lps": 2}
    ...         for f in (0.1, 1.0)]
    >>> p = os.path.join(tempfile.mkdtemp(), "k.png"); k_sweep(recs, p); os.path.exists(p)
    True
    """
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    for name in sorted({r["name"] for r in records}):
        rs = sorted((r for r in records if r["name"] == name), key=lambda r: r["k_frac"])
        kx = [100 * r["k_frac"] for r in rs]
        for ax, key in zip(axes, ("seconds", "rms", "removed_pct", "n_lps")):
            ax.plot(kx, [r[key] for r in rs], "o-", ms=3, label=name)
    for ax, lab in zip(axes, ("CPU time (s)", "RMS on kept data (px)", "removed (% of N)", "LPs solved")):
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
    """Fig. 6: image A (path or RGB array) warped by H into B's frame, blended with B, with
    pixel axes in B's frame and both outlines (:func:`fitmatch.plotting.homography.show_mosaic`).

    Examples
    --------
    >>> import tempfile, os
    >>> img = np.zeros((40, 60), np.uint8); img[10:30, 20:40] = 255
    >>> p = os.path.join(tempfile.mkdtemp(), "m.png"); mosaic(img, img, np.eye(3), p); os.path.exists(p)
    True
    """
    from fitmatch.plotting.homography import mosaic_frame, show_mosaic

    out, _ = mosaic_frame(img_a, img_b, H, max_side=max_side, fit=True)
    fig, ax = plt.subplots(figsize=(6, 6 * out.shape[0] / out.shape[1] + 0.6))
    show_mosaic(ax, img_a, img_b, H, max_side=max_side, fit=True, title=title)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
