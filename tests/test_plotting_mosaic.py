"""The mosaic puts image A where H sends it in image B's frame (both layouts)."""

import numpy as np

from fitmatch.plotting.homography import mosaic


def _images():
    a = np.zeros((60, 80, 3), np.uint8)
    a[20:40, 30:50] = (255, 0, 0)          # a red square in A
    b = np.zeros((60, 80, 3), np.uint8)
    return a, b


def test_translation_moves_the_square_by_the_shift():
    a, b = _images()
    H = np.array([[1, 0, 10], [0, 1, 5], [0, 0, 1]], float)
    out = mosaic(a, b, H)
    # canvas spans B (0..80 x 0..60) and A shifted by (10, 5): 90 x 65
    assert out.shape[:2] == (65, 90)
    red = np.argwhere(out[..., 0] > 60)
    assert red.min(axis=0).tolist() == [25, 40] and red.max(axis=0).tolist() == [44, 59]


def test_fit_scales_the_canvas_to_max_side_and_keeps_the_layout():
    a, b = _images()
    H = np.array([[1, 0, 10], [0, 1, 5], [0, 0, 1]], float)
    out = mosaic(a, b, H, max_side=45, fit=True)
    assert max(out.shape[:2]) <= 46
    red = np.argwhere(out[..., 0] > 60)
    # the square's centre, scaled by 45 / 90
    assert np.allclose(red.mean(axis=0), [(35 - 0.5) * 0.5, (50 - 0.5) * 0.5], atol=1.0)


def test_fit_survives_a_homography_sending_corners_behind_the_camera():
    a, b = _images()
    H = np.array([[1, 0, 0], [0, 1, 0], [-0.05, 0, 1]], float)   # w <= 0 for x >= 20
    out = mosaic(a, b, H, max_side=120, fit=True)
    assert out.dtype == np.uint8 and max(out.shape[:2]) <= 121
