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
    (outliers, label -1, as a faint layer of small red crosses under them).

    Parameters
    ----------
    src, dst : ndarray (N, 2)
        Matched points in image 1 and image 2 (px).
    labels : ndarray (N,) of int
        Model of each match, -1 = outlier.
    out : str or Path
        The PNG written.
    image_a, image_b : path or array, optional
        Background images; without them the points are drawn on white.
    title : str, optional
    dpi : int

    Returns
    -------
    Path

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> p = plot_labels(np.zeros((2, 2)), np.ones((2, 2)), np.array([0, -1]),
    ...                 os.path.join(tempfile.mkdtemp(), "x.png"))
    >>> p.exists()
    True
    """
    src, dst, labels = np.asarray(src, float), np.asarray(dst, float), np.asarray(labels)
    fig = _figure((11, 4.8))
    label_axes(fig.subplots(1, 2), src, dst, labels, image_a, image_b)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out


def label_axes(axes, src, dst, labels, image_a=None, image_b=None) -> None:
    """Draw :func:`plot_labels`' two panels into ``axes`` (a pair of matplotlib Axes).

    Examples
    --------
    >>> fig = _figure((6, 3)); axes = fig.subplots(1, 2)
    >>> label_axes(axes, np.zeros((3, 2)), np.ones((3, 2)), np.array([0, 1, -1]))
    >>> axes[0].get_xlabel(), [t.get_text() for t in axes[1].get_legend().get_texts()]
    ('x (px)', ['outlier (1)', 'model 0 (1)', 'model 1 (1)'])
    """
    import matplotlib
    from matplotlib.image import imread

    cmap = matplotlib.colormaps["tab10"]
    out_m = labels < 0
    for ax, pts, img, name in ((axes[0], src, image_a, "image 1"), (axes[1], dst, image_b, "image 2")):
        if img is not None:
            arr = imread(str(img)) if isinstance(img, (str, Path)) else np.asarray(img)
            ax.imshow(arr, cmap="gray" if arr.ndim == 2 else None)
        else:
            ax.invert_yaxis()
            ax.set_aspect("equal")
        if out_m.any():
            ax.scatter(pts[out_m, 0], pts[out_m, 1], s=8, c="red", marker="x", linewidths=0.6, alpha=0.5,
                       label=f"outlier ({int(out_m.sum())})")
        for k in np.unique(labels[~out_m]):
            m = labels == k
            ax.scatter(pts[m, 0], pts[m, 1], s=10, color=cmap(int(k) % 10), edgecolors="white", linewidths=0.3,
                       label=f"model {k} ({int(m.sum())})")
        ax.set_xlabel("x (px)")
        ax.set_ylabel("y (px)")
        ax.set_title(name, fontsize=9)
        ax.tick_params(labelsize=7)
    axes[1].legend(loc="lower right", fontsize=7, markerscale=1.5, framealpha=0.85)


def plot_energy(curves, out, title: str | None = None) -> Path:
    """Save a PNG of energy against time for one or more runs.

    Parameters
    ----------
    curves : list of (label, times (S,), energies (S,))
        Times in seconds.
    out : str or Path
        The PNG written.
    title : str, optional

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
    ax.set_xlabel("time (s)")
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
