"""Public functions called concurrently from a thread pool give exactly the sequential results
(numba kernels, HiGHS / Clarabel instances, OpenCV SIFT/USAC and numpy generators hold no shared
state between calls). Covered: kslack (LineFit, Homography, KnownRotationSfM; HiGHS and Clarabel;
the SfM block working set), kslack_sfm with restoration and refinement, find_homography, pearl,
efm, detect, detect_affine, view_proposals, match_ratio."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

import fitmatch
from fitmatch.algorithms.sfm import kslack_sfm
from fitmatch.datasets.sfm import synthetic_scene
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
                     if "second" not in k and k not in ("times", "timings"))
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
    for seed in range(2):
        scene, _ = synthetic_scene(4, 30, noise=0.3, outlier_fraction=0.1, seed=seed)
        tasks += [
            # the block working set (numba min-max completions) on, then restoration (stacked
            # triangulation) and least-squares refinement
            lambda sc=scene: kslack_sfm(fitmatch.KnownRotationSfM(sc.obs, sc.K, sc.R, 1.0), k=0.1, restore=True,
                                        refine=True, backend="highs-simplex", working_set=True),
            lambda sc=scene: fitmatch.kslack(fitmatch.KnownRotationSfM(sc.obs, sc.K, sc.R, 1.0), k=0.1,
                                             backend="clarabel"),
        ]
    tasks += [
        lambda: fitmatch.view_proposals(img1, img2, 2.0, max_tilt=2.0, seed=1),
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


def test_the_pool_tasks_do_real_work():
    """The SfM and view-proposal tasks above produce non-trivial results (a test of equal empty
    results would prove nothing)."""
    tasks = _tasks()
    sfm = tasks[12]()
    assert sfm.result.n_lps >= 1 and (~sfm.inliers).sum() > 0 and sfm.inliers.sum() > 60
    vp = tasks[16]()
    assert len(vp.models) >= 1
