"""Epipolar bands: which points lie near which lines of one fundamental matrix, without testing
all pairs.

All epipolar lines of a fundamental matrix in one image pass through its epipole, so a point's
distance to a line is ``ρ |sin(φ − θ)|`` in polar coordinates ``(ρ, φ)`` around the epipole, with
``θ`` the line's direction: an angular index (sorted angles per ring of radii) answers a band
query by binary search.

Examples
--------
>>> import numpy as np
>>> lines = np.array([[0., 1., -5.], [0., 1., -50.]])      # y = 5, y = 50 (parallel: epipole at infinity)
>>> pts = np.array([[0., 4.], [10., 20.], [3., 51.]])
>>> i, j = epipolar_band_pairs(lines, pts, 2.0)
>>> sorted(zip(i.tolist(), j.tolist()))
[(0, 0), (1, 2)]
"""

from __future__ import annotations

import numpy as np

_EMPTY_I = np.zeros(0, np.int64)


def epipolar_band_pairs(lines: np.ndarray, pts: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """All ``(i, j)`` with ``pts[j]`` within ``width`` (px) of ``lines[i]``, plus some farther ones.

    The lines ``a x + b y + c = 0`` of one fundamental matrix all pass through its epipole ``e``.
    Points are indexed by their angle ``φ`` (mod π) around ``e`` in rings of radius ``[ρ_k, 2ρ_k)``;
    a point of ring ``k`` within ``width`` of a line through ``e`` at angle ``θ`` has
    ``|sin(φ − θ)| < width / ρ_k``, an angular window found by binary search in the ring's sorted
    angles. An epipole at infinity (parallel lines) indexes the points by their offset along the
    common normal. The result is a superset of the band; the caller filters it exactly.
    """
    m = len(pts)
    if m == 0 or len(lines) == 0:
        return _EMPTY_I.copy(), _EMPTY_I.copy()
    # the common point of the lines: the right null vector of the stacked lines (their epipole)
    u = lines / np.linalg.norm(lines, axis=1, keepdims=True)
    e = np.linalg.eigh(u.T @ u)[1][:, 0]      # the least-squares common point of the lines
    span = float(np.ptp(pts, axis=0).max()) + 1.0
    centre = pts.mean(axis=0)
    if abs(e[2]) < 1e-12 or np.linalg.norm(e[:2] / e[2] - centre) > 1e7 * span:
        n = lines[:, :2] / np.linalg.norm(lines[:, :2], axis=1, keepdims=True)
        n = n * np.sign(n @ n[0])[:, None]   # one orientation for the common normal
        nn = n.mean(axis=0)
        nn /= np.linalg.norm(nn)
        off = pts @ nn
        order = np.argsort(off)
        s = off[order]
        c = lines[:, 2] / np.linalg.norm(lines[:, :2], axis=1) * np.sign(lines[:, :2] @ nn)
        lo = np.searchsorted(s, -c - 2.0 * width, "left")
        hi = np.searchsorted(s, -c + 2.0 * width, "right")
        cnt = hi - lo
        li = np.repeat(np.arange(len(lines)), cnt)
        start = np.repeat(lo - np.r_[0, np.cumsum(cnt)[:-1]], cnt)
        return li, order[np.arange(len(li)) + start]
    ep = e[:2] / e[2]
    d = pts - ep
    rad = np.hypot(d[:, 0], d[:, 1])
    phi = np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi)
    # a line a x + b y + c = 0 through e has direction (-b, a)
    theta = np.mod(np.arctan2(lines[:, 0], -lines[:, 1]), np.pi)
    r0 = max(float(rad.min()), 1e-9)
    ring = np.floor(np.log2(np.maximum(rad, r0) / r0)).astype(np.int64)
    out_i, out_j = [], []
    for k in np.unique(ring):
        members = np.flatnonzero(ring == k)
        rho = r0 * 2.0 ** k
        w = np.pi / 2 if width >= rho else float(np.arcsin(width / rho))
        order = members[np.argsort(phi[members])]
        s = phi[order]
        s2 = np.r_[s, s + np.pi]                 # angles mod π, unrolled once for windows that wrap
        if w >= np.pi / 2:
            lo = np.zeros(len(lines), np.int64)
            cnt = np.full(len(lines), len(order), np.int64)
        else:
            a = np.mod(theta - w, np.pi)
            lo = np.searchsorted(s2, a, "left")
            hi = np.searchsorted(s2, a + 2.0 * w, "right")
            cnt = np.minimum(hi - lo, len(order))
        li = np.repeat(np.arange(len(lines)), cnt)
        pos = np.arange(len(li)) - np.repeat(np.r_[0, np.cumsum(cnt)[:-1]], cnt) + np.repeat(lo, cnt)
        out_i.append(li)
        out_j.append(order[pos % len(order)])
    return np.concatenate(out_i), np.concatenate(out_j)
