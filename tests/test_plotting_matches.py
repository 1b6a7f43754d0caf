"""The one two-view match figure (fitmatch.plotting.matches.plot_matches) and its two call sites."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402

from fitmatch.plotting.homography import plot_homography  # noqa: E402
from fitmatch.plotting.matches import plot_matches  # noqa: E402


def _segments(ax):
    return [ln for ln in ax.lines if ln.get_linestyle() == "-"]


def test_lines_colours_and_offsets():
    rng = np.random.default_rng(0)
    a = np.zeros((30, 40), np.uint8)
    b = np.zeros((25, 50), np.uint8)
    xy1, xy2 = rng.uniform(0, 20, (6, 2)), rng.uniform(0, 20, (5, 2))
    m = np.array([[0, 4], [3, 1], [5, 0], [2, 2]])
    lab = np.array([1, -1, 0, 1])
    fig = plot_matches(a, b, xy1, xy2, m, lab, title="t", colors=["blue", "green"])
    ax = fig.axes[0]
    seg = _segments(ax)
    assert len(seg) == 4 and ax.get_title() == "t"
    assert seg[0].get_color() == "red"                 # the outlier first
    x, y = seg[0].get_data()
    assert np.allclose(x, [xy1[3, 0], xy2[1, 0] + 40]) and np.allclose(y, [xy1[3, 1], xy2[1, 1]])
    assert sorted(s.get_color() for s in seg[1:]) == ["blue", "green", "green"]
    dots = [ln for ln in ax.lines if ln.get_marker() == "."]
    assert len(dots) == 4                              # labels 0 and 1, both images; none for -1
    assert ax.images[0].get_array().shape == (30, 90)  # grey canvas, height of the taller image
    plt.close(fig)


def test_caps_subsample_and_blank_canvas():
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 50, (40, 2))
    m = np.repeat(np.arange(40)[:, None], 2, axis=1)
    lab = np.where(np.arange(40) < 25, -1, 0)
    fig = plot_matches(None, None, xy, xy, m, lab, max_lines=10, max_outliers=7, points=False, grey=False)
    ax = fig.axes[0]
    seg = _segments(ax)
    assert len(seg) == 7 + 10 and len(ax.lines) == 17
    assert all(s.get_color() == "red" for s in seg[:7])
    first = [s.get_data()[0][0] for s in seg[:7]]
    assert np.allclose(first, xy[:7, 0])               # the first outliers, in order
    assert {tuple(to_rgba(s.get_color())) for s in seg[7:]} == {plt.get_cmap("tab10")(0)}
    img = ax.images[0].get_array()
    assert img.ndim == 3 and int(img.min()) == 255     # blank white canvases
    plt.close(fig)
    fig = plot_matches(None, None, xy, xy, m[25:], None, max_lines=None)
    assert len(_segments(fig.axes[0])) == 15           # None: every match
    plt.close(fig)


def test_plot_homography_png(tmp_path):
    rng = np.random.default_rng(2)
    src = rng.uniform(0, 100, (12, 2))
    mask = np.arange(12) % 3 > 0
    img = rng.integers(0, 255, (120, 130), dtype=np.uint8)
    out = plot_homography(tmp_path / "h.png", src, src + 1, mask, np.eye(3), img, img, title="x")
    assert out.exists() and out.stat().st_size > 0
    out2 = plot_homography(tmp_path / "h2.png", src, src + 1, mask, np.eye(3))
    assert out2.exists()
