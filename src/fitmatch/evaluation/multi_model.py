"""Multi-region scenes for the section-4 ground truth, and the per-model scores of a result.

Isack & Boykov's ground truth of a multi-plane scene (section 4, Table 2) needs, per plane, its
region in each image and a starting homography; :func:`fitmatch.evaluation.ground_truth.ground_truth`
then matches the features of each region pair. A :class:`RegionScene` holds the features of both
images with those regions and starts; it is built by

* :func:`merton_scene`: VGG Merton College I (the paper's scene), the facades recovered from
  VGG's cameras and 3-D points (:func:`fitmatch.datasets.merton.merton_planes`): regions are the
  convex hulls of each plane's projected points grown by ``margin`` px, starts the exact
  plane-induced homographies (the paper: manual regions, RANSAC);
* :func:`adelaide_scene`: an AdelaideRMF homography scene, whose labelled matches stand in for
  manually segmented regions (:func:`labelled_regions`: convex hull of each label's points grown
  by ``margin`` px, DLT start);
* :func:`planted_scene`: a synthetic scene of planted planes
  (:func:`fitmatch.datasets.synthetic.planted_plane_features`), regions as for AdelaideRMF
  from the true pairs;
* :func:`single_model_scene`: one region, the whole images (e.g. Graffiti with ``H1toNp``).

:func:`match_scores` scores an estimate (models + matching) against a ground truth: ROC
attributes, GQ of every ground-truth model, TP per ground-truth model.

Examples
--------
>>> from fitmatch.evaluation.multi_model import planted_scene, match_scores
>>> s = planted_scene(seed=0, per_plane=25, n_outliers=10)
>>> s.n_models, s.region_features()          # 25 plane points + outliers inside each region
(2, [(29, 27), (28, 28)])
>>> gt = s.ground_truth(threshold=2.0, n_restarts=1)
>>> sc = match_scores(gt.models, gt.matches, gt, s.f1.xy, s.f2.xy)   # the ground truth scores itself
>>> sc.roc.TPR, sc.gq.tolist(), sc.tp_per_model.tolist() == sc.p_per_model.tolist()
(1.0, [1.0, 1.0], True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fitmatch.errors import InputError
from fitmatch.evaluation.ground_truth import GroundTruth, ground_truth
from fitmatch.evaluation.roc import ROC, gq_per_model, roc_attributes, tp_per_model
from fitmatch.validation import positive_float

__all__ = ["RegionScene", "labelled_regions", "merton_scene", "adelaide_scene", "planted_scene",
           "single_model_scene", "MatchScores", "match_scores"]


@dataclass(frozen=True)
class RegionScene:
    """Features of two images with one region pair and one starting homography per model.

    Attributes
    ----------
    name : str
    f1, f2 : Features
        All features of image 1 and image 2.
    regions : list of (ndarray bool, ndarray bool)
        Per model, which features of f1 / f2 lie in its region (the ``regions`` argument of
        :func:`~fitmatch.evaluation.ground_truth.ground_truth`).
    starts : list of ndarray (3, 3)
        Per model, the starting homography image 1 -> image 2.
    images : tuple
        (image 1, image 2) as paths or arrays where the scene comes from images (empty for
        synthetic features), e.g. for :func:`fitmatch.view_proposals`.
    """

    name: str
    f1: object
    f2: object
    regions: list
    starts: list
    images: tuple = ()

    @property
    def n_models(self) -> int:
        return len(self.starts)

    def region_features(self) -> list:
        """``[(features of f1 in region k, features of f2 in region k), ...]``."""
        return [(int(np.count_nonzero(a)), int(np.count_nonzero(b))) for a, b in self.regions]

    def ground_truth(self, threshold: float = 2.0, n_restarts: int = 5, seed: int = 0, **kwargs) -> GroundTruth:
        """The section-4 ground truth of the scene at threshold ``T`` (keywords as
        :func:`~fitmatch.evaluation.ground_truth.ground_truth`)."""
        return ground_truth(self.f1, self.f2, self.starts, threshold=threshold, regions=self.regions,
                            n_restarts=n_restarts, seed=seed, **kwargs)


def _hull_mask(points: np.ndarray, query: np.ndarray, margin: float, what: str) -> np.ndarray:
    from scipy.spatial import ConvexHull, QhullError

    from fitmatch.datasets.merton import convex_region_mask

    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError) as exc:
        raise InputError(f"{what}: its points span no region (need >= 3 not collinear): {exc}") from None
    return convex_region_mask(points[hull.vertices], query, margin)


def labelled_regions(matches, labels, xy1, xy2, margin: float = 15.0):
    """Regions and starting homographies from labelled correspondences (AdelaideRMF style).

    For each label ``k > 0`` (0 = outlier), in increasing order: the region in each image is the
    convex hull of that label's points grown by ``margin`` px (exact, see
    :func:`fitmatch.datasets.merton.convex_region_mask`), the start the DLT homography of them.

    Parameters
    ----------
    matches : ndarray (n, 4)
        ``x1 y1 x2 y2`` per correspondence.
    labels : ndarray (n,) int
    xy1, xy2 : ndarray (m1, 2), (m2, 2)
        The features to assign to regions.
    margin : float, default 15

    Returns
    -------
    regions : list of (ndarray (m1,) bool, ndarray (m2,) bool)
    starts : list of ndarray (3, 3)

    Examples
    --------
    >>> import numpy as np
    >>> sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10], [5, 5]], float)
    >>> m = np.c_[sq, sq + 100]
    >>> regions, starts = labelled_regions(m, [1] * 5, np.array([[5., 5.], [30., 5.]]),
    ...                                    np.array([[112., 105.]]), margin=3.0)
    >>> regions[0][0].tolist(), regions[0][1].tolist(), np.round(starts[0][:2, 2], 6).tolist()
    ([True, False], [True], [100.0, 100.0])
    """
    from fitmatch.geometry.homography import dlt_homography
    from fitmatch.validation import as_float_array, as_points

    m = as_float_array(matches, "matches")
    if m.ndim != 2 or m.shape[1] != 4:
        raise InputError(f"matches must have shape (n, 4), got {m.shape}")
    lab = np.asarray(labels).reshape(-1)
    if len(lab) != len(m):
        raise InputError(f"labels has {len(lab)} entries for {len(m)} matches")
    q1, q2 = as_points(xy1, "xy1"), as_points(xy2, "xy2")
    margin = positive_float(margin, "margin", allow_zero=True)
    regions, starts = [], []
    for k in sorted(k for k in np.unique(lab) if k > 0):
        mk = m[lab == k]
        regions.append((_hull_mask(mk[:, :2], q1, margin, f"label {k} (image 1)"),
                        _hull_mask(mk[:, 2:], q2, margin, f"label {k} (image 2)")))
        starts.append(dlt_homography(mk[:, :2], mk[:, 2:]))
    if not starts:
        raise InputError("labels holds no label > 0: no region")
    return regions, starts


def single_model_scene(name: str, f1, f2, H) -> RegionScene:
    """One model whose region is the whole of both images, starting from ``H``."""
    return RegionScene(name, f1, f2, [(np.ones(len(f1), bool), np.ones(len(f2), bool))],
                       [np.asarray(H, np.float64)])


def merton_scene(pair=(1, 2), n_planes: int = 2, margin: float = 15.0, max_features: int = 0,
                 **plane_kwargs) -> RegionScene:
    """Merton College I views ``pair`` with SIFT features of both images and the regions and
    plane-induced homographies of its ``n_planes`` dominant planes (the two facades; the first
    is the one with more 3-D points).

    ``margin``: px around each plane's hull; ``max_features``: SIFT cap per image (0: all);
    further keywords go to :func:`fitmatch.datasets.merton.merton_planes`.

    Examples
    --------
    >>> s = merton_scene((1, 2))                        # doctest: +SKIP
    >>> s.name, s.n_models, len(s.f1), len(s.f2)        # doctest: +SKIP
    ('merton1_001-002', 2, 8572, 9278)
    """
    from fitmatch.datasets.merton import merton_planes
    from fitmatch.features import detect

    planes = merton_planes(tuple(pair), n_planes=n_planes, margin=margin, **plane_kwargs)
    f1, f2 = detect(planes.image_a, max_features), detect(planes.image_b, max_features)
    return RegionScene(planes.name, f1, f2, planes.region_masks(f1.xy, f2.xy), list(planes.homographies),
                       images=(planes.image_a, planes.image_b))


def adelaide_scene(scene: str, margin: float = 15.0, max_features: int = 0) -> RegionScene:
    """An AdelaideRMF homography scene: SIFT features of both images, one region and start per
    labelled plane (:func:`labelled_regions` of the scene's labelled matches)."""
    from fitmatch.datasets.image_pairs import adelaide
    from fitmatch.features import detect

    p = adelaide(scene)
    f1, f2 = detect(p.image_a, max_features), detect(p.image_b, max_features)
    regions, starts = labelled_regions(p.matches, p.labels, f1.xy, f2.xy, margin)
    return RegionScene(scene, f1, f2, regions, starts, images=(p.image_a, p.image_b))


def planted_scene(seed: int = 0, n_planes: int = 2, per_plane: int = 60, n_outliers: int = 30,
                  noise: float = 0.3, margin: float = 15.0) -> RegionScene:
    """A synthetic multi-plane scene (:func:`fitmatch.datasets.synthetic.planted_plane_features`):
    regions and starts by :func:`labelled_regions` from its true pairs."""
    from fitmatch.datasets.synthetic import planted_plane_features

    f1, f2, m, lab, _ = planted_plane_features(seed=seed, n_planes=n_planes, per_plane=per_plane,
                                               n_outliers=n_outliers, noise=noise)
    corr = np.c_[f1.xy[m[:, 0]], f2.xy[m[:, 1]]]
    regions, starts = labelled_regions(corr, lab + 1, f1.xy, f2.xy, margin)
    return RegionScene(f"planted_{n_planes}planes_seed{seed}", f1, f2, regions, starts)


@dataclass(frozen=True)
class MatchScores:
    """Scores of one estimate against a ground truth (section 5).

    Attributes
    ----------
    roc : ROC
        P, N, TP, FP, TPR, FPR of the whole matching.
    gq : ndarray (n_gt_models,)
        GQ of each ground-truth model (its best estimated model; ``inf`` without one).
    tp_per_model : ndarray (n_gt_models,) int
        Ground-truth matches of each model found in the matching.
    p_per_model : ndarray (n_gt_models,) int
        Ground-truth matches of each model.
    """

    roc: ROC
    gq: np.ndarray
    tp_per_model: np.ndarray
    p_per_model: np.ndarray

    def found(self, fraction: float = 0.5) -> np.ndarray:
        """Per ground-truth model: at least ``fraction`` of its ground-truth matches found."""
        return self.tp_per_model >= fraction * self.p_per_model

    def metrics(self) -> dict:
        """Flat metrics: ``tp fp tpr fpr p``; ``gq`` (model 1), ``gq_2`` ... (models 2 ...);
        ``tp_k``, ``p_k``, ``found_k`` (1 or 0) per model k = 1, 2, ..."""
        out = {"tp": int(self.roc.TP), "fp": int(self.roc.FP), "tpr": float(self.roc.TPR),
               "fpr": float(self.roc.FPR), "p": int(self.roc.P)}
        found = self.found()
        for i, v in enumerate(self.gq):
            out["gq" if i == 0 else f"gq_{i + 1}"] = float(v)
        for i in range(len(self.gq)):
            out[f"tp_{i + 1}"] = int(self.tp_per_model[i])
            out[f"p_{i + 1}"] = int(self.p_per_model[i])
            out[f"found_{i + 1}"] = int(found[i])
        return out


def match_scores(models, matches, gt: GroundTruth, xy1, xy2) -> MatchScores:
    """ROC attributes, GQ per ground-truth model and TP per ground-truth model of an estimate.

    Parameters
    ----------
    models : list of ndarray (3, 3)
        The estimated homographies.
    matches : ndarray (k, 2) int
        The estimated matching ``(p, q)``.
    gt : GroundTruth
    xy1, xy2 : ndarray
        Positions of all features of image 1 / image 2 (|F_l| = len(xy1), |F_r| = len(xy2)).

    Returns
    -------
    MatchScores
    """
    xy1, xy2 = np.asarray(xy1, np.float64), np.asarray(xy2, np.float64)
    n_models = len(gt.models)
    roc = roc_attributes(matches, gt.matches, len(xy1), len(xy2))
    g = gq_per_model(models, gt.models, xy1, xy2, gt.matches, gt.labels)
    tp = tp_per_model(matches, gt.matches, gt.labels, n_models, n_right=len(xy2))
    p = np.bincount(np.asarray(gt.labels, np.int64), minlength=n_models).astype(np.int64)
    return MatchScores(roc, g, tp, p)
