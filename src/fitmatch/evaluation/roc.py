"""Matching and model-quality metrics of Isack & Boykov, section 5.

ROC attributes of a matching ``M`` against a ground-truth matching ``M_GT`` of left features
``F_l`` and right features ``F_r``:

* P  = |M_GT|, the positives; N = |F_l| |F_r| - P, every other potential match;
* TP = |M ∩ M_GT|, FP = |M \\ M_GT|; TPR = TP / P, FPR = FP / N.

Model quality ``GQ(theta) = STE(theta, f_GT, M_GT) / STE(theta_GT, f_GT, M_GT)``: the summed
symmetric transfer error of an estimated model over the ground-truth matches of one
ground-truth model, divided by that of the ground-truth model itself (1 is the best possible).

Examples
--------
>>> import numpy as np
>>> gt = np.array([[0, 0], [1, 1], [2, 2]])
>>> r = roc_attributes(np.array([[0, 0], [1, 2]]), gt, n_left=3, n_right=3)
>>> r.P, r.N, r.TP, r.FP, round(r.TPR, 3), round(r.FPR, 3)
(3, 6, 1, 1, 0.333, 0.167)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fitmatch.errors import InputError
from fitmatch.geometry.homography import symmetric_transfer_error
from fitmatch.results import Result


@dataclass(frozen=True)
class ROC(Result):
    """ROC attributes of one matching (section 5)."""

    P: int
    N: int
    TP: int
    FP: int
    TPR: float
    FPR: float

    def as_dict(self) -> dict:
        return {"P": self.P, "N": self.N, "TP": self.TP, "FP": self.FP, "TPR": self.TPR, "FPR": self.FPR}


def _pairs(m, name: str) -> np.ndarray:
    arr = np.asarray(m)
    if arr.size == 0:
        return np.zeros((0, 2), np.int64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(f"{name} must have shape (k, 2), got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.equal(np.mod(arr, 1), 0)):
            raise InputError(f"{name} must hold integer feature indices")
    return arr.astype(np.int64)


def roc_attributes(matches, gt_matches, n_left: int, n_right: int) -> ROC:
    """P, N, TP, FP, TPR, FPR of ``matches`` against ``gt_matches`` (rows ``(p, q)``).

    Duplicate rows are counted once. ``n_left`` and ``n_right`` are |F_l| and |F_r|.

    Examples
    --------
    >>> gt = np.array([[0, 0], [1, 1]])
    >>> r = roc_attributes(np.array([[0, 0], [1, 0]]), gt, n_left=2, n_right=2)
    >>> r.P, r.N, r.TP, r.FP, r.TPR, r.FPR
    (2, 2, 1, 1, 0.5, 0.5)
    """
    m = _pairs(matches, "matches")
    g = _pairs(gt_matches, "gt_matches")
    for name, arr in (("matches", m), ("gt_matches", g)):
        if len(arr) and (arr.min() < 0 or arr[:, 0].max() >= n_left or arr[:, 1].max() >= n_right):
            raise InputError(f"{name} has indices outside [0, {n_left}) x [0, {n_right})")
    key = lambda a: set((a[:, 0] * n_right + a[:, 1]).tolist())  # noqa: E731
    km, kg = key(m), key(g)
    P = len(kg)
    N = n_left * n_right - P
    TP = len(km & kg)
    FP = len(km - kg)
    return ROC(P=P, N=N, TP=TP, FP=FP, TPR=TP / P if P else float("nan"), FPR=FP / N if N else float("nan"))


def tp_per_model(matches, gt_matches, gt_labels, n_models: int, n_right: int | None = None) -> np.ndarray:
    """TP of ``matches`` per ground-truth model: how many of model ``k``'s ground-truth matches
    (``gt_labels == k``) are in ``matches``.

    Parameters
    ----------
    matches, gt_matches : array-like (k, 2) int
        Rows ``(p, q)``; duplicates counted once.
    gt_labels : array-like (len(gt_matches),) int
        Model of each ground-truth match, in ``0 .. n_models - 1``.
    n_models : int
    n_right : int, optional
        |F_r| (any bound above every right index; default: from the data).

    Returns
    -------
    ndarray (n_models,) int64

    Examples
    --------
    >>> import numpy as np
    >>> gt = np.array([[0, 0], [1, 1], [2, 2]])
    >>> tp_per_model(np.array([[0, 0], [1, 2], [2, 2]]), gt, [0, 0, 1], n_models=2).tolist()
    [1, 1]
    """
    m = _pairs(matches, "matches")
    g = _pairs(gt_matches, "gt_matches")
    lab = np.asarray(gt_labels, np.int64).reshape(-1)
    if len(lab) != len(g):
        raise InputError(f"gt_labels has {len(lab)} entries for {len(g)} gt_matches")
    n_models = int(n_models)
    if len(lab) and (lab.min() < 0 or lab.max() >= n_models):
        raise InputError(f"gt_labels must lie in [0, {n_models}), got [{lab.min()}, {lab.max()}]")
    base = int(n_right) if n_right is not None else 1 + max(int(m[:, 1].max()) if len(m) else 0,
                                                            int(g[:, 1].max()) if len(g) else 0)
    hit = np.isin(g[:, 0] * base + g[:, 1], m[:, 0] * base + m[:, 1])
    return np.bincount(lab[hit], minlength=n_models).astype(np.int64)


def ste_total(H: np.ndarray, src: np.ndarray, dst: np.ndarray) -> float:
    """``STE(theta, f, M)``: summed symmetric transfer error of H over the pairs ``src[i] <-> dst[i]``.

    Examples
    --------
    >>> ste_total(np.eye(3), np.zeros((2, 2)), np.array([[3., 4.], [0., 0.]]))   # 5 + 5 + 0
    10.0
    """
    return float(np.sum(symmetric_transfer_error(np.asarray(H, float), np.asarray(src, float),
                                                 np.asarray(dst, float))))


def gq(H: np.ndarray, H_gt: np.ndarray, src: np.ndarray, dst: np.ndarray) -> float:
    """``GQ(H) = STE(H, M_GT) / STE(H_GT, M_GT)`` over the ground-truth pairs of one model.

    Examples
    --------
    >>> import numpy as np
    >>> src = np.array([[0., 0.], [10., 0.], [0., 10.], [10., 10.]])
    >>> dst = src + [[0.5, 0.], [-0.5, 0.], [0., 0.5], [0., -0.5]]
    >>> gq(np.eye(3), np.eye(3), src, dst)
    1.0
    """
    den = ste_total(H_gt, src, dst)
    if den <= 0:
        raise InputError("the ground-truth model has zero error on its matches: GQ is undefined")
    return ste_total(H, src, dst) / den


def gq_per_model(models, gt_models, xy1, xy2, gt_matches, gt_labels) -> np.ndarray:
    """GQ of the estimate for every ground-truth model.

    The estimate of ground-truth model ``g`` is the estimated model with the lowest STE over
    ``g``'s ground-truth matches (``inf`` when ``models`` is empty).

    Returns
    -------
    ndarray (len(gt_models),)

    Examples
    --------
    >>> xy1 = np.array([[0., 0.], [10., 0.], [0., 10.]]); xy2 = xy1 + [[1., 0.], [1., 0.], [0., 1.]]
    >>> gt, lab = np.array([[0, 0], [1, 1], [2, 2]]), np.zeros(3, int)
    >>> H_gt = np.array([[1., 0., 1.], [0., 1., 0.], [0., 0., 1.]])
    >>> gq_per_model([np.eye(3), H_gt], [H_gt], xy1, xy2, gt, lab).round(3).tolist()
    [1.0]
    """
    g = _pairs(gt_matches, "gt_matches")
    lab = np.asarray(gt_labels, np.int64)
    out = np.full(len(gt_models), np.inf)
    for k, Hg in enumerate(gt_models):
        sel = g[lab == k]
        if len(sel) == 0 or not len(models):
            continue
        src, dst = xy1[sel[:, 0]], xy2[sel[:, 1]]
        den = ste_total(Hg, src, dst)
        out[k] = min(ste_total(H, src, dst) for H in models) / den
    return out


def summarize(values) -> dict:
    """median / mean / variance (population) of finite-or-not values, as in Tables 1-2.

    Examples
    --------
    >>> summarize([1.0, 2.0, 6.0])
    {'median': 2.0, 'mean': 3.0, 'variance': 4.666666666666667}
    """
    v = np.asarray(values, float)
    return {"median": float(np.median(v)), "mean": float(np.mean(v)), "variance": float(np.var(v))}
