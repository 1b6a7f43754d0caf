"""The two-view match figure shared by every area: images side by side, matches as lines."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _rgb(img) -> np.ndarray:
    """RGB uint8 array of a path (colour if readable as such) or a grey / colour array."""
    import cv2

    from fitmatch.features import load_gray

    if isinstance(img, (str, Path)):
        arr = cv2.imread(str(img), cv2.IMREAD_COLOR)
        if arr is None:
            return np.dstack([load_gray(img)] * 3)
        return cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
    arr = np.asarray(img)
    if arr.ndim == 2:
        return np.dstack([arr] * 3).astype(np.uint8)
    return arr[..., :3].astype(np.uint8)


def _canvas(image_a, image_b, xy_a, xy_b, grey: bool):
    """The side-by-side canvas, imshow keywords and the x offset of image B."""
    if image_a is None or image_b is None:  # no images: blank canvases covering the points
        ext_a = np.ceil(xy_a.max(axis=0) + 10).astype(int) if len(xy_a) else np.array([100, 100])
        ext_b = np.ceil(xy_b.max(axis=0) + 10).astype(int) if len(xy_b) else np.array([100, 100])
        a = np.full((ext_a[1], ext_a[0], 3), 255, np.uint8)
        b = np.full((ext_b[1], ext_b[0], 3), 255, np.uint8)
        fill, kw = 255, {}
    elif grey:
        from fitmatch.features import load_gray

        a, b = load_gray(image_a), load_gray(image_b)
        fill, kw = 0, {"cmap": "gray"}
    else:
        a, b = _rgb(image_a), _rgb(image_b)
        fill, kw = 255, {}
    h = max(a.shape[0], b.shape[0])
    canvas = np.full((h, a.shape[1] + b.shape[1]) + a.shape[2:], fill, np.uint8)
    canvas[: a.shape[0], : a.shape[1]] = a
    canvas[: b.shape[0], a.shape[1]:] = b
    return canvas, kw, a.shape[1]


def plot_matches(image_a, image_b, xy1, xy2, matches, labels=None, title="", out=None, max_lines=400, ax=None,
                 *, colors=None, alpha: float = 0.7, grey: bool = True, points: bool = True,
                 max_outliers: int = 300):
    """Images side by side (A left, B right) with matches drawn as lines coloured by label.

    Parameters
    ----------
    image_a, image_b : ndarray (grey or colour) or path, or None
        With either one None, blank white canvases covering the points are drawn instead.
    xy1, xy2 : ndarray (n1, 2), (n2, 2)
        Feature positions in image A and image B (pixels).
    matches : ndarray (k, 2) int
        ``(i, j)``: feature ``xy1[i]`` matched to ``xy2[j]``.
    labels : ndarray (k,) int, optional
        Model of each match (default all 0); ``-1`` marks an outlier: outliers are drawn
        first, thin and red, at most ``max_outliers`` of them (the first ones).
    title : str
    out : path, optional
        Write a PNG there (dpi 80, tight box).
    max_lines : int or None
        Draw at most this many non-outlier matches, a random subset (seed 0); None: all.
    ax : matplotlib Axes, optional
        Draw into it (default: a new figure sized to the canvas).
    colors : sequence of matplotlib colours, optional
        Colour of label ``k`` is ``colors[k % len(colors)]`` (default: the tab10 colour map).
    alpha : float
        Opacity of the non-outlier lines.
    grey : bool
        Show the images in grey on a black background (default) or in colour on white.
    points : bool
        Also mark both ends of every match, coloured by label.
    max_outliers : int
        Outlier lines drawn at most.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import numpy as np
    >>> a = np.zeros((20, 30), np.uint8); xy = np.array([[1., 2.], [5., 6.]])
    >>> fig = plot_matches(a, a, xy, xy, np.array([[0, 0], [1, 1]]), labels=[0, -1], title="two")
    >>> ax = fig.axes[0]
    >>> ax.get_title(), len(ax.lines), ax.lines[0].get_color()
    ('two', 4, 'red')
    """
    plt = _plt()
    xy1, xy2 = np.asarray(xy1, float).reshape(-1, 2), np.asarray(xy2, float).reshape(-1, 2)
    m = np.asarray(matches, int).reshape(-1, 2)
    lab = np.zeros(len(m), int) if labels is None else np.asarray(labels, int).reshape(-1)
    pa, pb = xy1[m[:, 0]], xy2[m[:, 1]]
    canvas, kw, off = _canvas(image_a, image_b, pa, pb, grey)
    h = canvas.shape[0]
    if ax is None:
        fig, ax = plt.subplots(figsize=(12, 12 * h / canvas.shape[1] + 0.5))
    else:
        fig = ax.figure
    ax.imshow(canvas, **kw)
    if colors is None:
        cmap = plt.get_cmap("tab10")

        def colour(k):
            return cmap(k % 10)
    else:
        def colour(k):
            return colors[k % len(colors)]
    for i in np.flatnonzero(lab < 0)[:max_outliers]:
        ax.plot([pa[i, 0], pb[i, 0] + off], [pa[i, 1], pb[i, 1]], "-", color="red", lw=0.3, alpha=0.5)
    sel = np.flatnonzero(lab >= 0)
    if max_lines is not None and len(sel) > max_lines:
        sel = sel[np.random.default_rng(0).choice(len(sel), max_lines, replace=False)]
    for i in sel:
        ax.plot([pa[i, 0], pb[i, 0] + off], [pa[i, 1], pb[i, 1]], "-", lw=0.5, color=colour(lab[i]), alpha=alpha)
    if points:
        for k in np.unique(lab[lab >= 0]):
            s = lab == k
            ax.plot(pa[s, 0], pa[s, 1], ".", ms=2, color=colour(k))
            ax.plot(pb[s, 0] + off, pb[s, 1], ".", ms=2, color=colour(k))
    ax.set_title(title)
    ax.set_axis_off()
    if out is not None:
        from pathlib import Path

        Path(out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=80, bbox_inches="tight")
    return fig
