"""Figures for known-rotation SfM: 3-D scatter of a reconstruction (Figs. 7/9) and the K sweep
(Fig. 8: CPU, RMS and % removed against K)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def scatter3d(points: np.ndarray, path, title: str = "", max_points: int = 20000, seed: int = 0) -> Path:
    """Save a 3-D scatter PNG of ``points`` (n, 3); NaN rows are skipped.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> p = scatter3d(np.random.default_rng(0).normal(size=(50, 3)), os.path.join(tempfile.mkdtemp(), "s.png"))
    >>> p.exists()
    True
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    P = np.asarray(points, float)
    P = P[np.all(np.isfinite(P), axis=1)]
    if len(P) > max_points:
        P = P[np.random.default_rng(seed).choice(len(P), max_points, replace=False)]
    fig = plt.figure(figsize=(5, 5), dpi=80)
    ax = fig.add_subplot(projection="3d")
    if len(P):
        lo, hi = np.percentile(P, 1, axis=0), np.percentile(P, 99, axis=0)
        ax.scatter(P[:, 0], P[:, 1], P[:, 2], s=1, c=P[:, 2], cmap="viridis")
        c, r = (lo + hi) / 2, (hi - lo).max() / 2 * 1.1
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_title(title or f"{len(P)} points", fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def k_sweep(runs: list[dict], n_obs: int, path, title: str = "") -> Path:
    """Fig. 8 for one data set: CPU s (log), RMS (px) and % removed against K / N.

    ``runs``: dicts with ``k_fraction``, ``seconds``, ``rms_lp``, ``rms_refined``, ``removed_obs``
    and ``complete`` (incomplete runs are skipped).

    Examples
    --------
    >>> import tempfile, os
    >>> runs = [{"k_fraction": f, "seconds": 1 + f, "rms_lp": 1 - f / 2, "rms_refined": .5, "removed_obs": 10,
    ...          "complete": True} for f in (0.1, 0.5)]
    >>> k_sweep(runs, 100, os.path.join(tempfile.mkdtemp(), "k.png")).exists()
    True
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rr = [r for r in runs if r.get("complete")]
    f = np.array([r["k_fraction"] for r in rr]) * 100
    fig, axs = plt.subplots(1, 3, figsize=(11, 3.2), dpi=80)
    axs[0].semilogy(f, [r["seconds"] for r in rr], "o-")
    axs[0].set_ylabel("CPU s")
    axs[1].plot(f, [r["rms_lp"] for r in rr], "o-", label="last LP")
    axs[1].plot(f, [r["rms_refined"] for r in rr], "s--", label="refined")
    axs[1].set_ylabel("RMS (px)")
    axs[1].legend(fontsize=8)
    axs[2].plot(f, [100 * r["removed_obs"] / n_obs for r in rr], "o-")
    axs[2].set_ylabel("% removed")
    for ax in axs:
        ax.set_xlabel("K (% of N)")
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
