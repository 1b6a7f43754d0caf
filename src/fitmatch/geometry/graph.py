"""The neighbour graph of a point set: Delaunay edges and k-hop neighbourhoods.

PEARL's Potts term and local sampling, and EFM's N(M), use this one graph.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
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
