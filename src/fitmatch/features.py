"""SIFT features (OpenCV), second-best-ratio matching, and the appearance penalty Q.

Examples
--------
>>> import numpy as np
>>> from fitmatch.features import detect, match_ratio
>>> rng = np.random.default_rng(0)
>>> img = (rng.random((120, 160)) * 255).astype(np.uint8)
>>> f = detect(img)
>>> f.xy.shape[1], f.descriptors.shape[1]
(2, 128)
>>> m = match_ratio(f, f, ratio=0.8)   # an image matched to itself
>>> bool(np.all(m[:, 0] == m[:, 1]))
True
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fitmatch.errors import InputError


@dataclass(frozen=True)
class Features:
    """Keypoints of one image.

    Attributes
    ----------
    xy : ndarray (n, 2) float64
        Pixel positions (x right, y down).
    descriptors : ndarray (n, d) float32
        L2-normalised descriptors (SIFT: d = 128).
    image_shape : tuple
        (height, width) of the image they came from.
    """

    xy: np.ndarray
    descriptors: np.ndarray
    image_shape: tuple[int, int] = (0, 0)

    def __len__(self) -> int:
        return len(self.xy)


def load_gray(image) -> np.ndarray:
    """A uint8 grey image from a path or an array (2-D grey, or 3-D BGR as OpenCV reads it)."""
    import cv2

    if isinstance(image, (str, Path)):
        path = Path(image)
        if not path.is_file():
            raise InputError(f"image {str(path)!r} does not exist")
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(f"image {str(path)!r} could not be read as an image")
        return img
    arr = np.asarray(image)
    if arr.size == 0:
        raise InputError(f"image is empty (shape {arr.shape})")
    if arr.ndim == 3 and arr.shape[2] in (3, 4):
        arr = cv2.cvtColor(arr.astype(np.uint8), cv2.COLOR_BGR2GRAY if arr.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    elif arr.ndim != 2:
        raise InputError(f"image must be 2-D grey or 3-D colour, got shape {arr.shape}")
    if arr.dtype != np.uint8:
        if np.issubdtype(arr.dtype, np.floating) and arr.max() <= 1.0:
            arr = arr * 255.0
        arr = np.clip(arr, 0, 255).astype(np.uint8)
    return arr


def detect(image, max_features: int = 0, contrast_threshold: float = 0.04) -> Features:
    """SIFT keypoints and L2-normalised descriptors.

    Parameters
    ----------
    image : path or ndarray
        Grey or BGR image.
    max_features : int, default 0
        Keep at most this many strongest keypoints (0: all), OpenCV's ``nfeatures``.
    contrast_threshold : float, default 0.04
        OpenCV SIFT's contrast threshold.

    Returns
    -------
    Features

    Raises
    ------
    InputError
        Unreadable or empty image.
    """
    import cv2

    gray = load_gray(image)
    sift = cv2.SIFT_create(nfeatures=int(max_features), contrastThreshold=contrast_threshold)
    kps, desc = sift.detectAndCompute(gray, None)
    if desc is None or len(kps) == 0:
        return Features(np.zeros((0, 2)), np.zeros((0, 128), np.float32), gray.shape[:2])
    xy = np.array([k.pt for k in kps], dtype=np.float64)
    desc = desc.astype(np.float32)
    norms = np.linalg.norm(desc, axis=1, keepdims=True)
    desc = desc / np.maximum(norms, 1e-12)
    return Features(xy, desc, gray.shape[:2])


def match_ratio(f1: Features, f2: Features, ratio: float = 0.8, mutual: bool = False) -> np.ndarray:
    """Second-best-ratio (Lowe) matching of descriptors, brute force L2.

    Returns
    -------
    matches : ndarray (k, 2) int64
        Rows ``(i, j)``: feature i of ``f1`` matched to feature j of ``f2``, sorted by i.
    """
    import cv2

    if not 0 < ratio <= 1:
        raise InputError(f"ratio must be in (0, 1], got {ratio!r}")
    if f1.descriptors.shape[1] != f2.descriptors.shape[1]:
        raise InputError(f"descriptor sizes differ: {f1.descriptors.shape[1]} and {f2.descriptors.shape[1]}")
    if len(f1) == 0 or len(f2) < 2:
        return np.zeros((0, 2), np.int64)
    bf = cv2.BFMatcher(cv2.NORM_L2)
    knn = bf.knnMatch(f1.descriptors, f2.descriptors, k=2)
    rows = [(m[0].queryIdx, m[0].trainIdx) for m in knn
            if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    out = np.array(rows, dtype=np.int64).reshape(-1, 2)
    if mutual and len(out):
        back = bf.match(f2.descriptors, f1.descriptors)
        best_back = np.full(len(f2), -1)
        for m in back:
            best_back[m.queryIdx] = m.trainIdx
        out = out[best_back[out[:, 1]] == out[:, 0]]
    return out[np.argsort(out[:, 0], kind="stable")]


def sift_matches(image_a, image_b, ratio: float = 0.8, max_features: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Detect SIFT in two images and ratio-match: ``(src, dst)`` (k, 2) pixel arrays."""
    fa, fb = detect(image_a, max_features), detect(image_b, max_features)
    m = match_ratio(fa, fb, ratio)
    return fa.xy[m[:, 0]], fb.xy[m[:, 1]]


def appearance_ok(d1: np.ndarray, d2: np.ndarray, max_angle: float = np.pi / 4) -> np.ndarray:
    """Q(p, q) == 0 test: angle between unit descriptors below ``max_angle`` (rows paired)."""
    cos = np.einsum("ij,ij->i", d1, d2)
    return cos > np.cos(max_angle)
