"""A compiled (numba) max-flow / min-cut: Dinic's algorithm on integer capacities.

Written because the per-cut cost of ``scipy.sparse.csgraph.maximum_flow`` and of OR-tools'
``SimpleMaxFlow`` (plus their Python-side graph building) dominated PEARL on AdelaideRMF
(see ``benchmarks/graphcut_engines.py``). Tested against both on random graphs and against
brute force in ``tests/test_graphcut.py``.

Dinic: repeat { BFS level graph from s on arcs with residual > 0; if t unreachable, stop;
blocking flow by iterative DFS with current-arc pointers }. Capacities are int64 (the caller
scales and rounds), so the algorithm is exact and terminates. The source side of the
minimum cut is the set of nodes reachable from s in the final residual graph.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _build(n, tails, heads, caps):
    m = len(tails)
    deg = np.zeros(n + 1, np.int64)
    for k in range(m):
        deg[tails[k] + 1] += 1
        deg[heads[k] + 1] += 1
    start = np.cumsum(deg)
    pos = start[:-1].copy()
    to = np.empty(2 * m, np.int64)
    res = np.empty(2 * m, np.int64)
    rev = np.empty(2 * m, np.int64)
    for k in range(m):
        u, v = tails[k], heads[k]
        a, b = pos[u], pos[v]
        pos[u] += 1
        pos[v] += 1
        to[a], res[a], rev[a] = v, caps[k], b
        to[b], res[b], rev[b] = u, 0, a
    return start, to, res, rev


@njit(cache=True)
def _dinic(n, start, to, res, rev, s, t):
    level = np.empty(n, np.int64)
    queue = np.empty(n, np.int64)
    it = np.empty(n, np.int64)
    path = np.empty(n, np.int64)  # arc indices along the current DFS path
    flow = 0
    while True:
        level[:] = -1
        level[s] = 0
        qh, qt = 0, 1
        queue[0] = s
        while qh < qt:
            u = queue[qh]
            qh += 1
            for a in range(start[u], start[u + 1]):
                v = to[a]
                if res[a] > 0 and level[v] < 0:
                    level[v] = level[u] + 1
                    queue[qt] = v
                    qt += 1
        if level[t] < 0:
            break
        for u in range(n):
            it[u] = start[u]
        depth = 0
        u = s
        while True:
            if u == t:
                # bottleneck and augment
                b = res[path[0]]
                for i in range(1, depth):
                    if res[path[i]] < b:
                        b = res[path[i]]
                flow += b
                cut_at = -1
                for i in range(depth):
                    a = path[i]
                    res[a] -= b
                    res[rev[a]] += b
                    if res[a] == 0 and cut_at < 0:
                        cut_at = i
                # retreat to the tail of the first saturated arc
                depth = cut_at
                u = s if depth == 0 else to[path[depth - 1]]
                continue
            advanced = False
            while it[u] < start[u + 1]:
                a = it[u]
                v = to[a]
                if res[a] > 0 and level[v] == level[u] + 1:
                    path[depth] = a
                    depth += 1
                    u = v
                    advanced = True
                    break
                it[u] += 1
            if not advanced:
                if u == s:
                    break
                level[u] = -1  # dead end for this phase
                depth -= 1
                a = path[depth]
                u = to[rev[a]]
                it[u] += 1
    # source side: reachable from s in the residual graph
    side = np.zeros(n, np.bool_)
    side[s] = True
    qh, qt = 0, 1
    queue[0] = s
    while qh < qt:
        u = queue[qh]
        qh += 1
        for a in range(start[u], start[u + 1]):
            v = to[a]
            if res[a] > 0 and not side[v]:
                side[v] = True
                queue[qt] = v
                qt += 1
    return flow, side


def dinic_source_side(n: int, tails: np.ndarray, heads: np.ndarray, caps: np.ndarray, s: int, t: int):
    """Maximum s-t flow value and the source side of a minimum cut (bool mask, shape (n,)).

    Parameters
    ----------
    n : int
        Number of nodes (s and t included).
    tails, heads : ndarray of int64
        Arcs ``tails[k] -> heads[k]``.
    caps : ndarray of int64, >= 0
    s, t : int

    Examples
    --------
    >>> import numpy as np
    >>> flow, side = dinic_source_side(4, np.array([0, 0, 1, 2]), np.array([1, 2, 3, 3]),
    ...                                np.array([3, 2, 1, 5]), 0, 3)
    >>> int(flow), side.tolist()
    (3, [True, True, False, False])
    """
    tails = np.ascontiguousarray(tails, dtype=np.int64)
    heads = np.ascontiguousarray(heads, dtype=np.int64)
    caps = np.ascontiguousarray(caps, dtype=np.int64)
    start, to, res, rev = _build(n, tails, heads, caps)
    flow, side = _dinic(n, start, to, res, rev, s, t)
    return flow, side
