"""Misclassification error of a multi-model labelling, as Progressive-X's evaluation defines it.

Predicted labels (each model, and the outlier label) and ground-truth labels (each
structure, and the outlier label 0 as a class like the others) are matched one-to-one so
that the number of agreeing points is maximal (Hungarian algorithm on the confusion
matrix); every point not on a matched pair is an error, and the error is counted over all
points.
"""

from __future__ import annotations

import numpy as np

from fitmatch.engines.consensus import matched_count
from fitmatch.errors import InputError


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
    p = np.asarray(predicted)
    t = np.asarray(truth)
    if p.ndim != 1 or t.shape != p.shape:
        raise InputError(f"predicted and truth must be 1-D of equal length, got shapes {p.shape} and {t.shape}")
    if len(p) == 0:
        raise InputError("predicted and truth are empty")
    if not (np.issubdtype(p.dtype, np.integer) and np.issubdtype(t.dtype, np.integer)):
        raise InputError(f"labels must be integers, got dtypes {p.dtype} and {t.dtype}")
    return float(1.0 - matched_count(p, t) / len(p))
