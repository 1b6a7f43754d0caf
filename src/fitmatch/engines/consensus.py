"""Agreement between labellings of the same points and the consensus of several labellings.

A labelling gives every point an integer label (any values; a label's number means nothing, only
which points share it). Two labellings agree on a point when its labels correspond under the
best one-to-one matching of the two label sets (the matching that maximises the number of such
points: Hungarian algorithm on the confusion matrix). Nothing here knows what the labels mean.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from fitmatch.errors import InputError
from fitmatch.validation import labelling_pair


def matched_count(a, b) -> int:
    """Number of points on which labellings ``a`` and ``b`` agree under the best one-to-one
    matching of their labels.

    Parameters
    ----------
    a, b : array_like of int, shape (N,)
        Two labellings of the same N points.

    Returns
    -------
    int in [0, N]

    Examples
    --------
    >>> matched_count([0, 0, 1, 1, 2], [7, 7, 3, 3, 3])
    4
    """
    a, b = labelling_pair(a, b, "labelling a", "labelling b")
    _, ai = np.unique(a, return_inverse=True)
    _, bi = np.unique(b, return_inverse=True)
    C = np.zeros((int(ai.max()) + 1, int(bi.max()) + 1), dtype=np.int64)
    np.add.at(C, (ai.reshape(-1), bi.reshape(-1)), 1)
    r, c = linear_sum_assignment(C, maximize=True)
    return int(C[r, c].sum())


def agreement(a, b) -> float:
    """Fraction of points on which two labellings agree (``matched_count / N``); symmetric and
    invariant to renaming the labels of either labelling. 1 − agreement is the misclassification
    of one labelling against the other.

    Examples
    --------
    >>> agreement([0, 0, 1, 1], [5, 5, -1, -1])
    1.0
    >>> agreement([0, 0, 0, 0], [1, 1, 2, 2])
    0.5
    """
    return matched_count(a, b) / len(np.asarray(a))


def agreement_matrix(labellings) -> np.ndarray:
    """Pairwise agreements of R labellings of the same points: (R, R), symmetric, ones on the
    diagonal.

    Examples
    --------
    >>> agreement_matrix([[0, 0, 1], [1, 1, 0], [0, 1, 1]]).round(3).tolist()
    [[1.0, 1.0, 0.667], [1.0, 1.0, 0.667], [0.667, 0.667, 1.0]]
    """
    L = [np.asarray(x) for x in labellings]
    if not L:
        raise InputError("labellings is empty")
    R = len(L)
    A = np.eye(R)
    for i in range(R):
        for j in range(i + 1, R):
            A[i, j] = A[j, i] = agreement(L[i], L[j])
    return A


def medoid(labellings, energies=None) -> int:
    """Index of the medoid labelling: the one with the largest summed agreement with the others.

    Ties (e.g. two labellings, or all identical) go to the lowest ``energies`` value when given,
    then to the lowest index.

    Parameters
    ----------
    labellings : sequence of array_like of int, each shape (N,)
    energies : array_like of float, shape (R,), optional

    Returns
    -------
    int

    Examples
    --------
    Three labellings, two of which agree:

    >>> medoid([[0, 0, 1, 1], [0, 1, 1, 1], [4, 4, 2, 2]])
    0
    >>> medoid([[0, 0, 1, 1], [0, 1, 1, 1]], energies=[3.0, 2.0])
    1
    """
    A = agreement_matrix(labellings)
    R = len(A)
    score = A.sum(axis=1) - 1.0
    e = np.zeros(R) if energies is None else np.asarray(energies, dtype=np.float64)
    if e.shape != (R,):
        raise InputError(f"energies must have one value per labelling ({R}), got shape {e.shape}")
    # agreements are multiples of 1/N: compare sums on that grid to make ties exact
    n = len(np.asarray(labellings[0]))
    key = np.rint(score * n).astype(np.int64)
    best = np.flatnonzero(key == key.max())
    return int(best[np.argmin(e[best])])


def vote(labellings, reference: int, outlier: int = -1) -> np.ndarray:
    """Consensus labelling: each point takes the label that most labellings give it, after every
    labelling's labels are matched one-to-one to those of ``labellings[reference]`` (the best
    matching, as in :func:`matched_count`).

    A label without a partner in the reference counts as a vote for ``outlier``, and so does the
    reference's own ``outlier`` label; ties go to the reference's label. The result uses the
    reference's label values (and ``outlier``).

    Parameters
    ----------
    labellings : sequence of array_like of int, each shape (N,)
    reference : int
        Index of the labelling whose labels name the classes.
    outlier : int
        The label that means "no class".

    Returns
    -------
    ndarray of int64, shape (N,)

    Examples
    --------
    The third point is labelled 1 by two of three labellings:

    >>> vote([[0, 0, 0, 1], [4, 4, 5, 5], [2, 2, 3, 3]], reference=0).tolist()
    [0, 0, 1, 1]
    """
    L = [np.asarray(x) for x in labellings]
    if not L:
        raise InputError("labellings is empty")
    if not 0 <= reference < len(L):
        raise InputError(f"reference must index labellings (0..{len(L) - 1}), got {reference!r}")
    ref = L[reference]
    for x in L:
        labelling_pair(ref, x, "the reference labelling", "each labelling")
    ur, ri = np.unique(ref, return_inverse=True)
    ri = ri.reshape(-1)
    is_out = ur == outlier
    K = len(ur)                                  # column K: votes for "no class"
    n = len(ref)
    votes = np.zeros((n, K + 1))
    for x in L:
        ux, xi = np.unique(x, return_inverse=True)
        xi = xi.reshape(-1)
        C = np.zeros((len(ux), K), dtype=np.int64)
        np.add.at(C, (xi, ri), 1)
        r, c = linear_sum_assignment(C, maximize=True)
        to = np.full(len(ux), K)
        to[r] = np.where(is_out[c], K, c)
        votes[np.arange(n), to[xi]] += 1.0
    own = np.where(is_out[ri], K, ri)
    votes[np.arange(n), own] += 0.5              # ties to the reference's label
    v = votes.argmax(axis=1)
    return np.where(v < K, ur[np.minimum(v, K - 1)], outlier).astype(np.int64)
