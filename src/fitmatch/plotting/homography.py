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

from fitmatch.plotting.matches import _rgb, plot_matches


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
    """
    import cv2

    a, b = _rgb(img_a), _rgb(img_b)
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
    return out.astype(np.uint8)


def plot_homography(path, src, dst, mask, H, img_a=None, img_b=None, title: str = "") -> Path:
    """Write a PNG: inlier matches (green, all) and outliers (red, at most 300) drawn by
    :func:`fitmatch.plotting.matches.plot_matches`, and the mosaic when both images are given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    have_images = img_a is not None and img_b is not None
    fig, axes = plt.subplots(1, 2 if have_images else 1, figsize=(16 if have_images else 9, 6), squeeze=False)
    src, dst, mask = np.asarray(src, float), np.asarray(dst, float), np.asarray(mask, bool)
    n_out = int((~mask).sum())
    drawn = min(n_out, 300)
    pair = np.repeat(np.arange(len(mask))[:, None], 2, axis=1)
    plot_matches(img_a, img_b, src, dst, pair, np.where(mask, 0, -1), ax=axes[0, 0], max_lines=None,
                 colors=["lime"], alpha=0.8, grey=False, points=False, max_outliers=300,
                 title=f"{int(mask.sum())} inliers (green) / {len(mask)} matches"
                 + (f", {drawn} of {n_out} outliers (red)" if n_out else ""))
    if have_images:
        axes[0, 1].imshow(mosaic(img_a, img_b, H))
        axes[0, 1].set_title("mosaic: image 1 warped by H onto image 2")
        axes[0, 1].set_axis_off()
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
