"""Figures for known-rotation SfM: 3-D scatter of a reconstruction (Figs. 7/9) and the K sweep
(Fig. 8: CPU, RMS and % removed against K)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def camera_centres(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Centres ``C_j = -R_j^T t_j`` of cameras ``x ~ K (R X + t)``.

    Examples
    --------
    >>> camera_centres(np.eye(3)[None], np.array([[0., 0., -2.]])).tolist()
    [[0.0, 0.0, 2.0]]
    """
    R, t = np.asarray(R, float).reshape(-1, 3, 3), np.asarray(t, float).reshape(-1, 3)
    return -np.einsum("cji,cj->ci", R, t) + 0.0  # + 0.0: no negative zeros


def scatter3d(points: np.ndarray, path, title: str = "", max_points: int = 20000, seed: int = 0, *,
              cameras=None, rotations=None, colour=None, colour_label: str = "depth from camera 0",
              units: str = "scene units") -> Path:
    """Save a 3-D scatter PNG of a reconstruction: points coloured by a value (with a colour
    bar), and the cameras as triangles with their viewing directions.

    Parameters
    ----------
    points : ndarray (n, 3)
        NaN rows are skipped.
    path : str or Path
        The PNG written.
    title : str
    max_points : int
        A seeded random subset of at most this many points is drawn.
    seed : int
    cameras : ndarray (m, 3), optional
        Camera centres (:func:`camera_centres`); drawn as red triangles, in a second panel
        beside the points (the rig is usually much larger than the object).
    rotations : ndarray (m, 3, 3), optional
        Camera rotations; with ``cameras``, each camera's optical axis ``R_j[2]`` is drawn.
    colour : ndarray (n,), optional
        Value per point shown by the colour bar (e.g. reprojection error in px); default the
        depth along camera 0's optical axis (or ``z`` without cameras).
    colour_label : str
        Colour bar label.
    units : str
        Units of the 3-D coordinates, for the axis labels.

    Returns
    -------
    Path

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> from fitmatch.datasets.sfm import synthetic_scene
    >>> scene, _ = synthetic_scene(4, 60, seed=0)
    >>> p = scatter3d(scene.points, os.path.join(tempfile.mkdtemp(), "s.png"),
    ...               cameras=camera_centres(scene.R, scene.t), rotations=scene.R)
    >>> p.exists()
    True
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    P = np.asarray(points, float)
    ok = np.all(np.isfinite(P), axis=1)
    val = None if colour is None else np.asarray(colour, float)[ok]
    P = P[ok]
    C = None if cameras is None else np.asarray(cameras, float).reshape(-1, 3)
    if val is None:
        if C is not None and rotations is not None and len(C):
            R0 = np.asarray(rotations, float).reshape(-1, 3, 3)[0]
            val = (P - C[0]) @ R0[2]
        else:
            val = P[:, 2] if len(P) else np.zeros(0)
            if colour_label == "depth from camera 0":
                colour_label = f"z ({units})"
    if len(P) > max_points:
        sel = np.random.default_rng(seed).choice(len(P), max_points, replace=False)
        P, val = P[sel], val[sel]
    have_cams = C is not None and len(C) > 0
    fig = plt.figure(figsize=(11.5 if have_cams else 6.4, 5.4), dpi=90)
    panels = [fig.add_subplot(1, 2 if have_cams else 1, i + 1, projection="3d") for i in range(1 + have_cams)]
    vlo, vhi = np.percentile(val, [2, 98]) if len(val) else (0.0, 1.0)
    sc = None
    for i, ax in enumerate(panels):
        zoom = i == 1 or not have_cams  # the points alone, or the whole rig with its cameras
        if len(P):
            sc = ax.scatter(P[:, 0], P[:, 1], P[:, 2], s=1.5 if zoom else 0.6, c=val, cmap="viridis", vmin=vlo,
                            vmax=vhi, depthshade=False, label=f"points ({len(P)})")
        if have_cams and not zoom:
            ax.scatter(C[:, 0], C[:, 1], C[:, 2], s=28, c="red", marker="^", depthshade=False,
                       label=f"cameras ({len(C)})")
            if rotations is not None and not zoom:
                Rm = np.asarray(rotations, float).reshape(-1, 3, 3)
                span = np.ptp(np.vstack([P, C]), axis=0).max() if len(P) + len(C) > 1 else 1.0
                d = Rm[:, 2] * 0.15 * span
                ax.quiver(C[:, 0], C[:, 1], C[:, 2], d[:, 0], d[:, 1], d[:, 2], color="red", lw=0.8,
                          arrow_length_ratio=0.3, label="viewing direction")
        box = P if (zoom or not have_cams) else np.vstack([P, C])
        if len(box):
            lo, hi = np.percentile(box, 1, axis=0), np.percentile(box, 99, axis=0)
            if not zoom:
                lo, hi = np.minimum(lo, C.min(axis=0)), np.maximum(hi, C.max(axis=0))
            c, r = (lo + hi) / 2, max((hi - lo).max() / 2 * 1.1, 1e-9)
            ax.set_xlim(c[0] - r, c[0] + r)
            ax.set_ylim(c[1] - r, c[1] + r)
            ax.set_zlim(c[2] - r, c[2] + r)
        for setter, axis in ((ax.set_xlabel, "X"), (ax.set_ylabel, "Y"), (ax.set_zlabel, "Z")):
            setter(f"{axis} ({units})", fontsize=8)
        ax.tick_params(labelsize=6)
        ax.legend(loc="upper left", fontsize=8)
        if have_cams:
            ax.set_title("points (zoom)" if zoom else "cameras and points", fontsize=9)
    if sc is not None:
        fig.colorbar(sc, ax=panels, shrink=0.6, pad=0.06, label=colour_label)
    fig.suptitle(title or f"{len(P)} points", fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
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
    axs[0].set_ylabel("CPU time (s)")
    axs[1].plot(f, [r["rms_lp"] for r in rr], "o-", label="last LP")
    axs[1].plot(f, [r["rms_refined"] for r in rr], "s--", label="refined")
    axs[1].set_ylabel("RMS (px)")
    axs[1].legend(fontsize=8)
    axs[2].plot(f, [100 * r["removed_obs"] / n_obs for r in rr], "o-")
    axs[2].set_ylabel("removed (% of observations)")
    for ax in axs:
        ax.set_xlabel("K (% of N)")
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
