"""Data sets as the benchmark tasks see them, loaded on the worker and cached per process.

A task receives only a small dataset spec (``{"name": "graf", "target": 3}``); the worker
reads the files from ``FITMATCH_DATA`` (see :func:`fitmatch.datasets.data_root`) the first
time it needs them and keeps them for later tasks, so data are read once per worker and
never pickled per task.

Two-view sets (:func:`matches_for`) give a :class:`MatchSet`:

``synthetic_homography``
    A random homography between two 640x480 views; ``n_inliers`` (200) noisy correspondences
    (Gaussian ``noise`` px, 0.5), ``n_outliers`` (100) uniform random pairs; drawn from the seed.
``graf``
    Oxford Graffiti img1 -> img``target``: SIFT on both images, Lowe ratio matching at the
    task's ``ratio``; a match is true when its symmetric transfer error under the ground-truth
    H is <= ``gt_threshold`` px (default 2); the ground-truth matching is the set of mutual
    nearest feature pairs within that bound.
``cmp``
    A CMP homogr pair (``pair``): its shipped tentative matches, scored like ``graf``; the
    ground-truth correspondences are the hand-checked points.
``keble``
    VGG Keble ``a`` -> ``b`` (default a, b): SIFT + ratio matching; no ground truth (``truth``
    and ``H`` are None).

:func:`line_data` gives the synthetic 2-D line data of the K-slack paper's Figs. 1-3
(``synthetic_line``: ``n`` points (100), ``outlier_fraction`` (0.2), inlier noise uniform in
+-``noise`` (0.04) about y = 0.5 x + 0.2 on x in [0, 1], outliers uniform in y in [-1, 2]).

Examples
--------
>>> m = matches_for({"name": "synthetic_homography", "n_inliers": 20, "n_outliers": 10}, seed=0)
>>> m.src.shape, int(m.truth.sum()), m.n_positive
((30, 2), 20, 20)
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from fitmatch.errors import InputError


@dataclass(frozen=True)
class MatchSet:
    """Tentative matches of one image pair with the ground truth needed to score them.

    Attributes
    ----------
    src, dst : ndarray (n, 2)
        The tentative matches (image A, image B pixels).
    truth : ndarray (n,) bool or None
        Which tentative matches are correct (None: unknown).
    H : ndarray (3, 3) or None
        Ground-truth homography A -> B.
    gt_src, gt_dst : ndarray (m, 2)
        Ground-truth correspondences (used for the GQ ratio).
    n_positive : int
        Size of the ground-truth matching (denominator of TPR).
    n_negative : int
        Number of wrong candidate pairs (denominator of FPR).
    """

    src: np.ndarray
    dst: np.ndarray
    truth: np.ndarray
    H: np.ndarray
    gt_src: np.ndarray
    gt_dst: np.ndarray
    n_positive: int
    n_negative: int


def _synthetic(n_inliers=200, n_outliers=100, noise=0.5, width=640.0, height=480.0, *, seed: int) -> MatchSet:
    from fitmatch.geometry.homography import apply_homography, dlt_homography

    rng = np.random.default_rng(seed)
    corners = np.array([[0, 0], [width, 0], [width, height], [0, height]], float)
    moved = corners + rng.uniform(-0.15, 0.15, size=(4, 2)) * [width, height]
    H = dlt_homography(corners, moved)
    n_inliers, n_outliers = int(n_inliers), int(n_outliers)
    size = np.array([width, height])
    src_in = rng.uniform(0, 1, size=(n_inliers, 2)) * size
    clean = apply_homography(H, src_in)
    dst_in = clean + rng.normal(0, float(noise), size=clean.shape)
    src_out = rng.uniform(0, 1, size=(n_outliers, 2)) * size
    dst_out = rng.uniform(0, 1, size=(n_outliers, 2)) * size
    order = rng.permutation(n_inliers + n_outliers)
    src = np.vstack([src_in, src_out])[order]
    dst = np.vstack([dst_in, dst_out])[order]
    truth = np.r_[np.ones(n_inliers, bool), np.zeros(n_outliers, bool)][order]
    return MatchSet(src, dst, truth, H, src_in, dst_in, n_inliers, max(n_outliers, 1))


@functools.lru_cache(maxsize=16)
def _graf_features(target: int):
    from fitmatch.datasets.image_pairs import oxford_graf
    from fitmatch.features import detect

    pair = oxford_graf(target)
    return pair, detect(pair.image_a), detect(pair.image_b)


@functools.lru_cache(maxsize=16)
def _graf_ground_truth(target: int, gt_threshold: float):
    from fitmatch.geometry.homography import apply_homography
    from scipy.spatial import cKDTree

    pair, fa, fb = _graf_features(target)
    proj = apply_homography(pair.H, fa.xy)
    d_ab, j = cKDTree(fb.xy).query(proj)
    back = apply_homography(np.linalg.inv(pair.H), fb.xy)
    d_ba, i = cKDTree(fa.xy).query(back)
    idx = np.arange(len(fa))
    mutual = (i[j] == idx) & (d_ab + d_ba[j] <= gt_threshold)
    return fa.xy[mutual], fb.xy[j[mutual]]


def _graf(target=3, gt_threshold=2.0, *, ratio: float) -> MatchSet:
    from fitmatch.features import match_ratio
    from fitmatch.geometry.homography import symmetric_transfer_error

    pair, fa, fb = _graf_features(int(target))
    gt_src, gt_dst = _graf_ground_truth(int(target), float(gt_threshold))
    m = match_ratio(fa, fb, ratio)
    src, dst = fa.xy[m[:, 0]], fb.xy[m[:, 1]]
    truth = symmetric_transfer_error(pair.H, src, dst) <= float(gt_threshold)
    n_pos = len(gt_src)
    return MatchSet(src, dst, truth, pair.H, gt_src, gt_dst, n_pos, len(fa) * len(fb) - n_pos)


@functools.lru_cache(maxsize=16)
def _cmp_pair(name: str):
    from fitmatch.datasets.image_pairs import cmp_homogr

    return cmp_homogr(name)


def _cmp(pair="graf", gt_threshold=2.0) -> MatchSet:
    from fitmatch.geometry.homography import symmetric_transfer_error

    p = _cmp_pair(str(pair))
    src, dst = p.matches[:, :2], p.matches[:, 2:]
    truth = symmetric_transfer_error(p.H, src, dst) <= float(gt_threshold)
    return MatchSet(src, dst, truth, p.H, p.gt_points[:, :2], p.gt_points[:, 2:],
                    int(truth.sum()), max(int((~truth).sum()), 1))


@functools.lru_cache(maxsize=8)
def _keble_features(a: str, b: str):
    from fitmatch.datasets.image_pairs import keble
    from fitmatch.features import detect

    pair = keble(a, b)
    return detect(pair.image_a), detect(pair.image_b)


def _keble(a="a", b="b", *, ratio: float) -> MatchSet:
    from fitmatch.features import match_ratio

    fa, fb = _keble_features(str(a), str(b))
    m = match_ratio(fa, fb, ratio)
    empty = np.zeros((0, 2))
    return MatchSet(fa.xy[m[:, 0]], fb.xy[m[:, 1]], None, None, empty, empty, 0, 0)


@dataclass(frozen=True)
class LineData:
    x: np.ndarray
    y: np.ndarray
    truth: np.ndarray  # True = inlier


def line_data(dataset: dict, seed: int = 0) -> LineData:
    """The ``synthetic_line`` data set of a dataset spec, drawn from ``seed`` (see above).

    Examples
    --------
    >>> d = line_data({"name": "synthetic_line", "n": 50, "outlier_fraction": 0.2}, seed=0)
    >>> d.x.shape, int((~d.truth).sum())
    ((50,), 10)
    """
    args = {k: v for k, v in dataset.items() if k != "name"}
    if dataset.get("name") != "synthetic_line":
        raise InputError(f"dataset name {dataset.get('name')!r} is not a line data set; known: synthetic_line")
    extra = set(args) - {"n", "outlier_fraction", "noise"}
    if extra:
        raise InputError(f"dataset synthetic_line: unknown arguments {sorted(extra)}")
    n = int(args.get("n", 100))
    frac = float(args.get("outlier_fraction", 0.2))
    noise = float(args.get("noise", 0.04))
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, n)
    y = 0.5 * x + 0.2 + rng.uniform(-noise, noise, n)
    n_out = int(round(frac * n))
    out = rng.choice(n, n_out, replace=False)
    y[out] = rng.uniform(-1, 2, n_out)
    truth = np.ones(n, bool)
    truth[out] = False
    return LineData(x, y, truth)


@functools.lru_cache(maxsize=4)
def _sfm_loaded(name: str):
    from fitmatch.datasets.sfm import load

    return load(name)


def sfm_data(dataset: dict, seed: int = 0):
    """``(SfMData, planted)`` of an SfM dataset spec (see :func:`fitmatch.bench.tasks` ``kslack.sfm``);
    ``planted`` is the mask of perturbed / outlier observations, or None for clean real data.

    Examples
    --------
    >>> scene, planted = sfm_data({"name": "synthetic_sfm", "n_cameras": 4, "n_points": 30,
    ...                            "outlier_fraction": 0.1}, seed=0)
    >>> scene.n_cameras, int(planted.sum()) == round(0.1 * scene.n_obs)
    (4, True)
    """
    from fitmatch.datasets import sfm

    args = {k: v for k, v in dataset.items() if k != "name"}
    frac = float(args.pop("perturb", 0.0))
    px = float(args.pop("perturb_px", 5.0))
    name = str(dataset.get("name"))
    if name == "synthetic_sfm":
        extra = set(args) - {"n_cameras", "n_points", "outlier_fraction", "noise"}
        if extra:
            raise InputError(f"dataset synthetic_sfm: unknown arguments {sorted(extra)}")
        scene, planted = sfm.synthetic_scene(int(args.get("n_cameras", 5)), int(args.get("n_points", 100)),
                                             noise=float(args.get("noise", 0.3)),
                                             outlier_fraction=float(args.get("outlier_fraction", 0.1)), seed=seed)
    else:
        if args:
            raise InputError(f"dataset {name}: unknown arguments {sorted(args)} (perturb, perturb_px allowed)")
        if name.lower() not in sfm.LOADERS:
            raise InputError(f"dataset name {name!r} is not an SfM data set; known: synthetic_sfm, "
                             f"{', '.join(sorted(sfm.LOADERS))}")
        scene, planted = _sfm_loaded(name.lower()), None
    if frac > 0:
        scene, mask = sfm.perturb(scene, frac, px, seed=seed)
        planted = mask if planted is None else (planted | mask)
    return scene, planted


@dataclass(frozen=True)
class FMPair:
    """Features of two images and their section-4 ground truth (fit-&-match tasks).

    ``gt`` has one model per region of the scene (one for ``graf`` and ``synthetic_pair``, one
    per plane for ``merton``, ``adelaide`` and ``synthetic_planes``); ``region_features``: the
    features of each image in each region."""

    f1: object
    f2: object
    gt: object
    gt_seconds: float
    name: str = ""
    region_features: tuple = ()


_FM_SETS = "graf, merton, adelaide, synthetic_planes, synthetic_pair"


def _args(spec: dict, name: str, allowed: dict) -> dict:
    extra = set(spec) - set(allowed)
    if extra:
        raise InputError(f"dataset {name}: unknown arguments {sorted(extra)}; allowed {sorted(allowed)}")
    return {k: spec.get(k, v) for k, v in allowed.items()}


@functools.lru_cache(maxsize=8)
def _fm_scene_cached(key: str, max_features: int):
    """The :class:`fitmatch.evaluation.multi_model.RegionScene` of a dataset spec (features
    detected once per worker, shared by every T)."""
    import json

    from fitmatch.evaluation import multi_model as mm

    spec = json.loads(key)
    name = spec.pop("name")
    if name == "graf":
        from fitmatch.datasets.image_pairs import oxford_graf
        from fitmatch.features import detect

        a = _args(spec, "graf", {"target": 3})
        p = oxford_graf(int(a["target"]))
        return mm.single_model_scene(f"graf1-{int(a['target'])}", detect(p.image_a, max_features),
                                     detect(p.image_b, max_features), p.H)
    if name == "merton":
        a = _args(spec, "merton", {"a": 1, "b": 2, "n_planes": 2, "margin": 15.0})
        return mm.merton_scene((int(a["a"]), int(a["b"])), n_planes=int(a["n_planes"]),
                               margin=float(a["margin"]), max_features=max_features)
    if name == "adelaide":
        a = _args(spec, "adelaide", {"scene": "oldclassicswing", "margin": 15.0})
        return mm.adelaide_scene(str(a["scene"]), margin=float(a["margin"]), max_features=max_features)
    if name == "synthetic_planes":
        a = _args(spec, "synthetic_planes", {"seed": 0, "n_planes": 2, "per_plane": 60, "n_outliers": 30,
                                             "noise": 0.3, "margin": 15.0})
        return mm.planted_scene(seed=int(a["seed"]), n_planes=int(a["n_planes"]), per_plane=int(a["per_plane"]),
                                n_outliers=int(a["n_outliers"]), noise=float(a["noise"]), margin=float(a["margin"]))
    raise InputError(f"dataset name {name!r} is not a fit-&-match data set; known: {_FM_SETS}")


@functools.lru_cache(maxsize=16)
def _fm_pair_cached(key: str, T: float, max_features: int, gt_restarts: int) -> FMPair:
    import json
    import time

    from fitmatch.evaluation.ground_truth import GroundTruth

    spec = json.loads(key)
    if spec.get("name") == "synthetic_pair":
        from fitmatch.algorithms.efm import synthetic_pair

        spec.pop("name")
        f1, f2, H, gt = synthetic_pair(**spec)
        gt = np.asarray(gt, np.int64)
        return FMPair(f1, f2, GroundTruth(matches=gt, labels=np.zeros(len(gt), np.int64), models=[H],
                                          objective=[], restart_objectives=[]), 0.0, "synthetic_pair",
                      ((len(f1), len(f2)),))
    scene = _fm_scene_cached(key, max_features)
    t = time.perf_counter()
    gt = scene.ground_truth(threshold=T, n_restarts=gt_restarts, seed=0)
    return FMPair(scene.f1, scene.f2, gt, time.perf_counter() - t, scene.name, tuple(scene.region_features()))


def fm_pair(dataset: dict, T: float = 2.0, max_features: int = 0, gt_restarts: int = 5) -> FMPair:
    """Features + section-4 ground truth of a fit-&-match dataset spec, cached per worker process.

    ``graf`` (``target``, default 3)
        Oxford Graffiti img1 -> img``target``: one region (the whole images), start ``H1toNp``.
    ``merton`` (``a``, ``b``: the views, default 1, 2; ``n_planes`` 2; ``margin`` 15 px)
        VGG Merton College I, the paper's Table 2 scene: one region per facade, start its exact
        plane-induced homography (:func:`fitmatch.evaluation.multi_model.merton_scene`).
    ``adelaide`` (``scene``, default oldclassicswing; ``margin`` 15 px)
        An AdelaideRMF scene, one region per labelled plane (:func:`~fitmatch.evaluation.multi_model.adelaide_scene`).
    ``synthetic_planes`` (``seed``, ``n_planes`` 2, ``per_plane`` 60, ``n_outliers`` 30, ``noise`` 0.3, ``margin``)
        Planted planes (:func:`~fitmatch.evaluation.multi_model.planted_scene`); the scene's own
        ``seed``, not the task's.
    ``synthetic_pair`` (arguments of :func:`fitmatch.algorithms.efm.synthetic_pair`)
        One planted model; its planted truth is the ground truth (no section-4 run).

    The section-4 ground truth (:func:`fitmatch.evaluation.ground_truth.ground_truth`, one model
    per region, ``gt_restarts`` runs each, seed 0) is computed at the task's threshold ``T``;
    ``max_features`` caps SIFT per image (0: all).

    Examples
    --------
    >>> p = fm_pair({"name": "synthetic_planes", "per_plane": 20, "n_outliers": 6}, T=2.0, gt_restarts=1)
    >>> len(p.gt.models), np.bincount(p.gt.labels).tolist()
    (2, [20, 20])
    """
    import json

    try:
        return _fm_pair_cached(json.dumps(dataset, sort_keys=True), float(T), int(max_features), int(gt_restarts))
    except TypeError as exc:
        raise InputError(f"dataset {dataset!r}: bad arguments ({exc})") from exc


def matches_for(dataset: dict, ratio: float = 0.8, seed: int = 0) -> MatchSet:
    """The :class:`MatchSet` of a two-view dataset spec (see the module docstring)."""
    args = {k: v for k, v in dataset.items() if k != "name"}
    name = dataset.get("name")
    try:
        if name == "synthetic_homography":
            return _synthetic(**args, seed=seed)
        if name == "graf":
            return _graf(**args, ratio=ratio)
        if name == "cmp":
            return _cmp(**args)
        if name == "keble":
            return _keble(**args, ratio=ratio)
    except TypeError as exc:
        raise InputError(f"dataset {dataset!r}: bad arguments ({exc})") from exc
    raise InputError(f"dataset name {name!r} is not a two-view data set; "
                     "known: synthetic_homography, graf, cmp, keble")
