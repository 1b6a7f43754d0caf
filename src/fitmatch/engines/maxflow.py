"""Compiled (numba) max-flow / min-cut on integer capacities: Boykov–Kolmogorov and Dinic.

Written because the per-cut cost of ``scipy.sparse.csgraph.maximum_flow`` and of OR-tools'
``SimpleMaxFlow`` (plus their Python-side graph building) dominated PEARL on AdelaideRMF
(see ``benchmarks/graphcut_engines.py``). Both are tested against each other, scipy,
OR-tools and brute force in ``tests/test_graphcut.py`` and ``tests/test_maxflow.py``.

Boykov–Kolmogorov (:func:`bk_source_side`, "An experimental comparison of min-cut/max-flow
algorithms for energy minimization in vision", PAMI 2004): two search trees, S grown from
the source and T from the sink, over the residual graph; terminal arcs are kept as one
signed residual per node (``> 0``: from s, ``< 0``: to t; a node with both has
``min(s-cap, t-cap)`` pushed at once). Repeat { *grow* the trees from their active nodes
(FIFO) until an arc joins S to T; *augment* the bottleneck along s -> ... -> t; *adopt*
the orphans (nodes whose tree arc saturated): a new parent of the same tree whose path
reaches the terminal, the nearest one first (distance and time-stamp marks), otherwise the
node becomes free and its tree neighbours become active or orphans } until no active node
is left. Then S is exactly the set of nodes reachable from s in the residual graph: the
same (unique, smallest) source side as Dinic's. Fast on vision graphs, where most paths
are short and most flow goes through terminal arcs.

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
        a = pos[u]
        pos[u] += 1
        b = pos[v]              # read after the increment: a self-loop needs two slots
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


# parent-arc markers of the Boykov–Kolmogorov trees (arc indices are >= 0)
_TERMINAL = -1
_ORPHAN = -2
_FREE = -3
_BIG = np.iinfo(np.int64).max


@njit(cache=True, inline="always")
def _bottleneck(v, in_t, parent, head, sister, rcap, tr):
    """Smallest residual on v's tree path to its terminal (flow runs towards t)."""
    b = _BIG
    while parent[v] != _TERMINAL:
        a = parent[v]
        r = rcap[a] if in_t else rcap[sister[a]]
        if r < b:
            b = r
        v = head[a]
    r = -tr[v] if in_t else tr[v]
    return r if r < b else b


@njit(cache=True, inline="always")
def _push(v, in_t, b, parent, head, sister, rcap, tr, orphans, o_head, o_size, n):
    """Send b along v's tree path; nodes whose tree arc saturates become orphans."""
    while parent[v] != _TERMINAL:
        a = parent[v]
        fwd = a if in_t else sister[a]       # the arc carrying the flow
        rcap[fwd] -= b
        rcap[sister[fwd]] += b
        u = head[a]
        if rcap[fwd] == 0:
            parent[v] = _ORPHAN
            orphans[(o_head + o_size) % n] = v
            o_size += 1
        v = u
    tr[v] += b if in_t else -b
    if tr[v] == 0:
        parent[v] = _ORPHAN
        orphans[(o_head + o_size) % n] = v
        o_size += 1
    return o_size


@njit(cache=True)
def _bk(n, tails, heads, caps, s, t):
    """Boykov–Kolmogorov max-flow: (flow value, source side mask of shape (n,))."""
    m = len(tails)
    # terminal residuals per node; inner arcs in CSR with sister arcs (Dinic's layout)
    src = np.zeros(n, np.int64)
    snk = np.zeros(n, np.int64)
    it = np.empty(m, np.int64)
    ih = np.empty(m, np.int64)
    ic = np.empty(m, np.int64)
    flow = 0
    m_in = 0
    for k in range(m):
        u, v, c = tails[k], heads[k], caps[k]
        if c <= 0 or u == v or u == t or v == s:
            continue                      # never carries s-t flow
        if u == s:
            if v == t:
                flow += c
            else:
                src[v] += c
        elif v == t:
            snk[u] += c
        else:
            it[m_in], ih[m_in], ic[m_in] = u, v, c
            m_in += 1
    first, head, rcap, sister = _build(n, it[:m_in], ih[:m_in], ic[:m_in])
    tr = np.empty(n, np.int64)
    for v in range(n):
        both = min(src[v], snk[v])
        flow += both
        tr[v] = src[v] - snk[v]
    # trees: parent[v] = arc from v to its parent (or a marker), sink_tree[v] = v in T
    parent = np.full(n, _FREE, np.int64)
    sink_tree = np.zeros(n, np.bool_)
    ts = np.zeros(n, np.int64)
    dist = np.zeros(n, np.int64)
    active = np.empty(n, np.int64)          # FIFO ring of active nodes
    in_active = np.zeros(n, np.bool_)
    a_head = 0
    a_size = 0
    orphans = np.empty(n, np.int64)         # FIFO ring of orphans
    o_head = 0
    o_size = 0
    for v in range(n):
        if tr[v] != 0:
            parent[v] = _TERMINAL
            sink_tree[v] = tr[v] < 0
            ts[v] = 0
            dist[v] = 1
            active[(a_head + a_size) % n] = v
            a_size += 1
            in_active[v] = True
    time = 0
    cur = -1                                 # node whose arcs are being grown from
    cur_arc = 0                              # ... and the arc to resume at
    while True:
        # ---- growth: find an arc i -> j with i in S, j in T and residual > 0
        join = -1
        while True:
            i = cur
            a_from = cur_arc
            if i >= 0 and parent[i] == _FREE:
                i = -1
            if i < 0:
                while a_size > 0:
                    v = active[a_head]
                    a_head = (a_head + 1) % n
                    a_size -= 1
                    in_active[v] = False
                    if parent[v] != _FREE:
                        i = v
                        break
                if i < 0:
                    break
                a_from = first[i]
            # resuming at a_from is exact: if an earlier neighbour of i left its tree since,
            # the adoption that freed it made i active again (full rescan from the queue)
            in_t = sink_tree[i]
            for a in range(a_from, first[i + 1]):
                # residual in the tree's direction: i -> j for S, j -> i for T
                if (rcap[sister[a]] if in_t else rcap[a]) == 0:
                    continue
                j = head[a]
                if parent[j] == _FREE:
                    sink_tree[j] = in_t
                    parent[j] = sister[a]
                    ts[j] = ts[i]
                    dist[j] = dist[i] + 1
                    if not in_active[j]:
                        active[(a_head + a_size) % n] = j
                        a_size += 1
                        in_active[j] = True
                elif sink_tree[j] != in_t:
                    join = sister[a] if in_t else a     # the arc S -> T
                    break
                elif ts[j] <= ts[i] and dist[j] > dist[i]:
                    parent[j] = sister[a]
                    ts[j] = ts[i]
                    dist[j] = dist[i] + 1
            if join >= 0:
                cur = i                      # more paths may start here: grow from i again
                cur_arc = a
                break
            cur = -1
        if join < 0:
            break
        time += 1
        # ---- augmentation along s -> ... -> i -> j -> ... -> t
        i = head[sister[join]]
        j = head[join]
        b = min(rcap[join], _bottleneck(i, False, parent, head, sister, rcap, tr),
                _bottleneck(j, True, parent, head, sister, rcap, tr))
        rcap[join] -= b
        rcap[sister[join]] += b
        o_size = _push(i, False, b, parent, head, sister, rcap, tr, orphans, o_head, o_size, n)
        o_size = _push(j, True, b, parent, head, sister, rcap, tr, orphans, o_head, o_size, n)
        flow += b
        # ---- adoption
        while o_size > 0:
            i = orphans[o_head]
            o_head = (o_head + 1) % n
            o_size -= 1
            in_t = sink_tree[i]
            best_a = -1
            best_d = _BIG
            for a0 in range(first[i], first[i + 1]):
                if in_t:
                    if rcap[a0] == 0:
                        continue
                elif rcap[sister[a0]] == 0:
                    continue
                j = head[a0]
                if parent[j] == _FREE or sink_tree[j] != in_t:
                    continue
                # distance of j to its tree's terminal (through valid parents only)
                d = 0
                v = j
                while True:
                    if ts[v] == time:
                        d += dist[v]
                        break
                    pa = parent[v]
                    d += 1
                    if pa == _TERMINAL:
                        ts[v] = time
                        dist[v] = 1
                        break
                    if pa == _ORPHAN or pa == _FREE:
                        d = _BIG
                        break
                    v = head[pa]
                if d < _BIG:
                    if d < best_d:
                        best_a = a0
                        best_d = d
                    # mark the path for later searches
                    v = j
                    dd = d
                    while ts[v] != time:
                        ts[v] = time
                        dist[v] = dd
                        dd -= 1
                        v = head[parent[v]]
            if best_a >= 0:
                parent[i] = best_a
                ts[i] = time
                dist[i] = best_d + 1
                continue
            # no parent: i becomes free; its tree neighbours become active or orphans
            for a0 in range(first[i], first[i + 1]):
                j = head[a0]
                pj = parent[j]
                if pj == _FREE or sink_tree[j] != in_t:
                    continue
                if (rcap[a0] > 0) if in_t else (rcap[sister[a0]] > 0):
                    if not in_active[j]:
                        active[(a_head + a_size) % n] = j
                        a_size += 1
                        in_active[j] = True
                if pj >= 0 and head[pj] == i:
                    parent[j] = _ORPHAN
                    orphans[(o_head + o_size) % n] = j
                    o_size += 1
            parent[i] = _FREE
    side = np.zeros(n, np.bool_)
    for v in range(n):
        if parent[v] != _FREE and not sink_tree[v]:
            side[v] = True
    side[s] = True
    side[t] = False
    return flow, side


def bk_source_side(n: int, tails: np.ndarray, heads: np.ndarray, caps: np.ndarray, s: int, t: int):
    """Maximum s-t flow value and the source side of a minimum cut, by Boykov–Kolmogorov.

    Same arguments and result as :func:`dinic_source_side` (the source side is the set of
    nodes reachable from s in the final residual graph: the same mask as Dinic's).

    Examples
    --------
    A path s=0 -> 1 -> 2=t with a bypass 0 -> 2: the arc 1 -> 2 (capacity 1) is cut.

    >>> import numpy as np
    >>> flow, side = bk_source_side(3, np.array([0, 1, 0]), np.array([1, 2, 2]), np.array([4, 1, 2]), 0, 2)
    >>> int(flow), side.tolist()
    (3, [True, True, False])
    """
    return _bk(int(n), *_int64_arcs(tails, heads, caps), int(s), int(t))


def _int64_arcs(tails, heads, caps):
    return tuple(np.ascontiguousarray(x, dtype=np.int64) for x in (tails, heads, caps))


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
    start, to, res, rev = _build(n, *_int64_arcs(tails, heads, caps))
    flow, side = _dinic(n, start, to, res, rev, s, t)
    return flow, side
