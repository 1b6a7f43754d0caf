"""Figures for two-view homographies: inlier matches and the mosaic.

Examples
--------
>>> import numpy as np
>>> from fitmatch.plotting.homography import mosaic
>>> img = np.zeros((40, 60), np.uint8); img[10:30, 20:40] = 255
>>> m = mosaic(img, img, np.eye(3))
>>> m.shape[:2], m.dtype.name
((40, 60), 'uint8')
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fitmatch.plotting.matches import as_rgb, plot_matches


def mosaic(img_a, img_b, H: np.ndarray, max_side: int = 4000, fit: bool = False) -> np.ndarray:
    """Image A warped by H into image B's frame, on a canvas holding both; the overlap is
    the average of the two. RGB uint8.

    Parameters
    ----------
    img_a, img_b : path or ndarray
        Paths, or RGB / grey arrays.
    H : ndarray (3, 3)
        Maps A -> B.
    max_side : int, default 4000
        Longest side of the canvas: clipped to it (a wild H cannot allocate a huge image),
        or with ``fit`` the whole canvas scaled down to it.
    fit : bool, default False
        Scale the canvas down to ``max_side`` instead of clipping it; an H that sends a corner
        of A behind the camera or more than 20 image sizes away is shown on a fixed canvas of
        three times image B's frame.

    Returns
    -------
    ndarray (h, w, 3) uint8
        The canvas; :func:`mosaic_frame` also returns where image B's pixel (0, 0) lies on it.
    """
    return mosaic_frame(img_a, img_b, H, max_side=max_side, fit=fit)[0]


def mosaic_frame(img_a, img_b, H: np.ndarray, max_side: int = 4000, fit: bool = False):
    """:func:`mosaic` and its frame: ``(canvas, extent)`` with ``extent`` the
    ``(left, right, bottom, top)`` of the canvas in image B's pixel coordinates, as
    ``imshow(canvas, extent=extent)`` takes it.

    Examples
    --------
    >>> img = np.zeros((40, 60), np.uint8)
    >>> H = np.array([[1, 0, -10], [0, 1, 0], [0, 0, 1.]])   # A lands 10 px left of B
    >>> canvas, extent = mosaic_frame(img, img, H)
    >>> canvas.shape[:2], extent
    ((40, 70), (-10.5, 59.5, 39.5, -0.5))
    """
    import cv2

    a, b = as_rgb(img_a), as_rgb(img_b)
    ha, wa = a.shape[:2]
    hb, wb = b.shape[:2]
    H = np.asarray(H, float)
    ph = np.c_[np.array([[0, 0], [wa, 0], [wa, ha], [0, ha]], float), np.ones(4)] @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        corners = ph[:, :2] / ph[:, 2:3]
    scale = 1.0
    if fit:
        allc = np.r_[corners, [[0, 0], [wb, hb]]]
        lo, hi = np.floor(allc.min(axis=0)), np.ceil(allc.max(axis=0))
        if (not np.all(np.isfinite(hi - lo)) or max(hi - lo) > 20 * max(wb, hb)
                or np.any(ph[:, 2] <= 0)):
            lo, hi = np.array([-wb, -hb], float), np.array([2 * wb, 2 * hb], float)
        scale = min(1.0, max_side / max(hi - lo))
        size = (int((hi[0] - lo[0]) * scale) + 1, int((hi[1] - lo[1]) * scale) + 1)
    else:
        pts = np.vstack([corners[np.isfinite(corners).all(axis=1)], [[0, 0], [wb, hb]]])
        lo = np.floor(np.maximum(pts.min(axis=0), [-max_side, -max_side]))
        hi = np.ceil(np.minimum(pts.max(axis=0), [wb + max_side, hb + max_side]))
        size = (int(min(hi[0] - lo[0], max_side)), int(min(hi[1] - lo[1], max_side)))
    T = np.array([[scale, 0, -scale * lo[0]], [0, scale, -scale * lo[1]], [0, 0, 1]], float)
    wa_img = cv2.warpPerspective(a, T @ H, size)
    wa_mask = cv2.warpPerspective(np.ones((ha, wa), np.uint8), T @ H, size) > 0
    wb_img = cv2.warpPerspective(b, T, size)
    wb_mask = cv2.warpPerspective(np.ones((hb, wb), np.uint8), T, size) > 0
    out = np.zeros((size[1], size[0], 3), np.float64)
    both = wa_mask & wb_mask
    out[wa_mask] = wa_img[wa_mask]
    out[wb_mask] = wb_img[wb_mask]
    out[both] = 0.5 * wa_img[both].astype(float) + 0.5 * wb_img[both]
    # pixel centres: canvas pixel (i, j) shows B's point lo + (j, i) / scale
    extent = (float(lo[0] - 0.5 / scale), float(lo[0] + (size[0] - 0.5) / scale),
              float(lo[1] + (size[1] - 0.5) / scale), float(lo[1] - 0.5 / scale))
    return out.astype(np.uint8), extent


def show_mosaic(ax, img_a, img_b, H, *, max_side: int = 4000, fit: bool = False, title: str | None = None):
    """Draw the mosaic of A warped by H onto B into ``ax``, in image B's pixel coordinates,
    with image B's outline (cyan, dashed) and image A's warped outline (yellow).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> img = np.zeros((40, 60), np.uint8)
    >>> fig, ax = plt.subplots(); show_mosaic(ax, img, img, np.eye(3))
    >>> ax.get_xlabel(), [t.get_text() for t in ax.get_legend().get_texts()]
    ('x (px, image 2 frame)', ['image 1 warped by H', 'image 2'])
    >>> plt.close(fig)
    """
    canvas, extent = mosaic_frame(img_a, img_b, H, max_side=max_side, fit=fit)
    ax.imshow(canvas, extent=extent)
    a, b = as_rgb(img_a), as_rgb(img_b)
    ha, wa = a.shape[:2]
    hb, wb = b.shape[:2]
    ph = np.c_[np.array([[0, 0], [wa, 0], [wa, ha], [0, ha], [0, 0]], float), np.ones(5)] @ np.asarray(H, float).T
    if np.all(ph[:, 2] > 0):
        c = ph[:, :2] / ph[:, 2:3]
        ax.plot(c[:, 0], c[:, 1], "-", color="yellow", lw=1.0, label="image 1 warped by H")
    ax.plot([0, wb, wb, 0, 0], [0, 0, hb, hb, 0], "--", color="cyan", lw=1.2, label="image 2")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("x (px, image 2 frame)")
    ax.set_ylabel("y (px, image 2 frame)")
    ax.tick_params(labelsize=7)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.85)
    ax.set_title("mosaic: image 1 warped by H onto image 2" if title is None else title)


def plot_homography(path, src, dst, mask, H, img_a=None, img_b=None, title: str = "") -> Path:
    """Write a PNG: the matches on the image pair (inliers green over a faint red layer of at
    most 300 outliers, :func:`fitmatch.plotting.matches.plot_matches`) and, when both images
    are given, the mosaic of image 1 warped by H onto image 2 (:func:`show_mosaic`).

    Parameters
    ----------
    path : str or Path
        The PNG written.
    src, dst : ndarray (N, 2)
        Matched points in image 1 and image 2 (px).
    mask : ndarray (N,) of bool
        Inliers.
    H : ndarray (3, 3)
        Maps image 1 to image 2.
    img_a, img_b : path or ndarray, optional
        The images; without them the matches are drawn on blank canvases and no mosaic.
    title : str

    Returns
    -------
    Path

    Examples
    --------
    >>> import tempfile, os
    >>> rng = np.random.default_rng(0); src = rng.uniform(0, 50, (8, 2))
    >>> img = np.zeros((60, 60), np.uint8)
    >>> p = plot_homography(os.path.join(tempfile.mkdtemp(), "h.png"), src, src + 2, np.arange(8) > 1,
    ...                     np.array([[1, 0, 2], [0, 1, 2], [0, 0, 1.]]), img, img)
    >>> p.exists()
    True
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    have_images = img_a is not None and img_b is not None
    src, dst, mask = np.asarray(src, float), np.asarray(dst, float), np.asarray(mask, bool)
    if have_images:  # panel widths follow the aspect ratios of the pair and of the mosaic
        a, b = as_rgb(img_a), as_rgb(img_b)
        pair_aspect = (a.shape[1] + b.shape[1]) / max(a.shape[0], b.shape[0])
        _, ext = mosaic_frame(a, b, H)
        mosaic_aspect = min(3.0, max(0.33, (ext[1] - ext[0]) / (ext[2] - ext[3])))
        ratios = [pair_aspect, mosaic_aspect]
        img_a, img_b = a, b
        fig, axes = plt.subplots(1, 2, figsize=(5.5 * sum(ratios), 6.2), squeeze=False,
                                 gridspec_kw={"width_ratios": ratios})
    else:
        fig, axes = plt.subplots(1, 1, figsize=(9, 6), squeeze=False)
    n_out = int((~mask).sum())
    drawn = min(n_out, 300)
    pair = np.repeat(np.arange(len(mask))[:, None], 2, axis=1)
    plot_matches(img_a, img_b, src, dst, pair, np.where(mask, 0, -1), ax=axes[0, 0], max_lines=None,
                 colors=["lime"], alpha=0.8, grey=False, points=False, max_outliers=300,
                 title=f"{int(mask.sum())} inliers (green) of {len(mask)} matches"
                 + (f", {drawn} of {n_out} outliers (red)" if n_out else ""))
    if have_images:
        show_mosaic(axes[0, 1], img_a, img_b, H)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
