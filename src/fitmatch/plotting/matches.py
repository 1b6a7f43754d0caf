"""The two-view match figure shared by every area: images side by side, matches as lines.

Both images are drawn on one canvas (image 1 left, image 2 right) with pixel axes: the tick
labels of the right half are image 2's own x coordinates. Outliers form a faint red layer under
the inliers; a legend gives the count of each kind.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: opacity and width of the faint outlier layer under the inlier lines
OUTLIER_ALPHA = 0.35
OUTLIER_WIDTH = 0.5


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def as_rgb(img) -> np.ndarray:
    """RGB uint8 array of a path (colour if readable as such) or a grey / colour array.

    Examples
    --------
    >>> as_rgb(np.zeros((4, 5), np.uint8)).shape
    (4, 5, 3)
    """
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
    """The side-by-side canvas, imshow keywords, the x offset of image B and both image sizes."""
    if image_a is None or image_b is None:  # no images: blank canvases covering the points
        ext_a = np.ceil(xy_a.max(axis=0) + 10).astype(int) if len(xy_a) else np.array([100, 100])
        ext_b = np.ceil(xy_b.max(axis=0) + 10).astype(int) if len(xy_b) else np.array([100, 100])
        a = np.full((max(ext_a[1], 1), max(ext_a[0], 1), 3), 255, np.uint8)
        b = np.full((max(ext_b[1], 1), max(ext_b[0], 1), 3), 255, np.uint8)
        fill, kw = 255, {}
    elif grey:
        from fitmatch.features import load_gray

        a, b = load_gray(image_a), load_gray(image_b)
        fill, kw = 0, {"cmap": "gray"}
    else:
        a, b = as_rgb(image_a), as_rgb(image_b)
        fill, kw = 255, {}
    h = max(a.shape[0], b.shape[0])
    canvas = np.full((h, a.shape[1] + b.shape[1]) + a.shape[2:], fill, np.uint8)
    canvas[: a.shape[0], : a.shape[1]] = a
    canvas[: b.shape[0], a.shape[1]:] = b
    return canvas, kw, a.shape[1], a.shape[:2], b.shape[:2]


def pair_axes(ax, offset: int, size_a, size_b) -> None:
    """Label a side-by-side canvas in pixels: x ticks of the right half in image 2's own
    coordinates, a thin frame around each image, and "image 1" / "image 2" above them.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> fig, ax = plt.subplots(); _ = ax.imshow(np.zeros((10, 30)))
    >>> pair_axes(ax, 20, (10, 20), (8, 10))
    >>> ax.get_xlabel(), ax.xaxis.get_major_formatter()(25, 0)
    ('x (px): image 1 | image 2', '5')
    >>> plt.close(fig)
    """
    from matplotlib.patches import Rectangle
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    ticks = []
    for x0, (_, w) in ((0, size_a), (offset, size_b)):  # each image's own round numbers
        t = MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]).tick_values(0, w)
        ticks += [x0 + v for v in t if 0 <= v < w - 0.04 * w or (x0 and 0 <= v <= w)]
    ax.set_xticks(ticks)
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x - offset if x >= offset else x:g}"))
    ax.set_xlabel("x (px): image 1 | image 2")
    ax.set_ylabel("y (px)")
    for x0, (h, w), name in ((0, size_a, "image 1"), (offset, size_b, "image 2")):
        ax.add_patch(Rectangle((x0 - 0.5, -0.5), w, h, fill=False, lw=0.6, ec="0.5"))
        ax.text(x0 + 0.01 * w, 0.015 * h, name, ha="left", va="top", fontsize=8,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8})
    ax.tick_params(labelsize=7)


def plot_matches(image_a, image_b, xy1, xy2, matches, labels=None, title="", out=None, max_lines=400, ax=None,
                 *, colors=None, alpha: float = 0.7, grey: bool = True, points: bool = True,
                 max_outliers: int = 300, label_names=None, outlier_name: str = "outlier",
                 legend: bool = True):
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
        first, thin, faint and red, at most ``max_outliers`` of them (the first ones).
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
    label_names : sequence of str, optional
        Legend name of label ``k`` (default ``"model k"``, or ``"inlier"`` when every
        non-outlier has label 0).
    outlier_name : str
        Legend name of the matches labelled -1.
    legend : bool
        Draw the legend (count of matches per label and of outliers).

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import numpy as np
    >>> a = np.zeros((20, 30), np.uint8); xy = np.array([[1., 2.], [5., 6.]])
    >>> fig = plot_matches(a, a, xy, xy, np.array([[0, 0], [1, 1]]), labels=[0, -1], title="two")
    >>> ax = fig.axes[0]
    >>> ax.get_title(), ax.get_ylabel(), [t.get_text() for t in ax.get_legend().get_texts()]
    ('two', 'y (px)', ['inlier (1)', 'outlier (1)'])
    """
    plt = _plt()
    from matplotlib.lines import Line2D

    xy1, xy2 = np.asarray(xy1, float).reshape(-1, 2), np.asarray(xy2, float).reshape(-1, 2)
    m = np.asarray(matches, int).reshape(-1, 2)
    lab = np.zeros(len(m), int) if labels is None else np.asarray(labels, int).reshape(-1)
    pa, pb = xy1[m[:, 0]], xy2[m[:, 1]]
    canvas, kw, off, size_a, size_b = _canvas(image_a, image_b, pa, pb, grey)
    h = canvas.shape[0]
    if ax is None:
        fig, ax = plt.subplots(figsize=(12, 12 * h / canvas.shape[1] + 1.0))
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
    outl = np.flatnonzero(lab < 0)
    for i in outl[:max_outliers]:
        ax.plot([pa[i, 0], pb[i, 0] + off], [pa[i, 1], pb[i, 1]], "-", color="red", lw=OUTLIER_WIDTH,
                alpha=OUTLIER_ALPHA)
    sel = np.flatnonzero(lab >= 0)
    if max_lines is not None and len(sel) > max_lines:
        sel = sel[np.random.default_rng(0).choice(len(sel), max_lines, replace=False)]
    for i in sel:
        ax.plot([pa[i, 0], pb[i, 0] + off], [pa[i, 1], pb[i, 1]], "-", lw=0.6, color=colour(lab[i]), alpha=alpha)
    kinds = np.unique(lab[lab >= 0])
    if points:
        for k in kinds:
            s = lab == k
            ax.plot(pa[s, 0], pa[s, 1], ".", ms=2, color=colour(k))
            ax.plot(pb[s, 0] + off, pb[s, 1], ".", ms=2, color=colour(k))
    ax.set_xlim(-0.5, canvas.shape[1] - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    pair_axes(ax, off, size_a, size_b)
    if legend and len(lab):
        handles = []
        for k in kinds:
            name = (label_names[k] if label_names is not None and k < len(label_names)
                    else "inlier" if len(kinds) == 1 and k == 0 else f"model {k}")
            n = int((lab == k).sum())
            shown = min(n, max_lines) if max_lines is not None and len(kinds) == 1 else n
            handles.append(Line2D([], [], color=colour(k), lw=1.5,
                                  label=f"{name} ({n})" if shown == n else f"{name} ({shown} of {n} drawn)"))
        if len(outl):
            drawn = min(len(outl), max_outliers)
            handles.append(Line2D([], [], color="red", lw=1.0, alpha=0.6,
                                  label=f"{outlier_name} ({len(outl)})" if drawn == len(outl)
                                  else f"{outlier_name} ({drawn} of {len(outl)} drawn)"))
        ax.legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.85)
    ax.set_title(title)
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=80, bbox_inches="tight")
    return fig
