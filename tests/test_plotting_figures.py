"""The figures people read: pixel axes with units, legends with counts, the image pair behind the
matches, inliers over a faint outlier layer, SfM cameras and a colour key (matplotlib objects, not pixels)."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import fitmatch  # noqa: E402
from fitmatch.datasets.sfm import synthetic_scene  # noqa: E402
from fitmatch.plotting import kslack as pk  # noqa: E402
from fitmatch.plotting import sfm as ps  # noqa: E402
from fitmatch.plotting.homography import mosaic_frame, show_mosaic  # noqa: E402
from fitmatch.plotting.matches import OUTLIER_ALPHA, plot_matches  # noqa: E402
from fitmatch.plotting.multimodel import label_axes  # noqa: E402


@pytest.fixture
def kept_figures(monkeypatch):
    """Figures that the plotting functions close after saving, kept for inspection."""
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    yield kept
    monkeypatch.undo()
    plt.close("all")


def _legend(ax_or_fig):
    leg = ax_or_fig.get_legend() if hasattr(ax_or_fig, "get_legend") else ax_or_fig.legends[0]
    return [t.get_text() for t in leg.get_texts()]


def test_plot_matches_image_pair_units_legend_and_faint_outliers():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 255, (40, 50), dtype=np.uint8)
    b = rng.integers(0, 255, (30, 60), dtype=np.uint8)
    xy1, xy2 = rng.uniform(0, 30, (9, 2)), rng.uniform(0, 30, (9, 2))
    m = np.repeat(np.arange(9)[:, None], 2, axis=1)
    lab = np.array([0, 0, 1, 1, 1, -1, -1, -1, -1])
    fig = plot_matches(a, b, xy1, xy2, m, lab, title="pair", grey=False)
    ax = fig.axes[0]
    assert "px" in ax.get_xlabel() and "px" in ax.get_ylabel()
    assert ax.images[0].get_array().shape[:2] == (40, 110)            # both images, side by side
    assert _legend(ax) == ["model 0 (2)", "model 1 (3)", "outlier (4)"]
    segs = [ln for ln in ax.lines if ln.get_linestyle() == "-"]
    outl = [s for s in segs if s.get_color() == "red"]
    inl = [s for s in segs if s.get_color() != "red"]
    assert len(outl) == 4 and len(inl) == 5
    assert segs[:4] == outl                                             # drawn first: underneath
    assert max(s.get_alpha() for s in outl) == OUTLIER_ALPHA < min(s.get_alpha() for s in inl)
    # tick labels of the right half are image 2's own x coordinates
    fmt = ax.xaxis.get_major_formatter()
    assert fmt(50 + 20, 0) == "20" and fmt(20, 0) == "20"
    texts = [t.get_text() for t in ax.texts]
    assert "image 1" in texts and "image 2" in texts
    plt.close(fig)


def test_plot_matches_legend_reports_capped_outliers():
    xy = np.random.default_rng(1).uniform(0, 50, (30, 2))
    m = np.repeat(np.arange(30)[:, None], 2, axis=1)
    fig = plot_matches(None, None, xy, xy, m, np.where(np.arange(30) < 20, -1, 0), max_outliers=5,
                       label_names=["kept"], outlier_name="removed")
    assert _legend(fig.axes[0]) == ["kept (10)", "removed (5 of 20 drawn)"]
    plt.close(fig)


def test_mosaic_frame_places_image_b_at_its_own_coordinates():
    a = np.zeros((20, 30), np.uint8)
    b = np.zeros((20, 30), np.uint8)
    b[5, 7] = 255
    H = np.array([[1, 0, -12.0], [0, 1, -4.0], [0, 0, 1]])   # A lands left of and above B
    canvas, (left, right, bottom, top) = mosaic_frame(a, b, H)
    j, i = 7 - (left + 0.5), 5 - (top + 0.5)                 # B's pixel (x=7, y=5) on the canvas
    assert canvas.shape[:2] == (24, 42)
    assert canvas[int(i), int(j)].max() > 0 and (right - left, bottom - top) == (42, 24)
    fig, ax = plt.subplots()
    show_mosaic(ax, a, b, H)
    assert ax.get_xlabel() == "x (px, image 2 frame)" and ax.images[0].get_extent() == [left, right, bottom, top]
    assert _legend(ax) == ["image 1 warped by H", "image 2"]
    plt.close(fig)


def test_kslack_match_plot_with_and_without_images(tmp_path, kept_figures):
    rng = np.random.default_rng(2)
    src = rng.uniform(0, 80, (25, 2))
    keep = np.arange(25) >= 5
    img = rng.integers(0, 255, (90, 90), dtype=np.uint8)
    pk.match_plot(src, src + 3, keep, tmp_path / "a.png", title="t", image_a=img, image_b=img)
    pk.match_plot(src, src + 3, keep, tmp_path / "b.png", truth=~keep)
    assert (tmp_path / "a.png").stat().st_size > 0 and (tmp_path / "b.png").stat().st_size > 0
    on_images, arrows = kept_figures[0].axes[0], kept_figures[1].axes[0]
    assert len(on_images.images) == 1 and _legend(on_images) == ["kept (20)", "removed (5)"]
    assert arrows.get_xlabel() == "x (px, image 1)" and arrows.get_ylabel() == "y (px, image 1)"
    assert _legend(arrows) == ["removed (5)", "kept (20)", "planted outlier (5)"]
    removed, kept = arrows.collections[:2]
    assert removed.get_alpha() < kept.get_alpha() and removed.get_zorder() < kept.get_zorder()


def test_line_panels_axes_and_shared_legend(tmp_path, kept_figures):
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1, 30)
    y = 0.5 * x + 0.1 + rng.uniform(-0.02, 0.02, 30)
    y[:4] += 0.5
    res = fitmatch.kslack(fitmatch.LineFit(x, y, 0.05), k=2, keep_w=True)
    r0 = res.rounds[0]
    pk.line_panels(x, y, [("K=2", r0.w, r0.potential_outliers, res)], tmp_path / "l.png", eps=0.05,
                   xlabel="x (m)", ylabel="y (m)")
    fig = kept_figures[0]
    assert fig.axes[0].get_xlabel() == "x (m)" and fig.axes[0].get_ylabel() == "y (m)"
    assert "final model ± eps" in _legend(fig) and "removed (all rounds)" in _legend(fig)


def test_label_axes_units_titles_and_counts():
    fig, axes = plt.subplots(1, 2)
    lab = np.array([0, 0, 1, -1, -1, -1])
    pts = np.random.default_rng(4).uniform(0, 10, (6, 2))
    label_axes(axes, pts, pts + 1, lab, np.zeros((12, 12), np.uint8), np.zeros((12, 12), np.uint8))
    assert [a.get_title() for a in axes] == ["image 1", "image 2"]
    assert all(a.get_xlabel() == "x (px)" and a.get_ylabel() == "y (px)" for a in axes)
    assert all(len(a.images) == 1 for a in axes)
    assert _legend(axes[1]) == ["outlier (3)", "model 0 (2)", "model 1 (1)"]
    outl = axes[0].collections[0]
    assert outl.get_alpha() < 1 and axes[0].collections[1].get_alpha() is None   # faint layer first
    plt.close(fig)


def test_camera_centres_have_zero_depth():
    scene, _ = synthetic_scene(5, 20, seed=0)
    C = ps.camera_centres(scene.R, scene.t)
    assert np.allclose(np.einsum("cij,cj->ci", scene.R, C) + scene.t, 0)


def test_scatter3d_cameras_and_colour_key(tmp_path, kept_figures):
    scene, _ = synthetic_scene(4, 50, seed=1)
    C = ps.camera_centres(scene.R, scene.t)
    ps.scatter3d(scene.points, tmp_path / "s.png", title="scene", cameras=C, rotations=scene.R)
    fig = kept_figures[0]
    views = [a for a in fig.axes if hasattr(a, "get_zlabel")]
    cbar = [a for a in fig.axes if a not in views]
    assert len(views) == 2 and len(cbar) == 1 and cbar[0].get_ylabel() == "depth from camera 0"
    assert all(a.get_xlabel() == "X (scene units)" and a.get_zlabel() == "Z (scene units)" for a in views)
    assert _legend(views[0]) == ["points (50)", "cameras (4)", "viewing direction"]
    ps.scatter3d(scene.points, tmp_path / "p.png", colour=np.arange(50.0), colour_label="error (px)")
    fig = kept_figures[1]
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "error (px)"
