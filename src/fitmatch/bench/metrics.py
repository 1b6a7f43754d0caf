"""Scores of an estimated homography + inlier set against a :class:`~fitmatch.bench.data.MatchSet`.

* ``gq``: Isack & Boykov's geometric error ratio, mean symmetric transfer error of the
  estimate over the ground-truth correspondences divided by that of the ground-truth H
  (1 is perfect; ``inf`` without an estimate; NaN when the ground-truth H fits those
  correspondences exactly, as CMP's bundle-adjusted points). ``gt_ste``: the numerator (px).
* ``tp``/``fp``: inlier matches that are correct / wrong; ``tpr = tp / n_positive``,
  ``fpr = fp / n_negative`` (see :class:`~fitmatch.bench.data.MatchSet`).

Examples
--------
>>> from fitmatch.bench.data import matches_for
>>> m = matches_for({"name": "synthetic_homography", "n_inliers": 30, "n_outliers": 5}, seed=1)
>>> s = two_view_scores(m.H, m.truth, m, 2.0)
>>> s["tp"], s["fp"], s["tpr"], round(s["gq"], 6)
(30, 0, 1.0, 1.0)
"""

from __future__ import annotations

import numpy as np


def two_view_scores(H, inliers: np.ndarray, pair, threshold: float) -> dict:
    from fitmatch.geometry.homography import symmetric_transfer_error

    inliers = np.asarray(inliers, bool)
    if pair.truth is None:  # no ground truth (e.g. Keble)
        return {}
    tp = int((inliers & pair.truth).sum())
    fp = int((inliers & ~pair.truth).sum())
    if H is None or len(pair.gt_src) == 0:
        gq = est = float("inf")
    else:
        ref = symmetric_transfer_error(pair.H, pair.gt_src, pair.gt_dst).mean()
        est = float(symmetric_transfer_error(H, pair.gt_src, pair.gt_dst).mean())
        # CMP's hand-checked points are bundle-adjusted to the ground-truth H (ref ~ 1e-13 px):
        # no ratio there, only the absolute error gt_ste
        gq = float(est / ref) if ref > 1e-6 else float("nan")
    return {"tp": tp, "fp": fp, "tpr": tp / max(pair.n_positive, 1), "fpr": fp / max(pair.n_negative, 1),
            "gq": gq, "gt_ste": est}
