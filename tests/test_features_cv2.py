import cv2
import numpy as np
import pytest

from fitmatch import Features, InputError
from test_features import textured

from fitmatch.features import detect, match_ratio


def test_from_cv2_float_sift_equals_detect():
    img = textured()
    kps, desc = cv2.SIFT_create().detectAndCompute(img, None)
    f = Features.from_cv2(kps, desc, img.shape)
    g = detect(img)
    np.testing.assert_array_equal(f.xy, g.xy)
    np.testing.assert_allclose(f.descriptors, g.descriptors, atol=1e-6)
    assert f.image_shape == img.shape and f.descriptors.dtype == np.float32


def test_from_cv2_uint8_sift_matches_like_float():
    img = textured(1)
    shifted = np.roll(img, (5, 9), axis=(0, 1))
    sift = cv2.SIFT_create()
    k1, d1 = sift.detectAndCompute(img, None)
    k2, d2 = sift.detectAndCompute(shifted, None)
    # SIFT's entries are integers in 0..255 (what descriptorType=CV_8U stores)
    assert np.array_equal(d1, np.round(d1)) and d1.max() <= 255
    d1, d2 = d1.astype(np.uint8), d2.astype(np.uint8)
    f1, f2 = Features.from_cv2(k1, d1), Features.from_cv2(k2, d2)
    np.testing.assert_allclose(np.linalg.norm(f1.descriptors, axis=1), 1, atol=1e-5)
    m = match_ratio(f1, f2, 0.8)
    d = f2.xy[m[:, 1]] - f1.xy[m[:, 0]]
    inside = (f1.xy[m[:, 0], 0] < 300) & (f1.xy[m[:, 0], 1] < 220)
    assert (np.abs(d[inside] - [9, 5]).max(axis=1) < 0.5).mean() > 0.9


def test_from_cv2_rejects_binary_and_bad_input():
    img = textured(2)
    kps, desc = cv2.ORB_create().detectAndCompute(img, None)
    assert desc.dtype == np.uint8 and desc.shape[1] == 32
    with pytest.raises(InputError, match="binary"):
        Features.from_cv2(kps, desc)
    k = [cv2.KeyPoint(1.0, 2.0, 3.0), cv2.KeyPoint(4.0, 5.0, 3.0)]
    with pytest.raises(InputError, match="n = 2 keypoints"):
        Features.from_cv2(k, np.ones((3, 128), np.float32))
    with pytest.raises(InputError, match="dtype"):
        Features.from_cv2(k, np.ones((2, 128), np.int32))
    with pytest.raises(InputError, match="non-finite"):
        Features.from_cv2(k, np.full((2, 128), np.nan, np.float32))
    with pytest.raises(InputError, match="cv2.KeyPoint"):
        Features.from_cv2([1, 2], np.ones((2, 128), np.float32))
    with pytest.raises(InputError, match="None"):
        Features.from_cv2(k, None)
    empty = Features.from_cv2((), None)
    assert len(empty) == 0 and empty.xy.shape == (0, 2)
