"""Reference baselines the benchmark grids compare against (not part of the public API).

:func:`ransac_homography` is textbook RANSAC (4-point DLT hypotheses, symmetric transfer
error consensus, least-squares refit on the best consensus set). It stands in for the
"EF" rows (PEARL on SIFT matches) of the fit-&-match tables until ``fitmatch.pearl`` exists,
and gives the runner a real, CPU-bound task on ``main``.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> src = rng.uniform(0, 100, (40, 2))
>>> dst = src * 1.5 + 3
>>> dst[:10] = rng.uniform(0, 100, (10, 2))          # 10 outliers
>>> H, inl = ransac_homography(src, dst, 1.0, 200, rng)
>>> int(inl.sum()), bool(inl[:10].any())
(30, False)
"""

from __future__ import annotations

import numpy as np

from fitmatch.errors import InputError


def ransac_homography(src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int,
                      rng: np.random.Generator) -> tuple[np.ndarray | None, np.ndarray]:
    """Best homography by RANSAC and its inlier mask (STE <= threshold).

    Returns ``(None, all False)`` when fewer than 4 matches or no non-degenerate sample.
    """
    from fitmatch.geometry.homography import dlt_homography, symmetric_transfer_error

    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    n = len(src)
    best = np.zeros(n, bool)
    if n < 4:
        return None, best
    for _ in range(int(iterations)):
        idx = rng.choice(n, 4, replace=False)
        try:
            H = dlt_homography(src[idx], dst[idx])
        except InputError:
            continue
        inl = symmetric_transfer_error(H, src, dst) <= threshold
        if inl.sum() > best.sum():
            best = inl
    if best.sum() < 4:
        return None, best
    try:
        H = dlt_homography(src[best], dst[best])
    except InputError:
        return None, best
    return H, symmetric_transfer_error(H, src, dst) <= threshold
