"""Refit a homography to matched points by minimising the summed symmetric transfer error.

The objective is the geometric part of eq. (2) of Isack & Boykov summed over the matches,
``sum_i ||H p_i - q_i|| + ||H^-1 q_i - p_i||`` (norms, not squares: the energies of the paper are
sums of these distances). It is minimised by Levenberg-Marquardt-type least squares
(:func:`scipy.optimize.least_squares`) on a smoothed square root of each distance, in Hartley
normalised coordinates; the result is returned only if it lowers the exact objective, so a refit
never increases it.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> H = np.array([[1.1, 0.05, 3.], [-0.02, 0.95, -2.], [1e-4, 2e-5, 1.]])
>>> p = rng.uniform(0, 500, (40, 2))
>>> from fitmatch.geometry.homography import apply_homography
>>> q = apply_homography(H, p) + rng.normal(0, 0.3, (40, 2))
>>> H0 = H + np.diag([0.01, -0.01, 0.0])
>>> H1 = refine_homography_ste(H0, p, q)
>>> bool(ste_sum(H1, p, q) < ste_sum(H0, p, q))
True
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from fitmatch.geometry.homography import normalize_scale, normalizing_transform, symmetric_transfer_error

_EPS = 1e-3


def ste_sum(H: np.ndarray, src: np.ndarray, dst: np.ndarray) -> float:
    """``sum_i ||H p_i - q_i|| + ||H^-1 q_i - p_i||`` (``inf`` for a singular H)."""
    if len(src) == 0:
        return 0.0
    return float(np.sum(symmetric_transfer_error(H, src, dst)))


def refine_homography_ste(H: np.ndarray, src: np.ndarray, dst: np.ndarray, max_nfev: int = 200) -> np.ndarray:
    """H (3x3) lowering :func:`ste_sum` from the start ``H``; ``H`` itself if no lower one is found.

    Needs at least 4 matches (returns ``H`` unchanged otherwise).
    """
    src = np.asarray(src, np.float64)
    dst = np.asarray(dst, np.float64)
    H = normalize_scale(np.asarray(H, np.float64))
    if len(src) < 4:
        return H
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    a = src @ T1[:2, :2].T + T1[:2, 2]
    b = dst @ T2[:2, :2].T + T2[:2, 2]
    s2 = T2[0, 0]  # the similarity scale of image 2; errors are measured in pixels below
    s1 = T1[0, 0]
    Hn = T2 @ H @ np.linalg.inv(T1)
    Hn = Hn / np.linalg.norm(Hn)
    x0 = Hn.ravel()

    def resid(x):
        Hx = x.reshape(3, 3)
        ph = a @ Hx[:, :2].T + Hx[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            fa = ph[:, :2] / ph[:, 2:3]
            try:
                Hi = np.linalg.inv(Hx)
            except np.linalg.LinAlgError:
                return np.full(2 * len(a) + 1, 1e6)
            qh = b @ Hi[:, :2].T + Hi[:, 2]
            fb = qh[:, :2] / qh[:, 2:3]
        ef = np.sqrt(np.sum((fa - b) ** 2, axis=1)) / s2
        eb = np.sqrt(np.sum((fb - a) ** 2, axis=1)) / s1
        r = np.concatenate([np.sqrt(np.sqrt(ef ** 2 + _EPS ** 2)), np.sqrt(np.sqrt(eb ** 2 + _EPS ** 2)),
                            [np.sum(x ** 2) - 1.0]])
        r[~np.isfinite(r)] = 1e6
        return r

    try:
        sol = least_squares(resid, x0, method="lm", max_nfev=max_nfev * 9)
    except Exception:  # pragma: no cover - least_squares failure keeps the start
        return H
    Hr = np.linalg.inv(T2) @ sol.x.reshape(3, 3) @ T1
    try:
        Hr = normalize_scale(Hr)
    except Exception:  # pragma: no cover
        return H
    if not np.all(np.isfinite(Hr)):
        return H
    return Hr if ste_sum(Hr, src, dst) < ste_sum(H, src, dst) else H
