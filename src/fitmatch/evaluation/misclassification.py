"""Misclassification error of a multi-model labelling, as Progressive-X's evaluation defines it.

Predicted labels (each model, and the outlier label) and ground-truth labels (each
structure, and the outlier label 0 as a class like the others) are matched one-to-one so
that the number of agreeing points is maximal (Hungarian algorithm on the confusion
matrix); every point not on a matched pair is an error, and the error is counted over all
points.
"""

from __future__ import annotations

from fitmatch.engines.consensus import matched_count
from fitmatch.validation import labelling_pair


def misclassification(predicted, truth) -> float:
    """Fraction of points misclassified under the best one-to-one label matching.

    Parameters
    ----------
    predicted : array_like of int, shape (N,)
        Any integer labels (e.g. model index, -1 for outliers).
    truth : array_like of int, shape (N,)
        Ground-truth labels (AdelaideRMF: 0 = outlier, k >= 1 = structure k).

    Returns
    -------
    float in [0, 1]

    Examples
    --------
    >>> misclassification([5, 5, -1, 2], [1, 1, 0, 2])
    0.0
    >>> misclassification([0, 0, 0, 0], [1, 1, 2, 0])
    0.5
    """
    p, t = labelling_pair(predicted, truth, "predicted", "truth")
    return float(1.0 - matched_count(p, t) / len(p))
