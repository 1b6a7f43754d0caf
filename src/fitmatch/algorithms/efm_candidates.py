"""Candidate matches and matching costs of the fit-&-match energies (Isack & Boykov, eqs. 1-2).

For a homography ``H`` (image 1 -> image 2) the matching score of left feature ``p`` and right
feature ``q`` is

    D_pq(H) = ||H p - q|| + ||H^-1 q - p|| + Q(p, q)                                    (2)

with the appearance penalty ``Q = 0`` when the angle between the (unit) descriptors is below
``pi/4`` and ``inf`` otherwise (:func:`fitmatch.features.appearance_ok`). Because every pair can
also go to the outlier model at cost ``T``, a pair with ``D_pq >= T`` is never better than the
outlier model; only pairs with ``D_pq < T`` need to be stored. Since ``D_pq >= ||H p - q||`` all
such pairs lie within distance ``T`` of ``H p``: they are found exactly with a k-d tree on the
right features (no approximation is involved unless ``max_per_left`` is set).

The sparse layout produced here is the one the assignment engine consumes
(:mod:`fitmatch.assignment`): for each model ``h`` three aligned 1-D arrays
``(left_idx, right_idx, cost)`` sorted by ``(left_idx, right_idx)``.

Examples
--------
>>> import numpy as np
>>> from fitmatch.algorithms.efm_candidates import model_candidates
>>> xy1 = np.array([[0., 0.], [10., 0.], [0., 10.]])
>>> xy2 = xy1 + [5., 0.]
>>> d = np.eye(3, 4)                        # unit descriptors, all mutually orthogonal
>>> H = np.array([[1., 0, 5], [0, 1, 0], [0, 0, 1]])
>>> l, r, c = model_candidates(H, xy1, xy2, d, d, threshold=2.0)
>>> l.tolist(), r.tolist(), c.round(6).tolist()
([0, 1, 2], [0, 1, 2], [0.0, 0.0, 0.0])
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from fitmatch.assignment import SparseAssignment
from fitmatch.geometry.homography import apply_homography
from fitmatch.geometry.ste_refine import refine_homography_ste

_EMPTY_I = np.zeros(0, np.int64)
_EMPTY_F = np.zeros(0, np.float64)
# |cos - cos(max_angle)| below which the gate kernel's dot product is redone as before (einsum),
# far above the rounding difference of two summation orders of 128 unit-vector products (~1e-14)
_GATE_BAND = 1e-9


@njit(cache=True, nogil=True)
def _dot(u, v):  # pragma: no cover - compiled
    """``u · v`` in four independent sums (instruction-level parallelism)."""
    d = len(u)
    d4 = d - d % 4
    s0 = s1 = s2 = s3 = 0.0
    for j in range(0, d4, 4):
        s0 += u[j] * v[j]
        s1 += u[j + 1] * v[j + 1]
        s2 += u[j + 2] * v[j + 2]
        s3 += u[j + 3] * v[j + 3]
    for j in range(d4, d):
        s0 += u[j] * v[j]
    return (s0 + s1) + (s2 + s3)


@njit(cache=True, nogil=True)
def _gate_kernel(desc1, desc2, left_idx, right_idx, cos_min, band, ok, near):  # pragma: no cover - compiled
    for k in range(len(left_idx)):
        s = _dot(desc1[left_idx[k]], desc2[right_idx[k]])
        ok[k] = s > cos_min
        near[k] = abs(s - cos_min) <= band


@njit(cache=True, nogil=True)
def _grid_build(xy2, r):  # pragma: no cover - compiled
    """Right features bucketed in square cells of side ``2 r`` (at most about 4 cells per point):
    ``(x0, y0, cell, nx, ny, start, items)``, the features of cell ``(cx, cy)`` being
    ``items[start[cy * nx + cx]:start[cy * nx + cx + 1]]`` in increasing index order."""
    n = xy2.shape[0]
    x0, y0 = xy2[0, 0], xy2[0, 1]
    x1, y1 = x0, y0
    for j in range(n):
        x0 = min(x0, xy2[j, 0]); x1 = max(x1, xy2[j, 0])
        y0 = min(y0, xy2[j, 1]); y1 = max(y1, xy2[j, 1])
    cell = 2.0 * r
    if not (cell > 0.0):
        cell = 1.0
    while (np.floor((x1 - x0) / cell) + 1.0) * (np.floor((y1 - y0) / cell) + 1.0) > 4.0 * n + 16.0:
        cell *= 2.0
    nx = int(np.floor((x1 - x0) / cell)) + 1
    ny = int(np.floor((y1 - y0) / cell)) + 1
    start = np.zeros(nx * ny + 1, np.int64)
    cid = np.empty(n, np.int64)
    for j in range(n):
        cx = min(int(np.floor((xy2[j, 0] - x0) / cell)), nx - 1)
        cy = min(int(np.floor((xy2[j, 1] - y0) / cell)), ny - 1)
        cid[j] = cy * nx + cx
        start[cid[j] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(n, np.int64)
    for j in range(n):
        items[fill[cid[j]]] = j
        fill[cid[j]] += 1
    return x0, y0, cell, nx, ny, start, items


@njit(cache=True, nogil=True)
def _grid_span(h, r, origin, cell, n):  # pragma: no cover - compiled
    """Cells ``[lo, hi]`` (clamped to ``0..n-1``; ``lo > hi`` if none) holding every coordinate
    within ``r`` of ``h``, with a margin far above rounding (the caller re-tests exactly)."""
    m = 1e-6 * r + 1e-12 * abs(h)
    a = np.floor((h - r - m - origin) / cell)
    b = np.floor((h + r + m - origin) / cell)
    if b < 0.0 or a > n - 1.0:
        return 1, 0
    return int(max(a, 0.0)), int(min(b, n - 1.0))


@njit(cache=True, nogil=True)
def _grid_near(hx, hy, r, r2, xy2, x0, y0, cell, nx, ny, start, items, buf):  # pragma: no cover - compiled
    """Right features ``j`` with ``fl(hx - r) <= x_j <= fl(hx + r)`` and ``dx^2 + dy^2 <= r^2``
    (the test of the former x-sorted strip search, exactly) into ``buf``; returns their number."""
    xlo, xhi = hx - r, hx + r
    ax, bx = _grid_span(hx, r, x0, cell, nx)
    ay, by = _grid_span(hy, r, y0, cell, ny)
    m = 0
    for cy in range(ay, by + 1):
        for cx in range(ax, bx + 1):
            c = cy * nx + cx
            for t in range(start[c], start[c + 1]):
                j = items[t]
                xj = xy2[j, 0]
                if xj < xlo or xj > xhi:
                    continue
                dx = hx - xj
                dy = hy - xy2[j, 1]
                if dx * dx + dy * dy <= r2:
                    buf[m] = j
                    m += 1
    return m


@njit(cache=True, nogil=True)
def _pair_ste(hx, hy, px, py, xy2, gp, j):  # pragma: no cover - compiled
    """Symmetric transfer error of the pair (p, xy2[j]) from ``H p = (hx, hy)`` and
    ``H^-1 xy2[j] = gp[j]``: the one cost both candidate kernels decide on."""
    dx = hx - xy2[j, 0]
    dy = hy - xy2[j, 1]
    ex = gp[j, 0] - px
    ey = gp[j, 1] - py
    return np.sqrt(dx * dx + dy * dy) + np.sqrt(ex * ex + ey * ey)


@njit(cache=True, nogil=True)
def _candidate_kernel(rows, hp, xy1, xy2, gp, desc1, desc2, r, cos_min, band):  # pragma: no cover - compiled
    """The pairs of :func:`model_candidates`: right features ``q`` with ``fl(hx - r) <= q_x <=
    fl(hx + r)`` and ``||Hp - q||^2 <= r^2`` (found through :func:`_grid_build`'s cells), then
    ``D = ||Hp - q|| + ||H^-1 q - p|| < r`` and the gate as in :func:`pair_costs` (``hp``, ``gp``:
    the projections of all left / right features, computed by the caller)."""
    cap = max(16, 4 * len(rows))
    li = np.empty(cap, np.int64)
    ri = np.empty(cap, np.int64)
    cc = np.empty(cap, np.float64)
    near = np.empty(cap, np.bool_)
    n = 0
    n_near = 0
    r2 = r * r
    buf = np.empty(xy2.shape[0], np.int64)
    x0, y0, cell, nx, ny, start, items = _grid_build(xy2, r)
    for k in range(len(rows)):
        i = rows[k]
        hx, hy = hp[k, 0], hp[k, 1]
        m = _grid_near(hx, hy, r, r2, xy2, x0, y0, cell, nx, ny, start, items, buf)
        n_near += m
        if m == 0:
            continue
        js = np.sort(buf[:m])
        px, py = xy1[i, 0], xy1[i, 1]
        for t in range(m):
            j = js[t]
            c = _pair_ste(hx, hy, px, py, xy2, gp, j)
            if not (c < r):   # NaN / inf / too far: never kept
                continue
            s = _dot(desc1[i], desc2[j])
            nr = abs(s - cos_min) <= band
            if not (s > cos_min) and not nr:
                continue
            if n == cap:
                cap *= 2
                li2 = np.empty(cap, np.int64); li2[:n] = li[:n]; li = li2
                ri2 = np.empty(cap, np.int64); ri2[:n] = ri[:n]; ri = ri2
                cc2 = np.empty(cap, np.float64); cc2[:n] = cc[:n]; cc = cc2
                nn2 = np.empty(cap, np.bool_); nn2[:n] = near[:n]; near = nn2
            li[n] = i
            ri[n] = j
            cc[n] = c
            near[n] = nr
            n += 1
    return li[:n], ri[:n], cc[:n], near[:n], n_near


@njit(cache=True, nogil=True)
def _left_count_kernel(rows, hp, xy1, xy2, gp, desc1, desc2, r, cos_min, band):  # pragma: no cover - compiled
    """Which rows have a pair of :func:`_candidate_kernel` (same arithmetic, same decisions), stopping
    at the first pair of a row that passes the gate clearly; pairs on the gate (``near``) are
    returned for the caller to decide. ``n_near`` counts the pairs within ``r`` of ``H p`` seen
    (the kernel's count)."""
    found = np.zeros(len(rows), np.bool_)
    pend_k = np.empty(16, np.int64)
    pend_j = np.empty(16, np.int64)
    n_pend = 0
    n_near = 0
    r2 = r * r
    buf = np.empty(xy2.shape[0], np.int64)
    x0, y0, cell, nx, ny, start, items = _grid_build(xy2, r)
    for k in range(len(rows)):
        i = rows[k]
        hx, hy = hp[k, 0], hp[k, 1]
        m = _grid_near(hx, hy, r, r2, xy2, x0, y0, cell, nx, ny, start, items, buf)
        n_near += m
        px, py = xy1[i, 0], xy1[i, 1]
        for t in range(m):
            j = buf[t]
            c = _pair_ste(hx, hy, px, py, xy2, gp, j)
            if not (c < r):
                continue
            s = _dot(desc1[i], desc2[j])
            if abs(s - cos_min) <= band:
                if n_pend == len(pend_k):
                    pk = np.empty(2 * n_pend, np.int64); pk[:n_pend] = pend_k; pend_k = pk
                    pj = np.empty(2 * n_pend, np.int64); pj[:n_pend] = pend_j; pend_j = pj
                pend_k[n_pend] = k
                pend_j[n_pend] = j
                n_pend += 1
                continue
            if s > cos_min:
                found[k] = True
                break
    return found, pend_k[:n_pend], pend_j[:n_pend], n_near


def appearance_gate(desc1: np.ndarray, desc2: np.ndarray, left_idx: np.ndarray, right_idx: np.ndarray,
                    max_angle: float = np.pi / 4) -> np.ndarray:
    """``cos(angle) > cos(max_angle)`` of the descriptor pairs ``(left_idx[k], right_idx[k])`` (Q = 0).

    The dot products are taken in a compiled loop without gathering the descriptor rows; the
    few within ``1e-9`` of the gate are recomputed by ``einsum`` over the gathered rows, so the
    decision is exactly that of ``einsum("ij,ij->i", desc1[left_idx], desc2[right_idx]) > cos``.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.array([[1., 0.], [0., 1.], [np.sqrt(.5), np.sqrt(.5)]])
    >>> appearance_gate(d, d, np.array([0, 0, 2]), np.array([0, 1, 0])).tolist()
    [True, False, False]
    """
    d1 = np.ascontiguousarray(desc1, np.float64)
    d2 = np.ascontiguousarray(desc2, np.float64)
    left_idx = np.ascontiguousarray(left_idx, np.int64)
    right_idx = np.ascontiguousarray(right_idx, np.int64)
    cos_min = np.cos(max_angle)
    ok = np.empty(len(left_idx), np.bool_)
    near = np.empty(len(left_idx), np.bool_)
    _gate_kernel(d1, d2, left_idx, right_idx, cos_min, _GATE_BAND, ok, near)
    if near.any():
        k = np.flatnonzero(near)
        ok[k] = np.einsum("ij,ij->i", d1[left_idx[k]], d2[right_idx[k]]) > cos_min
    return ok


def pair_costs(H: np.ndarray, xy1: np.ndarray, xy2: np.ndarray, desc1: np.ndarray, desc2: np.ndarray,
               left_idx: np.ndarray, right_idx: np.ndarray, max_angle: float = np.pi / 4) -> np.ndarray:
    """``D_pq(H)`` (eq. 2, with Q) for the given pairs; ``inf`` where Q is infinite or H is singular.

    Examples
    --------
    >>> import numpy as np
    >>> xy = np.array([[0., 0.], [3., 4.]]); d = np.array([[1., 0.], [0., 1.]])
    >>> pair_costs(np.eye(3), xy, xy, d, d, np.array([0, 0]), np.array([0, 1])).tolist()
    [0.0, inf]
    """
    left_idx = np.asarray(left_idx, np.int64)
    right_idx = np.asarray(right_idx, np.int64)
    if len(left_idx) == 0:
        return _EMPTY_F.copy()
    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return np.full(len(left_idx), np.inf)
    p, q = xy1[left_idx], xy2[right_idx]
    fwd = np.linalg.norm(apply_homography(H, p) - q, axis=1)
    bwd = np.linalg.norm(apply_homography(Hinv, q) - p, axis=1)
    d = fwd + bwd
    d[~appearance_gate(desc1, desc2, left_idx, right_idx, max_angle)] = np.inf
    d[~np.isfinite(d)] = np.inf
    return d


def model_candidates(H: np.ndarray, xy1: np.ndarray, xy2: np.ndarray, desc1: np.ndarray, desc2: np.ndarray,
                     threshold: float, *, tree2: cKDTree | None = None, max_per_left: int = 0,
                     left_subset: np.ndarray | None = None,
                     max_angle: float = np.pi / 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All pairs ``(p, q)`` with ``D_pq(H) < threshold`` (eq. 2 with Q).

    Parameters
    ----------
    H : ndarray (3, 3)
        Homography image 1 -> image 2.
    xy1, xy2 : ndarray (n1, 2), (n2, 2)
        Feature positions in pixels.
    desc1, desc2 : ndarray (n1, d), (n2, d)
        Unit descriptors.
    threshold : float
        The outlier cost ``T``; only pairs cheaper than it are returned.
    tree2 : scipy.spatial.cKDTree, optional
        A tree on ``xy2`` (built here when absent; pass one to reuse it across models).
    max_per_left : int, default 0
        Keep at most this many cheapest candidates per left feature (0: all). A candidate limit
        for very large images; it makes the candidate set (and the matching) an approximation.
    left_subset : ndarray of int, optional
        Only consider these left features (spatial gating); indices stay in the caller's order.
    max_angle : float, default pi/4
        Appearance gate of Q.

    Returns
    -------
    left_idx, right_idx : ndarray (k,) int64
    cost : ndarray (k,) float64
        Sorted by ``(left_idx, right_idx)``.

    Examples
    --------
    >>> import numpy as np
    >>> xy = np.array([[0., 0.], [1., 0.]]); d = np.array([[1., 0.], [1., 0.]])
    >>> l, r, c = model_candidates(np.eye(3), xy, xy, d, d, threshold=2.5)
    >>> list(zip(l.tolist(), r.tolist(), c.tolist()))
    [(0, 0, 0.0), (0, 1, 2.0), (1, 0, 2.0), (1, 1, 0.0)]
    """
    n1 = len(xy1)
    if n1 == 0 or len(xy2) == 0:
        return _EMPTY_I.copy(), _EMPTY_I.copy(), _EMPTY_F.copy()
    if tree2 is None:
        tree2 = cKDTree(xy2)
    rows = np.arange(n1) if left_subset is None else np.asarray(left_subset, np.int64)
    hp = apply_homography(H, xy1[rows])
    ok = np.isfinite(hp).all(axis=1) & (np.abs(hp) < 1e12).all(axis=1)
    rows, hp = rows[ok], hp[ok]
    if len(rows) == 0:
        return _EMPTY_I.copy(), _EMPTY_I.copy(), _EMPTY_F.copy()
    if not max_per_left and len(rows) >= 2 and len(xy2) >= 2:
        fast = _fused_candidates(H, rows, hp, xy1, xy2, desc1, desc2, float(threshold), max_angle)
        if fast is not None:
            return fast
    tree1 = cKDTree(hp)
    sdm = tree1.sparse_distance_matrix(tree2, float(threshold), output_type="ndarray")
    li = rows[sdm["i"].astype(np.int64)]
    ri = sdm["j"].astype(np.int64)
    c = pair_costs(H, xy1, xy2, desc1, desc2, li, ri, max_angle)
    keep = c < threshold
    return _sorted_capped(li[keep], ri[keep], c[keep], max_per_left)


def _fused_candidates(H, rows, hp, xy1, xy2, desc1, desc2, threshold, max_angle):
    """:func:`model_candidates` (no cap) in one compiled pass; ``None`` where it would not give
    bitwise the same costs as the k-d tree search + :func:`pair_costs` (a single pair within
    ``threshold`` of ``H p``: numpy projects one point by another code path than a batch)."""
    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return _EMPTY_I.copy(), _EMPTY_I.copy(), _EMPTY_F.copy()
    xy1 = np.ascontiguousarray(xy1, np.float64)
    xy2 = np.ascontiguousarray(xy2, np.float64)
    gp = apply_homography(Hinv, xy2)
    d1 = np.ascontiguousarray(desc1, np.float64)
    d2 = np.ascontiguousarray(desc2, np.float64)
    cos_min = np.cos(max_angle)
    li, ri, c, near, n_near = _candidate_kernel(np.ascontiguousarray(rows, np.int64), np.ascontiguousarray(hp, np.float64),
                                                xy1, xy2, gp, d1, d2, threshold, cos_min, _GATE_BAND)
    if n_near == 1:
        return None
    if near.any():  # on the gate: decided by einsum over the gathered rows, as in pair_costs
        k = np.flatnonzero(near)
        keep = np.ones(len(li), bool)
        keep[k[~(np.einsum("ij,ij->i", d1[li[k]], d2[ri[k]]) > cos_min)]] = False
        li, ri, c = li[keep], ri[keep], c[keep]
    order = np.lexsort((ri, li))
    return li[order], ri[order], c[order]


def candidate_left_count(H: np.ndarray, xy1: np.ndarray, xy2: np.ndarray, desc1: np.ndarray, desc2: np.ndarray,
                         threshold: float, *, tree2: cKDTree | None = None, max_per_left: int = 0,
                         max_angle: float = np.pi / 4) -> int:
    """The number of left features with at least one candidate of :func:`model_candidates`
    (``len(np.unique(model_candidates(...)[0]))``, exactly: the same costs and gate decisions),
    without collecting the pairs: each left feature's search stops at its first candidate.

    Examples
    --------
    >>> import numpy as np
    >>> xy = np.array([[0., 0.], [1., 0.], [9., 9.]]); d = np.array([[1., 0.], [1., 0.], [0., 1.]])
    >>> candidate_left_count(np.eye(3), xy, xy + [0., 30.], d, d, threshold=2.5)    # nothing within 2.5 px
    0
    >>> candidate_left_count(np.eye(3), xy, xy, d, d, threshold=2.5)
    3
    """
    n1 = len(xy1)
    if n1 == 0 or len(xy2) == 0:
        return 0
    rows = np.arange(n1)
    hp = apply_homography(H, xy1[rows])
    ok = np.isfinite(hp).all(axis=1) & (np.abs(hp) < 1e12).all(axis=1)
    rows, hp = rows[ok], hp[ok]
    if max_per_left or len(rows) < 2 or len(xy2) < 2:
        return len(np.unique(model_candidates(H, xy1, xy2, desc1, desc2, threshold, tree2=tree2,
                                              max_per_left=max_per_left, max_angle=max_angle)[0]))
    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return 0
    xy1 = np.ascontiguousarray(xy1, np.float64)
    xy2 = np.ascontiguousarray(xy2, np.float64)
    gp = apply_homography(Hinv, xy2)
    d1 = np.ascontiguousarray(desc1, np.float64)
    d2 = np.ascontiguousarray(desc2, np.float64)
    cos_min = np.cos(max_angle)
    found, pk, pj, n_near = _left_count_kernel(np.ascontiguousarray(rows, np.int64), np.ascontiguousarray(hp, np.float64),
                                               xy1, xy2, gp, d1, d2, float(threshold), cos_min, _GATE_BAND)
    if n_near <= 1:  # model_candidates may take its k-d tree path here: ask it
        return len(np.unique(model_candidates(H, xy1, xy2, desc1, desc2, threshold, tree2=tree2,
                                              max_angle=max_angle)[0]))
    if len(pk):  # on the gate: decided by einsum over the gathered rows, as model_candidates does
        sel = ~found[pk]
        pk, pj = pk[sel], pj[sel]
        if len(pk):
            li = rows[pk]
            found[pk[np.einsum("ij,ij->i", d1[li], d2[pj]) > cos_min]] = True
    return int(np.count_nonzero(found))


def _sorted_capped(li, ri, c, max_per_left):
    """Candidates sorted by (left, right), at most ``max_per_left`` cheapest per left feature (0: all)."""
    if max_per_left and len(li):
        order = np.lexsort((c, li))
        li, ri, c = li[order], ri[order], c[order]
        start = np.r_[0, np.flatnonzero(np.diff(li)) + 1]
        rank = np.arange(len(li)) - np.repeat(start, np.diff(np.r_[start, len(li)]))
        sel = rank < max_per_left
        li, ri, c = li[sel], ri[sel], c[sel]
    order = np.lexsort((ri, li))
    return li[order], ri[order], c[order]


def all_model_candidates(models, xy1, xy2, desc1, desc2, threshold, *, max_per_left: int = 0,
                         left_subset=None, tree2: cKDTree | None = None):
    """:func:`model_candidates` for every model: list of ``(left_idx, right_idx, cost)``.

    Examples
    --------
    >>> import numpy as np
    >>> xy = np.array([[0., 0.], [5., 5.]]); d = np.eye(2)
    >>> out = all_model_candidates([np.eye(3)], xy, xy, d, d, 1.0)
    >>> [a.tolist() for a in out[0]]
    [[0, 1], [0, 1], [0.0, 0.0]]
    """
    if tree2 is None and len(xy2):
        tree2 = cKDTree(xy2)
    return [model_candidates(H, xy1, xy2, desc1, desc2, threshold, tree2=tree2,
                             max_per_left=max_per_left, left_subset=left_subset) for H in models]


def best_model_costs(per_model, n_models: int | None = None):
    """The LAP reduction of GAP (section 3.1.2): for each pair keep the cheapest model.

    Parameters
    ----------
    per_model : list of (left_idx, right_idx, cost)

    Returns
    -------
    left_idx, right_idx : ndarray int64
    cost : ndarray float64
    model : ndarray int64
        Index into ``per_model`` of the cheapest model of each pair (lowest index on ties).

    Examples
    --------
    >>> import numpy as np
    >>> a = (np.array([0, 1]), np.array([0, 1]), np.array([1.0, 0.5]))
    >>> b = (np.array([0]), np.array([0]), np.array([0.2]))
    >>> l, r, c, m = best_model_costs([a, b])
    >>> l.tolist(), r.tolist(), c.tolist(), m.tolist()
    ([0, 1], [0, 1], [0.2, 0.5], [1, 0])
    """
    if not per_model:
        return _EMPTY_I.copy(), _EMPTY_I.copy(), _EMPTY_F.copy(), _EMPTY_I.copy()
    li = np.concatenate([np.asarray(t[0], np.int64) for t in per_model])
    ri = np.concatenate([np.asarray(t[1], np.int64) for t in per_model])
    c = np.concatenate([np.asarray(t[2], np.float64) for t in per_model])
    m = np.concatenate([np.full(len(t[0]), h, np.int64) for h, t in enumerate(per_model)])
    if len(li) == 0:
        return li, ri, c, m
    order = np.lexsort((m, c, ri, li))
    li, ri, c, m = li[order], ri[order], c[order], m[order]
    first = np.r_[True, (np.diff(li) != 0) | (np.diff(ri) != 0)]
    return li[first], ri[first], c[first], m[first]


def single_model_refine(H0, xy1, xy2, desc1, desc2, threshold, max_iterations: int = 30, tree2=None,
                        max_nfev: int = 200):
    """Alternate the optimal one-model matching (balanced assignment with dummies and the outlier
    model at ``threshold``, :class:`fitmatch.assignment.SparseAssignment`) and an STE refit of the
    model on its matches, until the assignment objective stops decreasing.

    This is the section-4 ground-truth iteration, and block coordinate descent on E1 with one model.
    ``max_nfev`` bounds each LM refit (:func:`fitmatch.geometry.ste_refine.refine_homography_ste`).

    Returns
    -------
    objective : float
        Lowest balanced assignment cost reached.
    H : ndarray (3, 3)
        The model that gives it.
    left, right : ndarray of int
        Its matching.

    Examples
    --------
    >>> import numpy as np
    >>> xy = np.array([[0., 0.], [50., 0.], [0., 50.], [50., 50.], [25., 10.]])
    >>> d = np.eye(5)
    >>> obj, H, l, r = single_model_refine(np.eye(3), xy, xy + [0.4, 0.], d, d, 2.0)
    >>> l.tolist() == r.tolist() == [0, 1, 2, 3, 4]
    True
    """
    if tree2 is None:
        tree2 = cKDTree(xy2)
    H = np.asarray(H0, np.float64)
    best = None
    for _ in range(max_iterations):
        li, ri, c = model_candidates(H, xy1, xy2, desc1, desc2, threshold, tree2=tree2)
        a = SparseAssignment(len(xy1), len(xy2), li, ri, c, outlier_cost=threshold)
        obj = float(a.solve())
        if best is not None and obj >= best[0] - 1e-9 * max(1.0, abs(best[0])):
            break
        ml = np.asarray(a.match_left)
        p = np.flatnonzero(ml >= 0)
        best = (obj, H, p, ml[p])
        if len(p) < 4:
            break
        H_new = refine_homography_ste(H, xy1[p], xy2[ml[p]], max_nfev=max_nfev)
        if H_new is H:
            break
        H = H_new
    return best


# --------------------------------------------------------------------------------------------
# other model classes (fitmatch.models): their candidate search, with the appearance gate
# --------------------------------------------------------------------------------------------
def efm_pair_costs(model, theta: np.ndarray, xy1, xy2, desc1, desc2, left_idx, right_idx,
                   max_angle: float = np.pi / 4) -> np.ndarray:
    """``D_pq(θ)`` = the model class's cost of the pairs (px) + Q (``inf`` where Q is infinite).

    ``model`` is a :class:`fitmatch.models.base.Model`; homographies use :func:`pair_costs`
    (eq. 2), other classes their ``costs`` (fundamental matrices: the Sampson distance).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.models import get_model
    >>> F = np.array([[0., 0, 0], [0, 0, -1], [0, 1, 0]])        # y1 = y2
    >>> xy = np.array([[0., 0.], [9., 1.]]); d = np.array([[1., 0.], [0., 1.]])
    >>> efm_pair_costs(get_model("fundamental"), F, xy, xy, d, d, [0, 0], [0, 1]).round(4).tolist()
    [0.0, inf]
    """
    left_idx = np.asarray(left_idx, np.int64)
    right_idx = np.asarray(right_idx, np.int64)
    if model.name == "homography":
        return pair_costs(theta, xy1, xy2, desc1, desc2, left_idx, right_idx, max_angle)
    if len(left_idx) == 0:
        return _EMPTY_F.copy()
    d = np.asarray(model.costs([theta], xy1[left_idx], xy2[right_idx]), np.float64)[:, 0].copy()
    d[~appearance_gate(desc1, desc2, left_idx, right_idx, max_angle)] = np.inf
    d[~np.isfinite(d)] = np.inf
    return d


def efm_model_candidates(model, models, xy1, xy2, desc1, desc2, threshold, *, max_per_left: int = 0,
                         tree2: cKDTree | None = None, stats: dict | None = None, max_angle: float = np.pi / 4):
    """Per model of ``models``: all pairs with ``D_pq < threshold`` as ``(left_idx, right_idx, cost)``.

    Homographies: :func:`all_model_candidates` (k-d tree around ``H p``). Other classes: the model
    class's ``candidates`` search (a superset of the pairs with cost below ``threshold``, e.g. the
    epipolar bands of :meth:`fitmatch.models.fundamental.FundamentalModel.candidates`), then the
    exact cost and the appearance gate. ``stats`` accumulates ``searched`` (pairs the search
    returned) and ``kept`` (candidates returned).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.models import get_model
    >>> F = np.array([[0., 0, 0], [0, 0, -1], [0, 1, 0]])        # y1 = y2
    >>> xy1 = np.array([[0., 0.], [5., 10.]]); xy2 = np.array([[40., 0.5], [7., 30.]])
    >>> d = np.ones((2, 4)) / 2
    >>> [(l.tolist(), r.tolist(), c.round(4).tolist()) for l, r, c in
    ...  efm_model_candidates(get_model("fundamental"), [F], xy1, xy2, d, d, 2.0)]
    [([0], [0], [0.3536])]
    """
    if model.name == "homography":
        out = all_model_candidates(models, xy1, xy2, desc1, desc2, threshold, max_per_left=max_per_left, tree2=tree2)
        if stats is not None:
            stats["kept"] = stats.get("kept", 0) + sum(len(t[0]) for t in out)
        return out
    out = []
    for theta in models:
        li, ri = model.candidates(theta, xy1, xy2, threshold)
        c = efm_pair_costs(model, theta, xy1, xy2, desc1, desc2, li, ri, max_angle)
        keep = c < threshold
        if stats is not None:
            stats["searched"] = stats.get("searched", 0) + len(li)
            stats["kept"] = stats.get("kept", 0) + int(keep.sum())
        out.append(_sorted_capped(li[keep], ri[keep], c[keep], max_per_left))
    return out
