import numpy as np
import pytest

from fitmatch.errors import InputError
from fitmatch.features import detect, load_gray, match_ratio


def textured(seed=0, shape=(240, 320)):
    import cv2
    rng = np.random.default_rng(seed)
    img = (rng.random((shape[0] // 8, shape[1] // 8)) * 255).astype(np.uint8)
    return cv2.resize(img, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def test_translated_image_matches_recover_shift():
    img = textured()
    shifted = np.roll(img, (7, 11), axis=(0, 1))
    f1, f2 = detect(img), detect(shifted)
    assert len(f1) > 50
    np.testing.assert_allclose(np.linalg.norm(f1.descriptors, axis=1), 1, atol=1e-5)
    m = match_ratio(f1, f2, 0.8)
    d = f2.xy[m[:, 1]] - f1.xy[m[:, 0]]
    inside = (f1.xy[m[:, 0], 0] < 300) & (f1.xy[m[:, 0], 1] < 220)
    good = np.abs(d[inside] - [11, 7]).max(axis=1) < 0.5
    assert good.mean() > 0.9


def test_bad_images(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_gray(tmp_path / "missing.png")
    p = tmp_path / "junk.png"
    p.write_bytes(b"not an image")
    with pytest.raises(InputError, match="could not be read"):
        load_gray(p)
    with pytest.raises(InputError, match="empty"):
        load_gray(np.zeros((0, 0)))


def test_blank_image_has_no_features():
    f = detect(np.zeros((64, 64), np.uint8))
    assert len(f) == 0 and f.descriptors.shape == (0, 128)
