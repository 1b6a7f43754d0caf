"""The neighbour graph of a point set: Delaunay edges and k-hop neighbourhoods.

PEARL's Potts term and local sampling, and EFM's N(M), use this one graph.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit
from scipy.spatial import Delaunay, QhullError


def delaunay_edges(points: np.ndarray, duplicates: str = "join") -> np.ndarray:
    """Unique undirected edges ``(i < j)`` of the Delaunay triangulation of (N, 2) points.

    Parameters
    ----------
    points : ndarray (N, 2)
    duplicates : {"join", "qhull"}
        Repeated points (SIFT often detects one location at several orientations). ``"join"``
        (default): the triangulation of the distinct points, every repeated point joined to its
        first copy; fewer than 3 distinct points (or all collinear) fall back to a chain in
        x-order. ``"qhull"``: the triangulation of the points as given, in which Qhull keeps one
        copy of a repeated point and leaves the others without edges; fewer than 3 points (or all
        collinear) give the chain through all points in x order. EFM's N(M) and its samplers use
        ``"qhull"`` (their behaviour since they were written).

    Examples
    --------
    >>> import numpy as np
    >>> delaunay_edges(np.array([[0., 0.], [1., 0.], [0., 1.]])).tolist()
    [[0, 1], [0, 2], [1, 2]]
    >>> delaunay_edges(np.array([[0., 0.], [1., 0.], [0., 1.], [0., 0.]])).tolist()
    [[0, 1], [0, 2], [0, 3], [1, 2]]
    """
    pts = np.asarray(points, dtype=np.float64)
    N = len(pts)
    if N < 2:
        return np.zeros((0, 2), dtype=np.int64)
    if duplicates == "qhull":
        return _qhull_edges(pts)
    if duplicates != "join":
        raise ValueError(f"duplicates must be 'join' or 'qhull', got {duplicates!r}")
    uniq, first, inverse = np.unique(pts, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    edges = []
    try:
        if len(uniq) < 3:
            raise QhullError("too few points")
        tri = Delaunay(uniq)
        s = tri.simplices
        e = np.vstack([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]]])
        edges.append(first[e])
    except QhullError:
        order = first[np.argsort(uniq[:, 0], kind="stable")]
        if len(order) > 1:
            edges.append(np.c_[order[:-1], order[1:]])
    dup = np.flatnonzero(first[inverse] != np.arange(N))
    if len(dup):
        edges.append(np.c_[first[inverse[dup]], dup])
    if not edges:
        return np.zeros((0, 2), dtype=np.int64)
    e = np.sort(np.vstack(edges), axis=1)
    e = np.unique(e, axis=0)
    return e[e[:, 0] != e[:, 1]].astype(np.int64)


def _qhull_edges(xy: np.ndarray) -> np.ndarray:
    try:
        s = Delaunay(xy).simplices
        e = np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]]])
    except (QhullError, ValueError):  # collinear / too few points
        o = np.argsort(xy[:, 0], kind="stable")
        e = np.stack([o[:-1], o[1:]], axis=1)
    e = np.sort(e, axis=1).astype(np.int64)
    return np.unique(e, axis=0)


def neighbour_lists(n: int, edges: np.ndarray, hops: int) -> list[np.ndarray]:
    """Sites within ``hops`` graph steps of each site (the site itself excluded)."""
    if len(edges) == 0:
        return [np.zeros(0, dtype=np.int64) for _ in range(n)]
    A = sp.csr_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]],
                                                 np.r_[edges[:, 1], edges[:, 0]])), shape=(n, n))
    R = A.copy()
    P = A.copy()
    for _ in range(hops - 1):
        P = P @ A
        R = R + P
    R = R.tocsr()
    R.setdiag(0)
    R.eliminate_zeros()
    return [R.indices[R.indptr[i]:R.indptr[i + 1]].astype(np.int64) for i in range(n)]


def neighbour_csr(n: int, edges: np.ndarray, hops: int) -> tuple[np.ndarray, np.ndarray]:
    """The sites of :func:`neighbour_lists` as one array, each list ascending (a compiled
    breadth-first search): site i's neighbours are ``indices[indptr[i]:indptr[i + 1]]``.

    Examples
    --------
    >>> import numpy as np
    >>> ptr, idx = neighbour_csr(3, np.array([[0, 1], [1, 2]]), 1)
    >>> [idx[ptr[i]:ptr[i + 1]].tolist() for i in range(3)]
    [[1], [0, 2], [1]]
    """
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if len(e) == 0:
        return np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return _hop_kernel(int(n), np.ascontiguousarray(e), int(hops))


@njit(cache=True)
def _hop_kernel(n, e, hops):  # pragma: no cover - compiled
    """Breadth-first search to depth ``hops`` from every site; each neighbour list ascending."""
    deg = np.zeros(n + 1, np.int64)
    for k in range(e.shape[0]):
        if e[k, 0] != e[k, 1]:
            deg[e[k, 0] + 1] += 1
            deg[e[k, 1] + 1] += 1
    start = np.cumsum(deg)
    adj = np.empty(start[n], np.int64)
    pos = start[:-1].copy()
    for k in range(e.shape[0]):
        u, v = e[k, 0], e[k, 1]
        if u != v:
            adj[pos[u]] = v
            pos[u] += 1
            adj[pos[v]] = u
            pos[v] += 1
    stamp = np.full(n, -1, np.int64)
    queue = np.empty(n, np.int64)
    ptr = np.zeros(n + 1, np.int64)
    out = np.empty(max(16 * n, 1), np.int64)
    m = 0
    for i in range(n):
        stamp[i] = i
        q0 = 0
        q1 = 0
        queue[q1] = i
        q1 += 1
        for _ in range(hops):
            end = q1
            while q0 < end:
                u = queue[q0]
                q0 += 1
                for a in range(start[u], start[u + 1]):
                    v = adj[a]
                    if stamp[v] != i:
                        stamp[v] = i
                        queue[q1] = v
                        q1 += 1
        cnt = q1 - 1
        if m + cnt > len(out):
            bigger = np.empty(2 * (m + cnt), np.int64)
            bigger[:m] = out[:m]
            out = bigger
        out[m:m + cnt] = np.sort(queue[1:q1])
        m += cnt
        ptr[i + 1] = m
    return ptr, out[:m].copy()
