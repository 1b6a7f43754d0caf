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
    """Fig. 6: image A warped by H into B's frame, blended with B on a common canvas."""
    import cv2

    a = img_a if img_a.ndim == 3 else cv2.cvtColor(img_a, cv2.COLOR_GRAY2BGR)
    b = img_b if img_b.ndim == 3 else cv2.cvtColor(img_b, cv2.COLOR_GRAY2BGR)
    ha, wa = a.shape[:2]
    hb, wb = b.shape[:2]
    corners = np.array([[0, 0], [wa, 0], [wa, ha], [0, ha]], float)
    ph = np.c_[corners, np.ones(4)] @ H.T
    warped = ph[:, :2] / ph[:, 2:3]
    allc = np.r_[warped, [[0, 0], [wb, hb]]]
    lo = np.floor(allc.min(0))
    hi = np.ceil(allc.max(0))
    size = hi - lo
    scale = min(1.0, max_side / max(size), 4.0)
    if not np.all(np.isfinite(size)) or max(size) > 20 * max(wb, hb) or np.any(ph[:, 2] <= 0):
        lo, hi = np.array([-wb, -hb], float), np.array([2 * wb, 2 * hb], float)
        size = hi - lo
        scale = max_side / max(size)
    T = np.array([[scale, 0, -scale * lo[0]], [0, scale, -scale * lo[1]], [0, 0, 1]])
    out_size = (int(size[0] * scale) + 1, int(size[1] * scale) + 1)
    wa_img = cv2.warpPerspective(a, T @ H, out_size)
    wb_img = cv2.warpPerspective(b, T, out_size)
    ma = cv2.warpPerspective(np.ones(a.shape[:2], np.uint8), T @ H, out_size) > 0
    mb = cv2.warpPerspective(np.ones(b.shape[:2], np.uint8), T, out_size) > 0
    out = np.zeros_like(wb_img)
    both = ma & mb
    out[ma & ~mb] = wa_img[ma & ~mb]
    out[mb & ~ma] = wb_img[mb & ~ma]
    out[both] = (0.5 * wa_img[both] + 0.5 * wb_img[both]).astype(np.uint8)
    fig, ax = plt.subplots(figsize=(5, 5 * out.shape[0] / out.shape[1]))
    ax.imshow(out[..., ::-1])
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
