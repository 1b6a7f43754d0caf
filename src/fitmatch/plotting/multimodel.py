"""Figures for multi-model fitting: matches coloured by model, energy against time."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _figure(figsize):
    """A matplotlib Figure with an Agg canvas (no pyplot: no global state, fast import)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def plot_labels(src, dst, labels, out, image_a=None, image_b=None, title: str | None = None,
                dpi: int = 90) -> Path:
    """Save a PNG of both images side by side with each match's points coloured by model
    (outliers, label -1, as small grey crosses).

    Parameters
    ----------
    src, dst : ndarray (N, 2)
    labels : ndarray (N,) of int, -1 = outlier
    out : path of the PNG
    image_a, image_b : path or array, optional
        Background images (read with matplotlib); without them the points are drawn on white.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> p = plot_labels(np.zeros((2, 2)), np.ones((2, 2)), np.array([0, -1]),
    ...                 os.path.join(tempfile.mkdtemp(), "x.png"))
    >>> p.exists()
    True
    """
    import matplotlib
    from matplotlib.image import imread

    src, dst, labels = np.asarray(src), np.asarray(dst), np.asarray(labels)
    fig = _figure((11, 4.4))
    axes = fig.subplots(1, 2)
    cmap = matplotlib.colormaps["tab10"]
    for ax, pts, img in ((axes[0], src, image_a), (axes[1], dst, image_b)):
        if img is not None:
            arr = imread(str(img)) if isinstance(img, (str, Path)) else img
            ax.imshow(arr)
        else:
            ax.invert_yaxis()
            ax.set_aspect("equal")
        out_m = labels < 0
        ax.scatter(pts[out_m, 0], pts[out_m, 1], s=6, c="0.6", marker="x", linewidths=0.6, label="outlier")
        for k in np.unique(labels[~out_m]):
            m = labels == k
            ax.scatter(pts[m, 0], pts[m, 1], s=9, color=cmap(int(k) % 10), label=f"model {k}")
        ax.set_xticks([])
        ax.set_yticks([])
    axes[1].legend(loc="lower right", fontsize=7, markerscale=1.5)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out


def plot_energy(curves, out, title: str | None = None) -> Path:
    """Save a PNG of energy against time for one or more runs.

    Parameters
    ----------
    curves : list of (label, times (S,), energies (S,))
    out : path of the PNG

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> p = plot_energy([("run", np.array([0., 1.]), np.array([5., 3.]))],
    ...                 os.path.join(tempfile.mkdtemp(), "e.png"))
    >>> p.exists()
    True
    """
    fig = _figure((5.5, 3.6))
    ax = fig.subplots()
    for name, t, e in curves:
        ax.plot(np.asarray(t), np.asarray(e), marker=".", label=name, lw=1)
    ax.set_xlabel("seconds")
    ax.set_ylabel("energy (data + smooth + label)")
    if title:
        ax.set_title(title, fontsize=10)
    if len(curves) <= 12:
        ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    return out
