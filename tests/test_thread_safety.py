"""Public functions called concurrently from a thread pool give exactly the sequential results
(numba kernels, HiGHS / Clarabel instances, OpenCV SIFT/USAC and numpy generators hold no shared
state between calls)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

import fitmatch
from fitmatch.datasets.synthetic import synthetic_pair, textured_plane_pair
from fitmatch.features import match_ratio

from _kslack_helpers import homography_data, line_data


def _fingerprint(value):
    """A comparable form of any result: arrays and dataclass fields, timings dropped."""
    if isinstance(value, np.ndarray):
        return ("a", value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, (list, tuple)):
        return tuple(_fingerprint(v) for v in value)
    if isinstance(value, dict):
        return tuple((k, _fingerprint(v)) for k, v in sorted(value.items())
                     if "second" not in k and k not in ("timings", "times", "seconds"))
    if hasattr(value, "__dataclass_fields__"):
        return tuple((k, _fingerprint(getattr(value, k))) for k in value.__dataclass_fields__
                     if k not in ("seconds", "times", "timings", "update_seconds"))
    if isinstance(value, float) and value != value:
        return "nan"
    return value


def _tasks():
    img1, img2, _ = textured_plane_pair(seed=2, shape=(160, 200))
    f1, f2, _, _ = synthetic_pair(n=60, seed=3)
    tasks = []
    for seed in range(3):
        x, y, _ = line_data(60, 0.3, 0.05, seed)
        src, dst, _ = homography_data(60, 0.4, 1.0, seed)
        tasks += [
            lambda x=x, y=y: fitmatch.kslack(fitmatch.LineFit(x, y, 0.05), k=0.1),
            lambda s=src, d=dst: fitmatch.kslack(fitmatch.Homography(s, d, 1.0), k=0.1, backend="clarabel"),
            lambda s=src, d=dst, seed=seed: fitmatch.find_homography(s, d, 1.0, seed=seed),
            lambda s=src, d=dst, seed=seed: fitmatch.pearl(s, d, threshold=4.0, label_cost=20.0, n_proposals=40,
                                                           seed=seed),
        ]
    tasks += [
        lambda: fitmatch.detect(img1),
        lambda: fitmatch.detect(img2, max_features=200),
        lambda: fitmatch.detect_affine(img1, max_tilt=2.0),
        lambda: match_ratio(fitmatch.detect(img1), fitmatch.detect(img2)),
        lambda: fitmatch.efm(f1, f2, threshold=2.0, label_cost=20.0, seed=1, variant="efm1", n_proposals=50),
    ]
    return tasks


def test_concurrent_calls_equal_sequential():
    tasks = _tasks()
    sequential = [_fingerprint(t()) for t in tasks]
    with ThreadPoolExecutor(max_workers=4) as pool:
        # every task twice, interleaved, so that equal calls also overlap
        futures = [pool.submit(t) for t in tasks + tasks[::-1]]
        concurrent = [_fingerprint(f.result()) for f in futures]
    n = len(tasks)
    for i in range(n):
        assert concurrent[i] == sequential[i], f"task {i} differs when run concurrently"
        assert concurrent[2 * n - 1 - i] == sequential[i], f"task {i} (second copy) differs"
