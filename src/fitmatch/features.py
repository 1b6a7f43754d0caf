"""SIFT features (OpenCV), second-best-ratio matching, and the appearance penalty Q.

The ratio matching is exact brute-force L2 computed by blocked float32 matrix products with a
compiled top-k screen and a float64 re-rank of the best candidates (:func:`nearest_descriptors`):
OpenCV BFMatcher's result, several times faster and with O(block) memory on 10k-40k features per
image.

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
from numba import njit

from fitmatch.errors import InputError
from fitmatch.results import Result
from fitmatch.validation import (as_float_array, as_points, check_bool, check_choice, fraction, positive_int,
                                 real_in_range, same_length)


@dataclass(frozen=True)
class Features(Result):
    """Keypoints of one image.

    Built from arrays or lists; the fields are validated copies (``InputError`` naming the
    field on a bad shape, length or a non-finite value).

    Attributes
    ----------
    xy : ndarray (n, 2) float64
        Pixel positions (x right, y down).
    descriptors : ndarray (n, d) float32 (or float64 if given so)
        L2-normalised descriptors (SIFT: d = 128); d >= 1.
    image_shape : tuple
        (height, width) of the image they came from.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch import Features
    >>> f = Features([[10.0, 20.0], [5.0, 7.5]], np.eye(2, 128, dtype=np.float32), image_shape=(480, 640))
    >>> len(f), f.xy.dtype.name, f.descriptors.dtype.name, f.image_shape
    (2, 'float64', 'float32', (480, 640))
    >>> Features([[10.0, 20.0]], np.eye(2, 128))
    Traceback (most recent call last):
    ...
    fitmatch.errors.InputError: Features.xy and Features.descriptors must have the same length, got 1 and 2
    """

    xy: np.ndarray
    descriptors: np.ndarray
    image_shape: tuple[int, int] = (0, 0)

    def __post_init__(self):
        xy = as_points(self.xy, "Features.xy")
        d = self.descriptors
        keep64 = isinstance(d, np.ndarray) and d.dtype == np.float64
        d = as_float_array(d, "Features.descriptors", ndim=2)
        if d.shape[1] < 1:
            raise InputError(f"Features.descriptors must have shape (n, d) with d >= 1, got {d.shape}")
        same_length(xy, d, "Features.xy", "Features.descriptors")
        try:
            shape = tuple(int(v) for v in self.image_shape)
        except (TypeError, ValueError) as exc:
            raise InputError(f"Features.image_shape must be (height, width), got {self.image_shape!r}") from exc
        if len(shape) != 2 or min(shape) < 0:
            raise InputError(f"Features.image_shape must be (height, width) >= 0, got {self.image_shape!r}")
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "descriptors", d if keep64 else d.astype(np.float32))
        object.__setattr__(self, "image_shape", shape)

    def __len__(self) -> int:
        return len(self.xy)

    @classmethod
    def from_cv2(cls, keypoints, descriptors, image_shape: tuple[int, int] = (0, 0)) -> Features:
        """Features from OpenCV's ``detectAndCompute`` output (any float or SIFT-like detector).

        Parameters
        ----------
        keypoints : sequence of cv2.KeyPoint
            As returned by ``detector.detect`` / ``detectAndCompute`` (their ``.pt``, pixels).
        descriptors : ndarray (n, d) float, or (n, 128) uint8, or None
            One row per keypoint (None only with no keypoints). Float rows (SIFT, SURF, KAZE,
            RootSIFT, learned descriptors) and 128-byte uint8 rows (SIFT with
            ``descriptorType=cv2.CV_8U``) are L2-normalised to float32 as :func:`detect` does, so
            that the appearance penalty Q (descriptor angle below π/4) applies. Other uint8
            widths are the packed bits of binary descriptors (ORB and BRIEF 32 bytes, AKAZE 61,
            BRISK and FREAK 64), compared by Hamming distance, for which the angle test has no
            meaning: they raise ``InputError``.
        image_shape : tuple, default (0, 0)
            (height, width) of the image, if known.

        Returns
        -------
        Features

        Raises
        ------
        InputError
            Binary descriptors, a dtype other than float or uint8, a row count different from the
            number of keypoints, non-finite values, or keypoints without ``.pt``.

        Examples
        --------
        >>> import cv2, numpy as np
        >>> from fitmatch import Features
        >>> kps = [cv2.KeyPoint(10.0, 20.0, 3.0), cv2.KeyPoint(5.5, 1.0, 3.0)]
        >>> f = Features.from_cv2(kps, np.array([[3, 4] + [0] * 126, [1] + [0] * 127], np.uint8))
        >>> f.xy.tolist(), f.descriptors[0, :2].tolist(), f.descriptors.dtype.name
        ([[10.0, 20.0], [5.5, 1.0]], [0.6000000238418579, 0.800000011920929], 'float32')
        >>> Features.from_cv2(kps, np.zeros((2, 32), np.uint8))  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        fitmatch.errors.InputError: descriptors are binary (uint8, 32 bytes per row, e.g. ORB / BRIEF / AKAZE / BRISK): ...
        """
        try:
            xy = np.array([k.pt for k in keypoints], dtype=np.float64).reshape(-1, 2)
        except (AttributeError, TypeError, ValueError):
            raise InputError("keypoints must be a sequence of cv2.KeyPoint (objects with .pt)") from None
        n = len(xy)
        if descriptors is None:
            if n:
                raise InputError(f"descriptors is None but there are {n} keypoints")
            return cls(np.zeros((0, 2)), np.zeros((0, 128), np.float32), tuple(image_shape))
        desc = np.asarray(descriptors)
        if desc.ndim != 2 or len(desc) != n:
            raise InputError(f"descriptors must be (n, d) with n = {n} keypoints, got shape {desc.shape}")
        if desc.dtype == np.uint8 and desc.shape[1] != 128:
            raise InputError(f"descriptors are binary (uint8, {desc.shape[1]} bytes per row, e.g. ORB / BRIEF / "
                             "AKAZE / BRISK): Hamming descriptors have no angle for the appearance penalty Q; "
                             "use a float descriptor (SIFT, SURF, KAZE, ...)")
        if not (np.issubdtype(desc.dtype, np.floating) or desc.dtype == np.uint8):
            raise InputError(f"descriptors must be float or uint8, got dtype {desc.dtype}")
        if not np.all(np.isfinite(xy)) or not np.all(np.isfinite(desc)):
            raise InputError("keypoints or descriptors contain non-finite values")
        return features_from_keypoints(keypoints, desc, tuple(image_shape)) if n else \
            cls(np.zeros((0, 2)), np.zeros((0, desc.shape[1]), np.float32), tuple(image_shape))


def as_gray_uint8(image, name: str = "image") -> np.ndarray:
    """The 8-bit grey image SIFT is run on, from any supported image array.

    Depth first, then colour, so that every type of the same picture gives the same grey image:

    * ``uint8``: as is; ``uint16``: the high byte (``v >> 8``, as ``cv2.imread`` reduces 16-bit
      files; 12-bit data stored in uint16 must be shifted up first, ``img << 4``);
    * other integer types: values must lie in 0..255;
    * float: finite, in [0, 1] (scaled by 255) or else in [0, 255]; rounded to the nearest level;
    * shapes (H, W), (H, W, 1), (H, W, 3) BGR, (H, W, 4) BGRA (OpenCV's channel order; alpha is
      ignored), converted with ``cv2.cvtColor``.

    Raises ``InputError`` (naming ``name``) for other dtypes (bool, complex, object), NaN/inf,
    values outside those ranges, other shapes, or an empty image.
    """
    import cv2

    arr = np.asarray(image)
    if arr.dtype.kind not in "uif":
        raise InputError(f"{name} must be an integer or float image array, got dtype {arr.dtype}")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] in (3, 4))):
        raise InputError(f"{name} must have shape (H, W), (H, W, 1), (H, W, 3) BGR or (H, W, 4) BGRA, "
                         f"got {arr.shape}")
    if arr.size == 0:
        raise InputError(f"{name} is empty (shape {arr.shape})")
    if arr.dtype == np.uint8:
        u8 = arr
    elif arr.dtype == np.uint16:
        u8 = (arr >> 8).astype(np.uint8)
    elif arr.dtype.kind in "ui":
        lo, hi = int(arr.min()), int(arr.max())
        if lo < 0 or hi > 255:
            raise InputError(f"{name} of dtype {arr.dtype} must hold values in 0..255 (uint16 is taken "
                             f"as 16-bit), got {lo}..{hi}")
        u8 = arr.astype(np.uint8)
    else:
        a = arr.astype(np.float64)
        if not np.all(np.isfinite(a)):
            raise InputError(f"{name} contains NaN or inf values")
        lo, hi = float(a.min()), float(a.max())
        if lo < 0 or hi > 255:
            raise InputError(f"a float {name} must hold values in [0, 1] or [0, 255], got {lo:g}..{hi:g}")
        u8 = np.rint(a * 255.0 if hi <= 1.0 else a).astype(np.uint8)
    if u8.ndim == 3:
        u8 = cv2.cvtColor(np.ascontiguousarray(u8), cv2.COLOR_BGR2GRAY if u8.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    return np.ascontiguousarray(u8)


def load_gray(image, name: str = "image") -> np.ndarray:
    """A uint8 grey image from a path or an array (see :func:`as_gray_uint8`).

    A path is read with ``cv2.imread(path)`` (OpenCV's default: 8-bit BGR) and converted like an
    array, so ``detect(path)`` and ``detect(cv2.imread(path))`` see the same grey image.

    Examples
    --------
    >>> load_gray(np.full((2, 3, 3), 0.5)).tolist()    # float colour in [0, 1] -> uint8 grey
    [[128, 128, 128], [128, 128, 128]]
    """
    import cv2

    if isinstance(image, (str, Path)):
        path = Path(image)
        if not path.is_file():
            raise InputError(f"{name} {str(path)!r} does not exist")
        img = cv2.imread(str(path))
        if img is None:
            raise InputError(f"{name} {str(path)!r} could not be read as an image")
        return as_gray_uint8(img, name)
    return as_gray_uint8(image, name)


def sift_params(max_features, contrast_threshold) -> tuple[int, float]:
    """Validated SIFT parameters: ``max_features`` an int >= 0, ``contrast_threshold`` in [0, 1]."""
    return (positive_int(max_features, "max_features", minimum=0),
            real_in_range(contrast_threshold, "contrast_threshold", low=0.0, high=1.0))


def detect(image, max_features: int = 0, contrast_threshold: float = 0.04) -> Features:
    """SIFT keypoints and L2-normalised descriptors.

    Parameters
    ----------
    image : path or ndarray
        A path (read as ``cv2.imread`` does) or an image array: uint8, uint16 (16-bit), other
        integers in 0..255, float in [0, 1] or [0, 255]; grey (H, W) / (H, W, 1), BGR or BGRA
        (see :func:`as_gray_uint8`). The same picture gives the same features in every form.
    max_features : int >= 0, default 0
        Keep at most this many strongest keypoints (0: all), OpenCV's ``nfeatures``. The feature
        cap that bounds EFM on large photographs (the ``fitmatch match`` command uses 8000).
    contrast_threshold : float in [0, 1], default 0.04
        OpenCV SIFT's contrast threshold.

    Returns
    -------
    Features
        Possibly empty (a blank or tiny image has no keypoints).

    Raises
    ------
    InputError
        Unreadable or empty image, unsupported dtype or shape, NaN/inf or out-of-range values,
        bad ``max_features`` / ``contrast_threshold``.

    Examples
    --------
    >>> from fitmatch.datasets.synthetic import textured_plane_pair
    >>> img1, img2, H = textured_plane_pair(seed=0)
    >>> f = detect(img1, max_features=200)
    >>> len(f), f.xy.shape, f.descriptors.shape, f.image_shape
    (200, (200, 2), (200, 128), (360, 480))
    """
    import cv2

    nfeatures, contrast = sift_params(max_features, contrast_threshold)
    gray = load_gray(image)
    sift = cv2.SIFT_create(nfeatures=nfeatures, contrastThreshold=contrast)
    kps, desc = sift.detectAndCompute(gray, None)
    return features_from_keypoints(kps, desc, gray.shape[:2])


def features_from_keypoints(kps, desc, image_shape) -> Features:
    """Features from OpenCV keypoints and descriptors: positions, L2-normalised float32
    descriptors (an empty set of 128-d features when there are none)."""
    if desc is None or len(kps) == 0:
        return Features(np.zeros((0, 2)), np.zeros((0, 128), np.float32), image_shape)
    xy = np.array([k.pt for k in kps], dtype=np.float64)
    desc = desc.astype(np.float32)
    norms = np.linalg.norm(desc, axis=1, keepdims=True)
    desc = desc / np.maximum(norms, 1e-12)
    return Features(xy, desc, image_shape)


_MATCH_METHODS = ("exact", "bf", "flann")


@njit(cache=True)
def _insert_sorted(bv, bi, pos, s, j):  # pragma: no cover - compiled
    """Insert (s, j) into the descending list bv/bi, shifting entries 0..pos-1 down from pos."""
    while pos > 0 and s > bv[pos - 1]:
        bv[pos] = bv[pos - 1]
        bi[pos] = bi[pos - 1]
        pos -= 1
    bv[pos] = s
    bi[pos] = j


# chunk widths of the compiled screen: a chunk of _W1 columns is skipped after one vectorised test
# (any entry above the row's current m-th best?); a chunk with a hit is re-tested in sub-chunks of
# _W2 and only those are scanned entry by entry. A boolean OR vectorises better than a count
# (docs/log/efm.md, "SBR matching at scale"; ~20 of the ~440 chunks of a 28k row are hit)
_W1 = 64
_W2 = 16


@njit(cache=True)
def _scan_range(row, shift, j0, j1, bv, bi, m, thr):  # pragma: no cover - compiled
    """Entry-by-entry insertion of columns [j0, j1) into the descending top-m list; the new m-th."""
    for j in range(j0, j1):
        s = row[j] - shift[j]
        if s > thr:  # strict: a tie keeps the lower column, scanned first
            _insert_sorted(bv, bi, m - 1, s, j)
            thr = bv[m - 1]
    return thr


@njit(cache=True)
def _knn_block(S, shift, A, B, s0, m, k, idx, dist):  # pragma: no cover - compiled
    """Rows ``s0 .. s0 + len(S)`` of the exact kNN from their float32 dot products ``S``.

    Per row of ``S - shift``: the m largest entries by (value descending, column ascending) —
    the float32 screen; then those m candidates by (float64 squared distance ``Σ (A_i − B_c)²``
    ascending, column ascending), the first k written to ``idx`` / ``dist`` (L2 distance).
    """
    n, ncol = S.shape
    d = A.shape[1]
    bi = np.empty(m, np.int64)
    bv = np.empty(m, np.float32)
    ci = np.empty(m, np.int64)
    cd = np.empty(m, np.float64)
    for i in range(n):
        row = S[i]
        for j in range(m):  # the first m columns, insertion-sorted
            _insert_sorted(bv, bi, j, row[j] - shift[j], j)
        thr = bv[m - 1]
        j0 = m
        while j0 + _W1 <= ncol:
            hit = False  # any entry of the chunk above the m-th best: a fixed-length loop, vectorised
            for t in range(_W1):
                hit |= row[j0 + t] - shift[j0 + t] > thr
            if hit:
                for j2 in range(j0, j0 + _W1, _W2):
                    hit = False
                    for t in range(_W2):
                        hit |= row[j2 + t] - shift[j2 + t] > thr
                    if hit:
                        thr = _scan_range(row, shift, j2, j2 + _W2, bv, bi, m, thr)
            j0 += _W1
        thr = _scan_range(row, shift, j0, ncol, bv, bi, m, thr)
        # float64 re-rank of the m candidates: (distance, column) ascending, insertion sort
        a = s0 + i
        for t in range(m):
            c = bi[t]
            acc = 0.0
            for q in range(d):
                x = np.float64(A[a, q]) - np.float64(B[c, q])
                acc += x * x
            pos = t
            while pos > 0 and (acc < cd[pos - 1] or (acc == cd[pos - 1] and c < ci[pos - 1])):
                cd[pos] = cd[pos - 1]
                ci[pos] = ci[pos - 1]
                pos -= 1
            cd[pos] = acc
            ci[pos] = c
        for t in range(k):
            idx[a, t] = ci[t]
            dist[a, t] = np.sqrt(cd[t])


def nearest_descriptors(d1: np.ndarray, d2: np.ndarray, k: int = 2, *, block_bytes: int = 1 << 26,
                        exact_recheck: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Exact k nearest rows of ``d2`` (L2) for every row of ``d1``, by blocked matrix products.

    For unit descriptors ``||a - b||² = ||a||² + ||b||² - 2 a·b``: the dot products of a block of
    rows of ``d1`` with all of ``d2`` are one float32 BLAS product (sgemm into one preallocated
    buffer of at most ``block_bytes``), a compiled kernel keeps the ``k + exact_recheck`` largest
    of ``a·b − ||b||²/2`` per row (ties: lower index; chunks of columns with no entry above the
    row's current m-th best are skipped after one vectorised test), and re-ranks those by their
    distance recomputed in float64 (ties: lower index), so the result does not depend on float32
    rounding of near-equal distances. O(n1·n2·d) time like brute force, O(block·n2) memory.

    Parameters
    ----------
    d1 : ndarray (n1, d)
        Query descriptors.
    d2 : ndarray (n2, d)
        Reference descriptors, n2 >= 1.
    k : int, default 2
        Neighbours per query (capped at n2).
    block_bytes : int, default 64 MiB
        Size of the float32 buffer of dot products (at least one row of ``n2``). Blocks of 500+
        rows keep sgemm near its best throughput.
    exact_recheck : int, default 2
        Extra float32 candidates re-ranked in float64.

    Returns
    -------
    idx : ndarray (n1, k) int64
        Row indices into ``d2``, nearest first.
    dist : ndarray (n1, k) float64
        Their L2 distances.

    Examples
    --------
    >>> import numpy as np
    >>> d2 = np.eye(4, dtype=np.float32)
    >>> d1 = np.array([[0.9, 0.1, 0, 0], [0, 0, 0.2, 0.8]], np.float32)
    >>> idx, dist = nearest_descriptors(d1, d2, k=2)
    >>> idx.tolist()
    [[0, 1], [3, 2]]
    """
    d1 = np.asarray(d1)
    d2 = np.asarray(d2)
    if d1.ndim != 2 or d2.ndim != 2 or d1.shape[1] != d2.shape[1]:
        raise InputError(f"descriptor arrays must be (n, d) with equal d, got {d1.shape} and {d2.shape}")
    if len(d2) == 0:
        raise InputError("d2 is empty: no neighbours to find")
    k = int(k)
    if k < 1:
        raise InputError(f"k must be >= 1, got {k!r}")
    k = min(k, len(d2))
    m = min(k + max(int(exact_recheck), 0), len(d2))
    n1, n2 = len(d1), len(d2)
    idx = np.empty((n1, k), np.int64)
    dist = np.empty((n1, k), np.float64)
    if n1 == 0:
        return idx, dist
    a32 = np.ascontiguousarray(d1, dtype=np.float32)
    b32 = np.ascontiguousarray(d2, dtype=np.float32)
    if d1.dtype == np.float32 and d2.dtype == np.float32:
        A, B = a32, b32  # the float64 re-rank reads the float32 rows (exact widening)
    else:  # the re-rank uses the caller's values (e.g. float64 descriptors), not their float32 copies
        A, B = np.ascontiguousarray(d1, dtype=np.float64), np.ascontiguousarray(d2, dtype=np.float64)
    nb = np.einsum("ij,ij->i", d2, d2, dtype=np.float64)
    # the float32 screen ranks by a.b - ||b||^2/2 (larger = nearer), also for non-unit rows
    half_nb = (0.5 * nb).astype(np.float32)
    rows = max(1, min(n1, int(block_bytes) // (4 * n2)))
    S = np.empty((rows, n2), np.float32)
    bT = b32.T
    for s in range(0, n1, rows):
        e = min(n1, s + rows)
        blk = S[:e - s]
        np.matmul(a32[s:e], bT, out=blk)
        _knn_block(blk, half_nb, A, B, s, m, k, idx, dist)
    return idx, dist


def match_ratio(f1: Features, f2: Features, ratio: float = 0.8, mutual: bool = False,
                method: str = "exact") -> np.ndarray:
    """Second-best-ratio (Lowe) matching of descriptors.

    Parameters
    ----------
    f1, f2 : Features
    ratio : float in (0, 1], default 0.8
        Keep ``i -> j`` when ``dist(i, j) < ratio · dist(i, second nearest)``.
    mutual : bool, default False
        Also require ``i`` to be the nearest of ``j`` in ``f1``.
    method : {"exact", "bf", "flann"}, default "exact"
        ``"exact"``: brute-force L2 by blocked matrix products (:func:`nearest_descriptors`; the
        same result as OpenCV's BFMatcher up to ties and float rounding, faster on large
        images). ``"bf"``: ``cv2.BFMatcher``. ``"flann"``: ``cv2.FlannBasedMatcher`` (5 KD-trees,
        50 checks): approximate, faster still, misses some matches.

    Returns
    -------
    matches : ndarray (k, 2) int64
        Rows ``(i, j)``: feature i of ``f1`` matched to feature j of ``f2``, sorted by i.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.features import Features
    >>> d = np.eye(3, 8, dtype=np.float32)
    >>> f = Features(np.zeros((3, 2)), d)
    >>> match_ratio(f, f).tolist()
    [[0, 0], [1, 1], [2, 2]]
    """
    ratio = fraction(ratio, "ratio")
    check_choice(method, "method", _MATCH_METHODS)
    mutual = check_bool(mutual, "mutual")
    for f, nm in ((f1, "f1"), (f2, "f2")):
        if not isinstance(f, Features):
            raise InputError(f"{nm} must be a Features (fitmatch.detect's result), got {type(f).__name__}")
    if f1.descriptors.shape[1] != f2.descriptors.shape[1]:
        raise InputError(f"descriptor sizes differ: {f1.descriptors.shape[1]} and {f2.descriptors.shape[1]}")
    if len(f1) == 0 or len(f2) < 2:
        return np.zeros((0, 2), np.int64)
    if method == "exact":
        idx, dist = nearest_descriptors(f1.descriptors, f2.descriptors, k=2)
        keep = dist[:, 0] < ratio * dist[:, 1]
        out = np.stack([np.flatnonzero(keep), idx[keep, 0]], axis=1).astype(np.int64)
        if mutual and len(out):
            back, _ = nearest_descriptors(f2.descriptors, f1.descriptors, k=1)
            out = out[back[out[:, 1], 0] == out[:, 0]]
        return out
    import cv2

    if method == "bf":
        matcher = cv2.BFMatcher(cv2.NORM_L2)
    else:
        matcher = cv2.FlannBasedMatcher({"algorithm": 1, "trees": 5}, {"checks": 50})
    q = np.ascontiguousarray(f1.descriptors, np.float32)
    t = np.ascontiguousarray(f2.descriptors, np.float32)
    knn = matcher.knnMatch(q, t, k=2)
    rows = [(m[0].queryIdx, m[0].trainIdx) for m in knn
            if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    out = np.array(rows, dtype=np.int64).reshape(-1, 2)
    if mutual and len(out):
        back = matcher.match(t, q)
        best_back = np.full(len(f2), -1)
        for m in back:
            best_back[m.queryIdx] = m.trainIdx
        out = out[best_back[out[:, 1]] == out[:, 0]]
    return out[np.argsort(out[:, 0], kind="stable")]


def sift_matches(image_a, image_b, ratio: float = 0.8, max_features: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Detect SIFT in two images and ratio-match: ``(src, dst)`` (k, 2) pixel arrays.

    Examples
    --------
    >>> from fitmatch.datasets.synthetic import textured_plane_pair
    >>> from fitmatch.geometry.homography import apply_homography
    >>> img1, img2, H = textured_plane_pair(seed=0)
    >>> src, dst = sift_matches(img1, img2, ratio=0.7, max_features=300)
    >>> err = np.linalg.norm(apply_homography(H, src) - dst, axis=1)
    >>> src.shape[1], bool(np.median(err) < 1.0)
    (2, True)
    """
    ratio = fraction(ratio, "ratio")
    fa, fb = detect(image_a, max_features), detect(image_b, max_features)
    m = match_ratio(fa, fb, ratio)
    return fa.xy[m[:, 0]], fb.xy[m[:, 1]]


def appearance_ok(d1: np.ndarray, d2: np.ndarray, max_angle: float = np.pi / 4) -> np.ndarray:
    """Q(p, q) == 0 test: angle between unit descriptors below ``max_angle`` (rows paired)."""
    cos = np.einsum("ij,ij->i", d1, d2)
    return cos > np.cos(max_angle)
