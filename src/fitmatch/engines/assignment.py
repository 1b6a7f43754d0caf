"""Sparse linear assignment with an outlier model, solved exactly by successive shortest
paths with node potentials, with flow recycling after local changes.

The problem (Isack & Boykov, section 2.2): left features ``p < n_left``, right features
``q < n_right``, candidate pairs ``(p, q)`` with cost ``D_pq >= 0``; every feature may instead
go to the *outlier model* at cost ``T`` and the smaller side is padded with dummy features of
cost ``T``.  Its optimum equals that of the dense ``n x n`` assignment (``n = max(n_left,
n_right)``) whose entry ``(p, q)`` is ``min(D_pq, T)`` for a candidate pair and ``T`` otherwise,

    balanced cost = sum of matched D_pq + T * (n - number matched).

Because leaving a pair unmatched costs the constant ``T``, only candidates with ``D_pq < T``
matter; others are dropped on input.

Flow network (never built explicitly): one unit of supply at every left node ``p``; arcs
``p -> q`` (cost ``D_pq``), a bypass ``p -> t`` (cost ``T``: p is an outlier) and ``q -> t``
(cost 0) into the sink ``t`` of demand ``n_left``; unit capacities.  A min-cost flow of value
``n_left`` costs ``balanced - T * (n - n_left)``.  The state is a *pseudo-flow* (nodes may
carry excess or deficit) plus potentials ``pi`` with reduced costs
``c(v, w) + pi(v) - pi(w) >= 0`` on every residual arc.  ``solve`` sends each excess to a
deficit along a Dijkstra shortest path in reduced costs (section 3.1.1), which keeps the
reduced costs non-negative; with no excess left the flow is optimal (reduced-cost optimality).

Flow recycling (section 3.1.2, adapted to the sparse graph): changing left node ``p``'s arcs
cancels the unit on ``p``'s out-arc (``p`` gets an excess, its old head a deficit); ``p`` then
has no incoming residual arc, so setting ``pi(p) = max_w (pi(w) - c(p, w))`` over its new
out-arcs restores feasibility.  Changing right node ``q``'s arcs cancels the unit entering
``q`` while keeping ``q -> t`` saturated (``q`` gets a deficit); ``q`` then has no outgoing
residual arc and ``pi(q) = min(pi(t), min_i pi(i) + c(i, q))`` restores feasibility.  A free
right node whose new arcs would violate ``pi(i) + c(i, q) >= pi(t)`` is turned into a deficit
the same way (an artificial unit on ``q -> t``).  ``solve`` then only re-augments from the few
excess nodes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fitmatch.errors import InputError, SolverError
from fitmatch.validation import positive_float, positive_int

__all__ = ["MAX_FEATURES", "SparseAssignment", "check_candidates"]

#: Largest ``n_left`` / ``n_right`` accepted: the solver keeps about 150 bytes of state per
#: feature (flow, potentials, search work arrays), so 10**8 a side already needs ~30 GB.
MAX_FEATURES = 10**8

_INF = np.inf
_INT_MAX = np.iinfo(np.int64).max
_ZERO = np.int64(0)   # heap selectors passed as typed ints, not literals (fewer compilations)
_ONE = np.int64(1)
# cold solves start with augmenting row reduction when the mean degree reaches this
_ARR_MIN_DEGREE = 0
# ... which runs pass after pass (at most _ARR_MAX_PASSES, at most _ARR_MAX_POPS row scans per
# row) until a window of _ARR_WINDOW * n_left row scans frees no row: a shortest-path search
# scans a fixed fraction of the graph, so rows that cost the reduction more than ~n_left scans
# each are cheaper to augment
_ARR_MAX_PASSES = 64
_ARR_MAX_POPS = 1024
_ARR_WINDOW = 8.0
# ... and the shortest-path phase uses the heap-free column Dijkstra from this mean degree
# (below it: the same column Dijkstra on a binary heap); dense graphs (long rows) get two
# reduction passes of at most _ARR_DENSE_POPS row scans per row instead
_DENSE_MIN_DEGREE = 64
# ... and on a dense cost matrix (one branch-free pass per row) when the graph fills at least
# 1 / _MATRIX_MIN_FILL of it and the matrix has at most _MATRIX_MAX_ENTRIES (8 bytes each)
_MATRIX_MIN_FILL = 8
_MATRIX_MAX_ENTRIES = 1 << 22
# an eager update is not attempted when (changed features) x (1 + running mean of the nodes
# scanned per repaired feature) exceeds the repair budget (a cold solve's work in the same
# units); a skipped attempt multiplies the mean by _REC_SCAN_DECAY
_REC_SCAN_DECAY = 0.98
# an eager repair is abandoned (and solve() starts over) once it has scanned more than half
# a cold solve's work plus (n_left + n_right) / _REC_CAP_DIV nodes
_REC_CAP_DIV = 16
# ... and after the j-th abandoned repair in a row the next 2**j - 1 updates (j at most
# _REC_MAX_BACKOFF) go straight to a cold solve: an expander-like graph, where most repairs
# cost more than a cold solve, then pays one abandoned attempt per 2**j updates
_REC_MAX_BACKOFF = 6
# the cost after an eager update is summed from partial sums over blocks of 2**6 rows
_BLOCK_SHIFT = 6
_ARR_DENSE_POPS = 8
_ARR_DENSE_PASSES = 2


# ----------------------------------------------------------------------------------------
# numba kernels
# ----------------------------------------------------------------------------------------

@njit(cache=True)
def _heap_push(heap, pos, size, dist, v):
    """Insert v (or decrease its key) in the indexed binary min-heap keyed by dist."""
    i = pos[v]
    if i < 0:
        i = size
        heap[i] = v
        pos[v] = i
        size += 1
    # sift up
    while i > 0:
        parent = (i - 1) >> 1
        u = heap[parent]
        if dist[u] <= dist[v]:
            break
        heap[i] = u
        pos[u] = i
        i = parent
    heap[i] = v
    pos[v] = i
    return size


@njit(cache=True)
def _heap_pop(heap, pos, size, dist):
    top = heap[0]
    pos[top] = -1
    size -= 1
    if size > 0:
        v = heap[size]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            if child + 1 < size and dist[heap[child + 1]] < dist[heap[child]]:
                child += 1
            u = heap[child]
            if dist[u] >= dist[v]:
                break
            heap[i] = u
            pos[u] = i
            i = child
        heap[i] = v
        pos[v] = i
    return top, size


@njit(cache=True)
def _mh_sift_up(h, tpos, i, pi):
    v = h[i]
    while i > 0:
        parent = (i - 1) >> 1
        u = h[parent]
        if pi[u] >= pi[v]:
            break
        h[i] = u
        tpos[u] = i
        i = parent
    h[i] = v
    tpos[v] = i


@njit(cache=True)
def _mh_sift_down(h, tpos, i, size, pi):
    v = h[i]
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and pi[h[child + 1]] > pi[h[child]]:
            child += 1
        u = h[child]
        if pi[u] <= pi[v]:
            break
        h[i] = u
        tpos[u] = i
        i = child
    h[i] = v
    tpos[v] = i


@njit(cache=True)
def _mh_insert(h, hsz, which, tpos, v, pi):
    """Insert node v in max-heap h (keyed by pi) if absent."""
    if tpos[v] >= 0:
        return
    i = hsz[which]
    h[i] = v
    tpos[v] = i
    hsz[which] = i + 1
    _mh_sift_up(h, tpos, i, pi)


@njit(cache=True)
def _mh_remove(h, hsz, which, tpos, v, pi):
    i = tpos[v]
    if i < 0:
        return
    last = hsz[which] - 1
    hsz[which] = last
    tpos[v] = -1
    if i < last:
        u = h[last]
        h[i] = u
        tpos[u] = i
        _mh_sift_up(h, tpos, i, pi)
        _mh_sift_down(h, tpos, tpos[u], last, pi)


@njit(cache=True)
def _mh_fix(h, hsz, which, tpos, v, pi):
    i = tpos[v]
    if i < 0:
        return
    _mh_sift_up(h, tpos, i, pi)
    _mh_sift_down(h, tpos, tpos[v], hsz[which], pi)


@njit(cache=True)
def _lh_push(hk, hv, size, key, v):
    """Push (key, v) on the binary min-heap stored in hk (keys) / hv (values); returns the size."""
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        if hk[parent] <= key:
            break
        hk[i] = hk[parent]
        hv[i] = hv[parent]
        i = parent
    hk[i] = key
    hv[i] = v
    return size + 1


@njit(cache=True)
def _lh_pop(hk, hv, size):
    """Remove the top of the heap (read hk[0] / hv[0] first); returns the new size."""
    size -= 1
    if size > 0:
        key = hk[size]
        v = hv[size]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            if child + 1 < size and hk[child + 1] < hk[child]:
                child += 1
            if hk[child] >= key:
                break
            hk[i] = hk[child]
            hv[i] = hv[child]
            i = child
        hk[i] = key
        hv[i] = v
    return size


@njit(cache=True)
def _t_arc(ref, nl, T, pi, hc, hr, t):
    """Head node and reduced cost of the sink arc encoded by ref = 2 * heap index + which."""
    i = ref >> 1
    if ref & 1:
        w = hr[i]
        rc = -T + pi[t] - pi[w]
    else:
        w = hc[i]
        rc = pi[t] - pi[w]
    if rc < 0.0:
        rc = 0.0
    return w, rc


@njit(cache=True)
def _relax(w, nd, u, c, dist, pred, pred_cost, state, heap, pos, size, touched, n_touched):
    if state[w] == 0:
        state[w] = 1
        touched[n_touched] = w
        n_touched += 1
        dist[w] = nd
        pred[w] = u
        pred_cost[w] = c
        size = _heap_push(heap, pos, size, dist, w)
    elif state[w] == 1 and nd < dist[w]:
        dist[w] = nd
        pred[w] = u
        pred_cost[w] = c
        size = _heap_push(heap, pos, size, dist, w)
    return size, n_touched


@njit(cache=True)
def _augment_one(source, nl, nr, T, r_start, r_len, r_col, r_cost,
                 row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos, dlist, dcnt,
                 dist, pred, pred_cost, state, heap, pos, touched, akey, aref, dirty, cap):
    """One Dijkstra from ``source`` to the nearest deficit node, then augment.

    Nodes: rows 0..nl-1, columns nl..nl+nr-1, sink t = nl+nr, and a cursor node nl+nr+1
    standing for the not yet relaxed out-arcs of t.  ``row_to[p]``: column of p's unit
    (>= 0), -1 bypass to t, -2 no out-flow (excess).  ``col_from[q]``: row sending into q
    or -1; ``col_sat[q]``: unit on q -> t.  ``t_bal[0]``: inflow of t minus n_left.
    The out-arcs of t (t -> q for saturated q, t -> p for bypass rows) have reduced costs
    ordered by pi(q) and pi(p); the max-heaps ``hc`` / ``hr`` hold them so that t's arcs are
    relaxed lazily in increasing reduced cost (the cursor), never all n at once.
    The blocks of the rows whose flow changes are marked in ``dirty`` (see ``_block_cost``).
    Once more than ``cap`` nodes are reached the search is abandoned: nothing changes
    (flow, potentials and work arrays are as before the call) and the target is -3.
    Returns (number of scanned nodes, target).
    """
    t = nl + nr
    cur_node = t + 1
    n_touched = np.int64(0)       # typed int64 (not a literal 0): one compiled helper each
    size = np.int64(0)
    asz = np.int64(0)
    dist[source] = 0.0
    pred[source] = -1
    state[source] = 1
    touched[n_touched] = source
    n_touched += 1
    size = _heap_push(heap, pos, size, dist, source)
    target = -1
    dt = 0.0
    best_def = -1          # nearest deficit relaxed so far (ties resolved in its favour)
    best_d = _INF
    aborted = False
    while size > 0:
        if n_touched > cap:
            aborted = True
            break
        if best_def >= 0 and dist[heap[0]] >= best_d:
            target = best_def
            state[target] = 2
            break
        v, size = _heap_pop(heap, pos, size, dist)
        if v == cur_node:
            # next out-arc of t in increasing reduced cost
            ref = aref[0]
            asz = _lh_pop(akey, aref, asz)
            w, rc = _t_arc(ref, nl, T, pi, hc, hr, t)
            size, n_touched = _relax(w, dt + rc, t, 0.0, dist, pred, pred_cost, state,
                                     heap, pos, size, touched, n_touched)
            if w >= nl and dist[w] < best_d and col_sat[w - nl] and col_from[w - nl] < 0:
                best_def = w
                best_d = dist[w]
            i = ref >> 1
            which = ref & 1
            hs = hsz[which]
            for ch in (2 * i + 1, 2 * i + 2):
                if ch < hs:
                    cref = 2 * ch + which
                    _, crc = _t_arc(cref, nl, T, pi, hc, hr, t)
                    asz = _lh_push(akey, aref, asz, dt + crc, cref)
            if asz > 0:
                dist[cur_node] = akey[0]
                size = _heap_push(heap, pos, size, dist, cur_node)
            continue
        state[v] = 2
        dv = dist[v]
        if v < nl:
            p = v
            cur = row_to[p]
            s = r_start[p]
            for k in range(s, s + r_len[p]):
                q = r_col[k]
                if q == cur:
                    continue
                w = nl + q
                if state[w] == 2:
                    continue
                c = r_cost[k]
                rc = c + pi[p] - pi[w]
                if rc < 0.0:
                    rc = 0.0
                size, n_touched = _relax(w, dv + rc, p, c, dist, pred, pred_cost, state,
                                         heap, pos, size, touched, n_touched)
                if dist[w] < best_d and col_sat[q] and col_from[q] < 0:
                    best_def = w
                    best_d = dist[w]
            if cur != -1 and state[t] != 2:
                rc = T + pi[p] - pi[t]
                if rc < 0.0:
                    rc = 0.0
                size, n_touched = _relax(t, dv + rc, p, T, dist, pred, pred_cost, state,
                                         heap, pos, size, touched, n_touched)
                if t_bal[0] < 0 and dist[t] < best_d:
                    best_def = t
                    best_d = dist[t]
        elif v < t:
            q = v - nl
            if col_sat[q] and col_from[q] < 0:
                target = v
                break
            p = col_from[q]
            if p >= 0 and state[p] != 2:
                rc = -match_cost[p] + pi[v] - pi[p]
                if rc < 0.0:
                    rc = 0.0
                size, n_touched = _relax(p, dv + rc, v, 0.0, dist, pred, pred_cost, state,
                                         heap, pos, size, touched, n_touched)
            if not col_sat[q] and state[t] != 2:
                rc = pi[v] - pi[t]
                if rc < 0.0:
                    rc = 0.0
                size, n_touched = _relax(t, dv + rc, v, 0.0, dist, pred, pred_cost, state,
                                         heap, pos, size, touched, n_touched)
                if t_bal[0] < 0 and dist[t] < best_d:
                    best_def = t
                    best_d = dist[t]
        else:
            if t_bal[0] < 0:
                target = v
                break
            dt = dv
            # deficit columns first (few; stale entries dropped): ties resolve towards them
            j = 0
            while j < dcnt[0]:
                q = dlist[j]
                if not (col_sat[q] and col_from[q] < 0):
                    dcnt[0] -= 1
                    dlist[j] = dlist[dcnt[0]]
                    continue
                w = nl + q
                rc = pi[t] - pi[w]
                if rc < 0.0:
                    rc = 0.0
                size, n_touched = _relax(w, dt + rc, t, 0.0, dist, pred, pred_cost, state,
                                         heap, pos, size, touched, n_touched)
                if dist[w] < best_d:
                    best_def = w
                    best_d = dist[w]
                j += 1
            for which in range(2):
                if hsz[which] > 0:
                    _, rc = _t_arc(which, nl, T, pi, hc, hr, t)
                    asz = _lh_push(akey, aref, asz, dt + rc, which)
            if asz > 0:
                state[cur_node] = 1
                dist[cur_node] = akey[0]
                size = _heap_push(heap, pos, size, dist, cur_node)

    if target < 0 and best_def >= 0 and not aborted:
        target = best_def
        state[target] = 2
    # empty the heap
    for i in range(size):
        pos[heap[i]] = -1
    state[cur_node] = 0
    dist[cur_node] = _INF
    if target < 0:
        for i in range(n_touched):
            v = touched[i]
            state[v] = 0
            dist[v] = _INF
        return n_touched, -3 if aborted else -1

    # potentials: pi(v) += d(v) - D for every finalised node (constant shift of pi + min(d, D))
    D = dist[target]
    for i in range(n_touched):
        v = touched[i]
        if state[v] == 2:
            pi[v] += dist[v] - D
            if v != t and tpos[v] >= 0:     # one key change at a time keeps the heap valid
                if v < nl:
                    _mh_fix(hr, hsz, _ONE, tpos, v, pi)
                else:
                    _mh_fix(hc, hsz, _ZERO, tpos, v, pi)

    # augment along the predecessor path, from the target back to the source
    v = target
    while v != source:
        u = pred[v]
        if u < nl:
            dirty[u >> _BLOCK_SHIFT] = 1
        if v < nl:
            dirty[v >> _BLOCK_SHIFT] = 1
        if u < nl:
            if v < t:            # forward p -> q
                q = v - nl
                row_to[u] = q
                match_cost[u] = pred_cost[v]
                col_from[q] = u
            else:                # forward bypass p -> t
                row_to[u] = -1
                match_cost[u] = T
                _mh_insert(hr, hsz, _ONE, tpos, u, pi)
        elif u < t:
            q = u - nl
            if v < nl:           # reverse q -> p: cancel p -> q
                if col_from[q] == v:
                    col_from[q] = -1
                if row_to[v] == q:
                    row_to[v] = -2
            else:                # forward q -> t
                col_sat[q] = True
                _mh_insert(hc, hsz, _ZERO, tpos, u, pi)
        else:
            if v < nl:           # reverse t -> p: cancel bypass of p
                if row_to[v] == -1:
                    row_to[v] = -2
                _mh_remove(hr, hsz, _ONE, tpos, v, pi)
            else:                # reverse t -> q: cancel q -> t
                col_sat[v - nl] = False
                _mh_remove(hc, hsz, _ZERO, tpos, v, pi)
        v = u
    if source == t:
        t_bal[0] -= 1
    if target == t:
        t_bal[0] += 1

    for i in range(n_touched):
        v = touched[i]
        state[v] = 0
        dist[v] = _INF
    return n_touched, target


@njit(cache=True)
def _greedy_init(nl, nr, T, r_start, r_len, r_col, r_cost,
                 row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos):
    """Row reduction + greedy: pi(p) = -min(T, min_q c(p, q)), pi(q) = pi(t) = 0 is dual
    feasible (every reduced cost >= 0); each row whose cheapest arc is tight to a free column
    takes it, rows without candidates take the (tight) bypass.  The rest stay excess."""
    t = nl + nr
    pi[t] = 0.0
    for q in range(nr):
        pi[nl + q] = 0.0
    for p in range(nl):
        best = T
        arg = -1
        s = r_start[p]
        for k in range(s, s + r_len[p]):
            if r_cost[k] < best:
                best = r_cost[k]
                arg = k
        pi[p] = -best
        if arg < 0:
            row_to[p] = -1
            match_cost[p] = T
            t_bal[0] += 1
            _mh_insert(hr, hsz, _ONE, tpos, p, pi)
            continue
        q = r_col[arg]
        if col_from[q] < 0 and not col_sat[q]:
            row_to[p] = q
            match_cost[p] = best
            col_from[q] = p
            col_sat[q] = True
            t_bal[0] += 1
            _mh_insert(hc, hsz, _ZERO, tpos, nl + q, pi)


@njit(cache=True)
def _second_best(i, nl, T, r_start, r_len, r_col, r_cost, pi):
    """Column and cost of row i's second best option (-2 / T: none; -1: the bypass) in the
    order of the sequential scan: each arc with reduced cost h below the second best u2
    becomes the best (h < u1, the old best moving to second) or the second (h >= u1)."""
    u1 = T
    j1 = -1
    c1 = T
    u2 = _INF
    j2 = -2
    c2 = T
    s = r_start[i]
    for kk in range(s, s + r_len[i]):
        q = r_col[kk]
        c = r_cost[kk]
        h = c - pi[nl + q]
        if h < u2:
            if h >= u1:
                u2 = h
                j2 = q
                c2 = c
            else:
                u2 = u1
                j2 = j1
                c2 = c1
                u1 = h
                j1 = q
                c1 = c
    return j2, c2


@njit(cache=True)
def _arr_init(nl, nr, T, r_start, r_len, r_col, r_cost,
              row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos, max_pops,
              window=0, max_passes=2):
    """Jonker-Volgenant augmenting row reduction as a dual-feasible warm start.

    Columns start at price v(q) = pi(q) = 0 = pi(t).  A free row i scans its arcs (and the
    bypass, value T) for the smallest and second smallest reduced cost u1 <= u2 of
    c(i, q) - v(q); it takes the best column j1, lowering v(j1) by u2 - u1 so that
    u(i) = u2 = c(i, j1) - v(j1) is the minimum over all its options (pi(i) = -u(i)), and
    the row that held j1 becomes free again (processed at once if the price dropped, else
    in the next pass; at most ``max_passes`` passes and ``max_pops`` row scans).  With
    ``window > 0`` the reduction also stops once a window of ``window`` row scans has
    reduced the number of free rows by less than one: its last rows then cost more scans
    each than a shortest-path search (which they are left to).  Invariants (hence the
    same reduced-cost optimality as ``_greedy_init``): prices only decrease, so every
    matched row stays tight on its column and non-negative elsewhere; matched columns have
    v <= 0 = pi(t), free columns v = 0; u(i) <= T.  Rows still free at the end get
    pi(i) = -min(T, min_q c(i, q) - v(q)) and are the excesses of the shortest-path phase.
    Returns the number of row scans.
    """
    t = nl + nr
    pi[t] = 0.0
    for q in range(nr):
        pi[nl + q] = 0.0
    cur = np.empty(nl, dtype=np.int64)
    nxt = np.empty(nl, dtype=np.int64)
    for p in range(nl):
        cur[p] = p
    ncur = nl
    pops = 0
    n_free = nl                  # rows with row_to == -2
    mark_pops = 0                # window checkpoint: pops and free rows then
    mark_free = nl
    stop = False
    for _pass in range(max_passes):
        if ncur == 0:
            break
        k = 0
        nnext = 0
        while k < ncur:
            i = cur[k]
            k += 1
            if not stop and window > 0 and pops - mark_pops >= window:
                if mark_free - n_free < 1:
                    stop = True
                mark_pops = pops
                mark_free = n_free
            if stop or pops >= max_pops:
                nxt[nnext] = i
                nnext += 1
                continue
            pops += 1
            # smallest and second smallest reduced cost, branch-free (select instructions):
            # the same u1, j1, u2 as the sequential update in _second_best
            u1 = T
            k1 = -1
            u2 = _INF
            s = r_start[i]
            for kk in range(s, s + r_len[i]):
                h = r_cost[kk] - pi[nl + r_col[kk]]
                lt = h < u1
                u2 = min(u2, max(u1, h))
                k1 = kk if lt else k1
                u1 = h if lt else u1
            j1 = -1
            c1 = T
            if k1 >= 0:
                j1 = r_col[k1]
                c1 = r_cost[k1]
            if j1 == -1:                       # bypass is (one of) the cheapest: outlier
                row_to[i] = -1
                match_cost[i] = T
                pi[i] = -T
                n_free -= 1
                continue
            i0 = col_from[j1]
            if u1 < u2:
                pi[nl + j1] -= u2 - u1
            elif i0 >= 0:                      # tie with a taken column: take the second
                j1, c1 = _second_best(i, nl, T, r_start, r_len, r_col, r_cost, pi)
                if j1 == -1:
                    row_to[i] = -1
                    match_cost[i] = T
                    pi[i] = -T
                    n_free -= 1
                    continue
                i0 = col_from[j1]
            row_to[i] = j1
            n_free -= 1
            match_cost[i] = c1
            col_from[j1] = i
            col_sat[j1] = True
            pi[i] = pi[nl + j1] - c1
            if i0 >= 0:
                row_to[i0] = -2
                n_free += 1
                if u1 < u2:
                    k -= 1
                    cur[k] = i0
                else:
                    nxt[nnext] = i0
                    nnext += 1
        tmp = cur
        cur = nxt
        nxt = tmp
        ncur = nnext
    # finish: feasible potentials of the free rows, balance of t, the sink's arc heaps
    for p in range(nl):
        if row_to[p] == -2:
            best = T
            s = r_start[p]
            for kk in range(s, s + r_len[p]):
                h = r_cost[kk] - pi[nl + r_col[kk]]
                if h < best:
                    best = h
            pi[p] = -best
        else:
            t_bal[0] += 1
            if row_to[p] == -1:
                _mh_insert(hr, hsz, _ONE, tpos, p, pi)
    for q in range(nr):
        if col_sat[q]:
            _mh_insert(hc, hsz, _ZERO, tpos, nl + q, pi)
    return pops


@njit(cache=True)
def _bypass_to_t(i, di, T, pi, t, best_t, t_via):
    """Row i scanned at distance di reaches t by its bypass: the tentative d(t) and the row
    (``t_via >= 0``) or free column (``t_via <= -2``) through which t is reached."""
    b = di + T + pi[i] - pi[t]
    if b < best_t:
        return b, i
    return best_t, t_via


@njit(cache=True)
def _settle_column(w, dmin, nl, t, pi, col_from, match_cost, dist, settled, nsettled, best_t,
                   t_via):
    """Column node w is settled at distance dmin in a column Dijkstra.  A free column's only
    out-arc is q -> t (it may improve d(t)); a matched column's is the reverse arc q -> p of
    p's unit, so row p is settled right after it.  Returns (next row to scan or -1, its
    distance, nsettled, best_t, t_via)."""
    q = w - nl
    p = col_from[q]
    if p < 0:
        b = dmin + pi[w] - pi[t]
        if b < best_t:
            best_t = b
            t_via = -(q + 2)
        return -1, dmin, nsettled, best_t, t_via
    di = dmin - match_cost[p] + pi[w] - pi[p]
    if di < dmin:
        di = dmin
    dist[p] = di
    settled[nsettled] = p
    return p, di, nsettled + 1, best_t, t_via


@njit(cache=True)
def _shift_potentials(D, nl, settled, nsettled, state, dist, pi):
    """End of a column Dijkstra that reached t at D: pi(v) += d(v) - D for every settled node
    below D (rows, and columns with state 2; reached unsettled columns keep theirs), and
    the nodes' search state is reset."""
    for j in range(nsettled):
        v = settled[j]
        if dist[v] < D and (v < nl or state[v] == 2):
            pi[v] += dist[v] - D
        state[v] = 0
        dist[v] = _INF


@njit(cache=True)
def _augment_columns(t_via, nl, T, row_to, match_cost, col_from, col_sat, t_bal, pred,
                     pred_cost):
    """Augment a column Dijkstra's path from t back to its source row: t is entered by the
    bypass of row ``t_via >= 0`` or by the free column ``-(t_via + 2)``, and each column on
    the path passes to the row that reached it (``pred``, at cost ``pred_cost``)."""
    if t_via >= 0:
        q = row_to[t_via]
        row_to[t_via] = -1
        match_cost[t_via] = T
    else:
        q = -t_via - 2
        col_sat[q] = True
    while q >= 0:
        p = pred[nl + q]
        old = row_to[p]
        row_to[p] = q
        match_cost[p] = pred_cost[nl + q]
        col_from[q] = p
        q = old
    t_bal[0] += 1


@njit(cache=True)
def _scan_row(i, di, prune_at, nl, pi, row_to, r_start, r_len, r_col, r_cost, state, dist,
              pred, pred_cost, reached, n_reached, hk, hv, size, use_heap):
    """Scan row i (settled at distance di) in a column Dijkstra: relax its arcs to unsettled
    columns other than its own.  A column reached for the first time gets state 1 and is
    appended to ``reached``; arcs at or beyond ``prune_at`` are skipped (they cannot be
    settled before t).  With ``use_heap`` every improved distance also pushes a
    (distance, column) pair on the heap ``hk`` / ``hv``.  Returns (n_reached, heap size)."""
    cur = row_to[i]
    base = di + pi[i]
    st = r_start[i]
    for k in range(st, st + r_len[i]):
        q = r_col[k]
        if q == cur:
            continue
        w = nl + q
        sw = state[w]
        if sw == 2:
            continue
        nd = base + r_cost[k] - pi[w]
        if nd < di:
            nd = di                # rounding: reduced costs are >= 0
        if nd >= prune_at:
            continue
        if sw == 0:
            state[w] = 1
            reached[n_reached] = w
            n_reached += 1
        elif nd >= dist[w]:
            continue
        dist[w] = nd
        pred[w] = i
        pred_cost[w] = r_cost[k]
        if use_heap:
            size = _lh_push(hk, hv, size, nd, w)
    return n_reached, size


@njit(cache=True)
def _column_ssp(nl, nr, T, r_start, r_len, r_col, r_cost,
                row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos,
                dist, pred, pred_cost, state, todo, settled, hk, hv, use_heap):
    """Cold shortest-path phase of sparse and dense graphs, run after ``_arr_init``.

    The only deficit is the sink t and t has no excess, so t's out-arcs are never used and
    each search is a Dijkstra over the columns alone (Jonker-Volgenant style).  A matched
    row has a single in-arc (from its column), so it is scanned as soon as that column is
    settled; t is reached through a free column (arc q -> t) or a row's bypass.  Potentials
    pi(v) += min(d(v), D) - D with D = d(t), exactly as in ``_augment_one``; the sink's arc
    heaps are rebuilt at the end.  The reached unsettled columns are kept

    * with ``use_heap`` in a binary heap of (distance, column) pairs ``hk`` / ``hv`` (room
      for one entry per arc): an improved distance pushes a new pair instead of moving the
      old one, a popped pair whose column is already settled is stale and skipped, and arcs
      at or beyond the tentative d(t) are not relaxed.  O(log E) per relaxation, for sparse
      graphs where a search reaches many columns through few arcs each;
    * otherwise in a plain list ``todo`` scanned for its minimum: no heap, O(1) per arc
      relaxation, which wins when rows have many arcs (``hk`` / ``hv`` unused).

    Returns (augmentations, scanned nodes: settled nodes, and with ``use_heap`` also the
    reached columns).
    """
    t = nl + nr
    n_aug = 0
    scanned = 0
    for s in range(nl):
        if row_to[s] != -2:
            continue
        size = 0               # heap entries, or reached unsettled columns in ``todo``
        best_t = _INF          # tentative d(t)
        t_via = -1             # >= 0: row whose bypass reaches t; <= -2: free column -(q + 2)
        i = s
        di = 0.0
        dist[s] = 0.0
        settled[0] = s
        nsettled = 1
        while True:
            if i >= 0:                         # scan row i at its final distance di
                best_t, t_via = _bypass_to_t(i, di, T, pi, t, best_t, t_via)
                if use_heap:       # reached columns go to ``settled`` too (reset at the end)
                    nsettled, size = _scan_row(i, di, best_t, nl, pi, row_to, r_start, r_len,
                                               r_col, r_cost, state, dist, pred, pred_cost,
                                               settled, nsettled, hk, hv, size, True)
                else:
                    size, _ = _scan_row(i, di, _INF, nl, pi, row_to, r_start, r_len, r_col,
                                        r_cost, state, dist, pred, pred_cost, todo, size, hk,
                                        hv, 0, False)
            if use_heap:           # next unsettled column (stale pairs skipped)
                w = -1
                while size > 0:
                    if hk[0] >= best_t:
                        size = 0
                        break
                    v = hv[0]
                    size = _lh_pop(hk, hv, size)
                    if state[v] == 1:
                        w = v
                        break
                if w < 0:
                    break
                dmin = dist[w]
            else:
                jmin = -1
                dmin = _INF
                for j in range(size):
                    dw = dist[todo[j]]
                    if dw < dmin:
                        dmin = dw
                        jmin = j
                if jmin < 0 or dmin >= best_t:
                    break
                w = todo[jmin]
                size -= 1
                todo[jmin] = todo[size]
                settled[nsettled] = w
                nsettled += 1
            state[w] = 2
            i, di, nsettled, best_t, t_via = _settle_column(
                w, dmin, nl, t, pi, col_from, match_cost, dist, settled, nsettled, best_t, t_via)
        scanned += nsettled
        _shift_potentials(best_t, nl, settled, nsettled, state, dist, pi)
        if not use_heap:
            for j in range(size):
                w = todo[j]
                state[w] = 0
                dist[w] = _INF
        _augment_columns(t_via, nl, T, row_to, match_cost, col_from, col_sat, t_bal, pred,
                         pred_cost)
        n_aug += 1
    _rebuild_sink_heaps(nl, nr, row_to, col_sat, pi, hc, hr, hsz, tpos)
    return n_aug, scanned


@njit(cache=True)
def _dense_matrix(nl, nr, r_start, r_len, r_col, r_cost):
    """The candidate costs as a dense (nl, nr) matrix, +inf where there is no arc."""
    C = np.full((nl, nr), _INF)
    for p in range(nl):
        s = r_start[p]
        for k in range(s, s + r_len[p]):
            C[p, r_col[k]] = r_cost[k]
    return C


@njit(fastmath={"nnan", "nsz"}, cache=True)
def _relax_dense_row(nr, base, di, row, v, d, prow, i):
    """d[j] = min(d[j], max(base + row[j] - v[j], di)) for every column j, with prow[j] = i
    where it improved: one branch-free (vectorised) pass over a dense row.  ``v[j] = -inf``
    blocks column j (the sum is then +inf)."""
    for j in range(nr):
        h = base + row[j] - v[j]
        h = max(h, di)
        better = h < d[j]
        prow[j] = i if better else prow[j]
        d[j] = h if better else d[j]


@njit(cache=True)
def _min4(nr, d):
    """Smallest entry of d[:nr] (four independent running minima)."""
    m0 = _INF
    m1 = _INF
    m2 = _INF
    m3 = _INF
    n4 = nr - nr % 4
    for j in range(0, n4, 4):
        x0 = d[j]
        x1 = d[j + 1]
        x2 = d[j + 2]
        x3 = d[j + 3]
        m0 = x0 if x0 < m0 else m0
        m1 = x1 if x1 < m1 else m1
        m2 = x2 if x2 < m2 else m2
        m3 = x3 if x3 < m3 else m3
    for j in range(n4, nr):
        m0 = d[j] if d[j] < m0 else m0
    return min(min(m0, m1), min(m2, m3))


@njit(cache=True)
def _matrix_ssp(nl, nr, T, C, row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz,
                tpos, dist, pred, pred_cost, state, settled, d, prow, v):
    """Cold shortest-path phase on a dense cost matrix ``C`` (+inf: no arc), after ``_arr_init``.

    The column Dijkstra of ``_column_ssp`` organised for long rows: tentative distances
    ``d`` and predecessor rows ``prow`` are kept for every column, and scanning row i is one
    branch-free pass over ``C[i]`` (``_relax_dense_row``) with the column potentials copied
    to ``v``; a settled column gets ``v = -inf`` and ``d = +inf`` so that it is never relaxed
    or chosen again, and the next column is the first one at the minimum of ``d``.
    Potentials and augmentation as in ``_column_ssp``; the sink's arc heaps are rebuilt at
    the end.  Work arrays ``d``, ``v`` (float) and ``prow`` (int32) have length ``nr``.
    Returns (augmentations, scanned nodes).
    """
    t = nl + nr
    n_aug = 0
    scanned = 0
    for s in range(nl):
        if row_to[s] != -2:
            continue
        for j in range(nr):
            d[j] = _INF
            v[j] = pi[nl + j]
        best_t = _INF          # tentative d(t)
        t_via = -1             # >= 0: row whose bypass reaches t; <= -2: free column -(q + 2)
        i = s
        di = 0.0
        dist[s] = 0.0
        settled[0] = s
        nsettled = 1
        while True:
            if i >= 0:                         # scan row i at its final distance di
                best_t, t_via = _bypass_to_t(i, di, T, pi, t, best_t, t_via)
                _relax_dense_row(nr, di + pi[i], di, C[i], v, d, prow, np.int32(i))
            dmin = _min4(nr, d)
            if dmin >= best_t:
                break
            q = 0
            while d[q] != dmin:
                q += 1
            d[q] = _INF
            v[q] = -_INF
            w = nl + q
            p = prow[q]
            dist[w] = dmin
            pred[w] = p
            pred_cost[w] = C[p, q]
            state[w] = 2
            settled[nsettled] = w
            nsettled += 1
            i, di, nsettled, best_t, t_via = _settle_column(
                w, dmin, nl, t, pi, col_from, match_cost, dist, settled, nsettled, best_t, t_via)
        scanned += nsettled
        _shift_potentials(best_t, nl, settled, nsettled, state, dist, pi)
        _augment_columns(t_via, nl, T, row_to, match_cost, col_from, col_sat, t_bal, pred,
                         pred_cost)
        n_aug += 1
    _rebuild_sink_heaps(nl, nr, row_to, col_sat, pi, hc, hr, hsz, tpos)
    return n_aug, scanned


@njit(cache=True)
def _rebuild_sink_heaps(nl, nr, row_to, col_sat, pi, hc, hr, hsz, tpos):
    """Rebuild the max-heaps of the sink's residual out-arcs (saturated columns, bypass rows)."""
    for j in range(hsz[0]):
        tpos[hc[j]] = -1
    for j in range(hsz[1]):
        tpos[hr[j]] = -1
    hsz[0] = 0
    hsz[1] = 0
    for q in range(nr):
        if col_sat[q]:
            _mh_insert(hc, hsz, _ZERO, tpos, nl + q, pi)
    for p in range(nl):
        if row_to[p] == -1:
            _mh_insert(hr, hsz, _ONE, tpos, p, pi)


@njit(cache=True)
def _run_ssp(sources, nl, nr, T, r_start, r_len, r_col, r_cost,
             row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos, dlist, dcnt,
             dist, pred, pred_cost, state, heap, pos, touched, akey, aref, budget, dirty):
    """Augment from every excess row in ``sources`` and then from t while t has excess.

    Returns (augmentations, scanned nodes); augmentations is -1 if some excess found no
    deficit, -2 if more than ``budget`` nodes were scanned (a search that would pass the
    budget is abandoned where it is; the state is then a valid pseudo-flow with optimal
    reduced costs, only not yet balanced).
    """
    n_aug = 0
    scanned = 0
    for i in range(sources.shape[0]):
        s = sources[i]
        if row_to[s] != -2:
            continue
        k, tgt = _augment_one(s, nl, nr, T, r_start, r_len, r_col, r_cost,
                              row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos, dlist, dcnt,
                              dist, pred, pred_cost, state, heap, pos, touched, akey, aref,
                              dirty, budget - scanned)
        scanned += k
        if tgt == -3:
            return -2, scanned
        if tgt < 0:
            return -1, scanned
        n_aug += 1
        if scanned > budget:
            return -2, scanned
    t = nl + nr
    while t_bal[0] > 0:
        k, tgt = _augment_one(t, nl, nr, T, r_start, r_len, r_col, r_cost,
                              row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos, dlist, dcnt,
                              dist, pred, pred_cost, state, heap, pos, touched, akey, aref,
                              dirty, budget - scanned)
        scanned += k
        if tgt == -3:
            return -2, scanned
        if tgt < 0:
            return -1, scanned
        n_aug += 1
        if scanned > budget:
            return -2, scanned
    return n_aug, scanned


@njit(cache=True)
def _dpush(dlist, dcnt, q, col_sat, col_from):
    """Record column q as a deficit; compacts (drops stale / repeated entries) when full."""
    if dcnt[0] == dlist.shape[0]:
        live = np.unique(dlist[:dcnt[0]])
        m = 0
        for j in range(live.shape[0]):
            c = live[j]
            if col_sat[c] and col_from[c] < 0 and c != q:
                dlist[m] = c
                m += 1
        dcnt[0] = m
    dlist[dcnt[0]] = q
    dcnt[0] += 1


@njit(cache=True)
def _set_list(o, new, costs, own_is_row, r_cost,
              a_start, a_len, a_cap, a_idx, a_top,
              b_start, b_len, b_cap, b_idx, b_top):
    """Replace the candidate list of node ``o`` of side a by ``new`` / ``costs`` and mirror it
    in the adjacency of side b.  Side a is the row adjacency (a = r_*, b = c_*) when
    ``own_is_row``, else the column adjacency (a = c_*, b = r_*); edge costs live only in
    ``r_cost``, aligned with the row adjacency, so they move with side a's or side b's entries.
    Callers pass ``own_is_row`` as a literal True / False, so numba compiles one specialisation
    per side with the side tests folded away (the machine code of two mirrored copies).
    """
    # unlink o from the lists of its old partners (swap with the last entry)
    s = a_start[o]
    for k in range(s, s + a_len[o]):
        v = a_idx[k]
        vs = b_start[v]
        last = vs + b_len[v] - 1
        for j in range(vs, last + 1):
            if b_idx[j] == o:
                b_idx[j] = b_idx[last]
                if not own_is_row:
                    r_cost[j] = r_cost[last]
                b_len[v] -= 1
                break
    m = new.shape[0]
    if m > a_cap[o]:                  # a fresh block at the top; the old one is abandoned
        cap = 2 * m
        a_start[o] = a_top[0]
        a_cap[o] = cap
        a_top[0] += cap
    s = a_start[o]
    for k in range(m):
        a_idx[s + k] = new[k]
        if own_is_row:
            r_cost[s + k] = costs[k]
    a_len[o] = m
    for k in range(m):
        v = new[k]
        if b_len[v] == b_cap[v]:      # full: move v's list to a block twice as large
            cap = 2 * b_cap[v] + 2
            ns = b_top[0]
            vs = b_start[v]
            for j in range(b_len[v]):
                b_idx[ns + j] = b_idx[vs + j]
                if not own_is_row:
                    r_cost[ns + j] = r_cost[vs + j]
            b_start[v] = ns
            b_cap[v] = cap
            b_top[0] += cap
        j = b_start[v] + b_len[v]
        b_idx[j] = o
        if not own_is_row:
            r_cost[j] = costs[k]
        b_len[v] += 1


@njit(cache=True)
def _in_bound(q, nl, nr, pi, r_start, r_len, r_col, r_cost, c_start, c_len, c_row, skip):
    """min(pi(t), min over rows i != skip with arc i -> q of pi(i) + c(i, q))."""
    t = nl + nr
    low = pi[t]
    cs = c_start[q]
    for j in range(cs, cs + c_len[q]):
        i = c_row[j]
        if i == skip:
            continue
        s = r_start[i]
        for k in range(s, s + r_len[i]):
            if r_col[k] == q:
                val = pi[i] + r_cost[k]
                if val < low:
                    low = val
                break
    return low


@njit(cache=True)
def _update_rows(rows, ptr, cols, costs, nl, nr, T, solved,
                 r_start, r_len, r_cap, r_col, r_cost, r_top,
                 c_start, c_len, c_cap, c_row, c_top,
                 row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos, dlist, dcnt):
    """Replace the candidates of rows[i] by cols/costs[ptr[i]:ptr[i+1]] and restore
    reduced-cost optimality of the pseudo-flow (left-side flow recycling).

    If p's current unit can stay (its arc still exists and some pi(p) makes every residual
    arc at p non-negative) only pi(p) moves.  Otherwise the unit is cancelled: p becomes an
    excess with no incoming residual arc, so pi(p) = max_w pi(w) - c(p, w) is feasible; its
    old head (column q, or t for the bypass) becomes a deficit, and a deficit column has no
    outgoing residual arc, so its potential is raised to the largest feasible value.
    """
    t = nl + nr
    for i in range(rows.shape[0]):
        p = rows[i]
        a = ptr[i]
        b = ptr[i + 1]
        _set_list(p, cols[a:b], costs[a:b], True, r_cost, r_start, r_len, r_cap, r_col, r_top,
                  c_start, c_len, c_cap, c_row, c_top)
        if not solved:
            continue
        cur = row_to[p]
        # tightest lower bound on pi(p) from the forward arcs other than the flow arc
        best = -_INF if cur == -1 else pi[t] - T
        c_cur = -1.0
        for k in range(a, b):
            if cols[k] == cur:
                c_cur = costs[k]
                continue
            val = pi[nl + cols[k]] - costs[k]
            if val > best:
                best = val
        if cur == -1:
            ub = pi[t] - T                  # reverse arc t -> p
            if best <= ub:
                pi[p] = ub
                _mh_fix(hr, hsz, _ONE, tpos, p, pi)
                continue
            t_bal[0] -= 1                   # bypass cancelled: deficit at t
            _mh_remove(hr, hsz, _ONE, tpos, p, pi)
        elif cur >= 0:
            if c_cur >= 0.0 and best <= pi[nl + cur] - c_cur:
                pi[p] = pi[nl + cur] - c_cur   # reverse arc q -> p stays tight
                match_cost[p] = c_cur
                continue
            col_from[cur] = -1              # q keeps its unit on q -> t: deficit at q
        row_to[p] = -2                      # excess at p, no incoming residual arc
        best = pi[t] - T
        for k in range(a, b):
            val = pi[nl + cols[k]] - costs[k]
            if val > best:
                best = val
        pi[p] = best
        if cur >= 0:
            w = nl + cur
            low = _in_bound(cur, nl, nr, pi, r_start, r_len, r_col, r_cost,
                            c_start, c_len, c_row, -1)
            if low >= pi[t]:
                # nobody would take q at price 0: free it (q -> t emptied) and move the
                # deficit to t, which every excess reaches cheaply (bypass / free columns)
                col_sat[cur] = False
                _mh_remove(hc, hsz, _ZERO, tpos, w, pi)
                pi[w] = pi[t]
                t_bal[0] -= 1
            else:
                _dpush(dlist, dcnt, cur, col_sat, col_from)
                pi[w] = low
                _mh_fix(hc, hsz, _ZERO, tpos, w, pi)


@njit(cache=True)
def _update_cols(qs, ptr, rows, costs, nl, nr, T, solved,
                 r_start, r_len, r_cap, r_col, r_cost, r_top,
                 c_start, c_len, c_cap, c_row, c_top,
                 row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos, dlist, dcnt):
    """Right-side flow recycling: replace the candidates of columns qs[i] (see _update_rows;
    a changed column keeps its unit if feasible, else becomes a deficit whose potential is
    set to the largest feasible value, its old row an excess)."""
    t = nl + nr
    for i in range(qs.shape[0]):
        q = qs[i]
        a = ptr[i]
        b = ptr[i + 1]
        _set_list(q, rows[a:b], costs[a:b], False, r_cost, c_start, c_len, c_cap, c_row, c_top,
                  r_start, r_len, r_cap, r_col, r_top)
        if not solved:
            continue
        w = nl + q
        p = col_from[q]
        low = pi[t]
        c_cur = -1.0
        for k in range(a, b):
            if rows[k] == p:
                c_cur = costs[k]
                continue
            val = pi[rows[k]] + costs[k]
            if val < low:
                low = val
        if p >= 0:
            if c_cur >= 0.0 and pi[p] + c_cur <= low:
                pi[w] = pi[p] + c_cur           # keep the unit p -> q -> t
                match_cost[p] = c_cur
                _mh_fix(hc, hsz, _ZERO, tpos, w, pi)
                continue
            row_to[p] = -2                      # excess at p
            col_from[q] = -1
            if c_cur >= 0.0 and pi[p] + c_cur < low:
                low = pi[p] + c_cur
            if low >= pi[t]:                    # free q, deficit at t
                col_sat[q] = False
                _mh_remove(hc, hsz, _ZERO, tpos, w, pi)
                pi[w] = pi[t]
                t_bal[0] -= 1
            else:                               # deficit at q (q -> t stays saturated)
                _dpush(dlist, dcnt, q, col_sat, col_from)
                pi[w] = low
                _mh_fix(hc, hsz, _ZERO, tpos, w, pi)
        elif not col_sat[q]:
            # free column: feasible iff pi(t) <= pi(q) <= min_i pi(i) + c(i, q)
            if low >= pi[t]:
                pi[w] = pi[t]
                continue
            col_sat[q] = True           # artificial unit on q -> t: excess at t, deficit at q
            t_bal[0] += 1
            _dpush(dlist, dcnt, q, col_sat, col_from)
            pi[w] = low
            _mh_insert(hc, hsz, _ZERO, tpos, w, pi)
        else:                           # already a deficit: only in-arcs
            pi[w] = low
            _mh_fix(hc, hsz, _ZERO, tpos, w, pi)


@njit(cache=True)
def _eager_updates(by_row, owners, ptr, idx, costs, nl, nr, T,
                   r_start, r_len, r_cap, r_col, r_cost, r_top,
                   c_start, c_len, c_cap, c_row, c_top,
                   row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos, dlist, dcnt,
                   dist, pred, pred_cost, state, heap, pos, touched, akey, aref, budget, scr,
                   dirty):
    """Apply updates one feature at a time, re-augmenting after each: every change then
    leaves one excess and one deficit, which are usually close (its own old partner),
    instead of many excesses competing for far deficits.  Stops re-augmenting once more than
    ``budget`` nodes were scanned; a search that would pass the budget is abandoned where it
    is (augmentations -2: that feature's flow is left for ``solve``).  ``scr``: 4 int64 of
    scratch.  Returns (augmentations, scanned, owners processed)."""
    one = scr[0:2]
    one[0] = 0
    src = scr[2:3]
    own = scr[3:4]
    n_aug = 0
    scanned = 0
    solved = owners.shape[0] >= 0     # a typed bool (a literal True would compile again)
    for i in range(owners.shape[0]):
        a = ptr[i]
        b = ptr[i + 1]
        one[1] = b - a
        own[0] = owners[i]
        if by_row:
            src[0] = owners[i]
            _update_rows(own, one, idx[a:b], costs[a:b], nl, nr, T, solved,
                         r_start, r_len, r_cap, r_col, r_cost, r_top,
                         c_start, c_len, c_cap, c_row, c_top,
                         row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos,
                         dlist, dcnt)
        else:
            src[0] = col_from[owners[i]]
            _update_cols(own, one, idx[a:b], costs[a:b], nl, nr, T, solved,
                         r_start, r_len, r_cap, r_col, r_cost, r_top,
                         c_start, c_len, c_cap, c_row, c_top,
                         row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos,
                         dlist, dcnt)
        if src[0] < 0:
            srcs = src[:0]
        else:
            srcs = src
        k, sc = _run_ssp(srcs, nl, nr, T, r_start, r_len, r_col, r_cost,
                         row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos,
                         dlist, dcnt, dist, pred, pred_cost, state, heap, pos, touched, akey, aref,
                         budget - scanned, dirty)
        if k == -2:
            return k, scanned + sc, i + 1
        if k < 0:
            return k, scanned, i + 1
        n_aug += k
        scanned += sc
        if scanned > budget:
            return n_aug, scanned, i + 1
    return n_aug, scanned, owners.shape[0]


@njit(cache=True)
def _block_cost(nl, nr, T, row_to, match_cost, pi, shift_above, dirty, bcnt, bsum):
    """The balanced cost of ``_finish`` from per-block partial sums (blocks of
    2**_BLOCK_SHIFT rows): only the blocks marked in ``dirty`` are summed again, so an
    update that changes a few rows costs O(n / block + changed blocks * block), not O(n).
    ``bcnt[b]``: matched rows of block b, or -1 if one of its rows has an excess (NaN is
    returned).  The result depends only on the state, not on the order of the updates
    (it may differ from ``_finish``'s in the last bits: another order of summation)."""
    t = nl + nr
    s = pi[t]
    if abs(s) > shift_above:
        for v in range(pi.shape[0]):
            pi[v] -= s
    nb = dirty.shape[0]
    size = 1 << _BLOCK_SHIFT
    for b in range(nb):
        if dirty[b] == 0:
            continue
        dirty[b] = 0
        acc = 0.0
        m = 0
        bad = False
        for p in range(b * size, min(nl, (b + 1) * size)):
            r = row_to[p]
            bad |= r == -2
            acc += match_cost[p] if r >= 0 else 0.0
            m += r >= 0
        bsum[b] = acc
        bcnt[b] = -1 if bad else m
    total = 0.0
    m = 0
    for b in range(nb):
        if bcnt[b] < 0:
            return np.nan
        total += bsum[b]
        m += bcnt[b]
    return total + T * (max(nl, nr) - m)


@njit(cache=True)
def _finish(nl, nr, T, row_to, match_cost, pi, shift_above):
    """Balanced cost of the current flow, sum of matched D_pq + T * (max(n_left, n_right) -
    matched), or NaN if some row still has an excess.  The potentials are shifted so that
    pi(t) = 0 (a constant shift changes no reduced cost) when ``|pi(t)| > shift_above``;
    they stay small without an O(n) pass on every small update."""
    t = nl + nr
    s = pi[t]
    if abs(s) > shift_above:
        for v in range(pi.shape[0]):
            pi[v] -= s
    # four partial sums (a single chain of dependent additions is latency bound), branch
    # free: an unmatched row adds +0.0, which leaves every partial sum (>= +0) unchanged
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    m = 0
    bad = False
    n4 = nl - nl % 4
    for p in range(0, n4, 4):
        r0 = row_to[p]
        r1 = row_to[p + 1]
        r2 = row_to[p + 2]
        r3 = row_to[p + 3]
        bad |= (r0 == -2) | (r1 == -2) | (r2 == -2) | (r3 == -2)
        s0 += match_cost[p] if r0 >= 0 else 0.0
        s1 += match_cost[p + 1] if r1 >= 0 else 0.0
        s2 += match_cost[p + 2] if r2 >= 0 else 0.0
        s3 += match_cost[p + 3] if r3 >= 0 else 0.0
        m += (r0 >= 0) + (r1 >= 0) + (r2 >= 0) + (r3 >= 0)
    for p in range(n4, nl):
        bad |= row_to[p] == -2
        s0 += match_cost[p] if row_to[p] >= 0 else 0.0
        m += row_to[p] >= 0
    if bad:
        return np.nan
    return ((s0 + s1) + (s2 + s3)) + T * (max(nl, nr) - m)


# Packed state.  The flow, the potentials, the search work arrays and the bookkeeping of
# recycling live in three buffers -- int64 ``I``, float64 ``F`` and int8 ``S`` -- so that an
# update is one compiled call with a handful of arguments (each array argument costs the
# call time).  ``_views`` cuts them into the named arrays the kernels use; the class keeps
# the same views.  Header slots of I:
_H_TBAL = 0        # t_bal: inflow of t minus n_left
_H_HSZ = 1         # hsz[0:2]: sizes of the sink's arc heaps
_H_DCNT = 3        # dcnt: entries in dlist
_H_RTOP = 4        # r_top / c_top: used size of the row / column adjacency
_H_CTOP = 5
_H_SOLVED = 6      # 1 once a solve() has run
_H_EAGER = 7       # SparseAssignment.eager
_H_FORCE = 8       # 1: the next solve() starts over (recycling predicted or found dearer)
_H_COLD = 9        # the last cold solve's work in scanned-node units (-1: none yet)
_H_EAUG = 10       # augmentations / scanned nodes of the eager repairs since the last solve()
_H_ESCAN = 11
_H_STAMP = 12      # last stamp written to ``mark`` (duplicate test of an update)
_H_POS = 13        # position of a bad entry (codes 1-4)
_H_NEEDR = 14      # free slots the row / column adjacency needs (code 5)
_H_NEEDC = 15
_H_VALID = 16      # 1: F[_F_COST] is the cost of the current balanced optimal state
_H_NL = 17         # n_left, n_right
_H_NR = 18
_H_SCR = 20        # 12 slots of scratch: 20 owner, 21-22 ptr (one-feature update), 23-26 eager,
                   # 27-28 kept ptr
_H_ABORTS = 32     # eager repairs abandoned at the budget in a row (since the last complete one)
_H_SKIP = 33       # updates still to leave to a cold solve before the next eager attempt
_H_SIZE = 34
# ... and of F:
_F_T = 0           # outlier cost T
_F_COST = 1        # cost after a complete eager repair (valid when I[_H_VALID])
_F_AVG = 2         # running mean of the nodes scanned per repaired feature (NaN: none yet)
_F_ABORT = 3       # running mean of the repairs abandoned at the budget, per repaired feature
_F_SIZE = 4


@njit(cache=True)
def _layout(nl, nr):
    """Start offsets of the named arrays inside the packed buffers I and F for n_left = nl,
    n_right = nr (each array's length is the next offset minus its own; the last entry is the
    buffer's length). The order is that of ``_views``."""
    N = nl + nr + 2
    M = max(nl, nr)
    nb = (nl >> _BLOCK_SHIFT) + 1
    # I: row_to, col_from, hc, hr, tpos, dlist, pred, heap, pos, touched, aref, r_start, r_len,
    #    r_cap, c_start, c_len, c_cap, mark, upd_idx, dirty, bcnt
    li = np.array((nl, nr, nr, nl, N, nr, N, N, N, N, N + 2, nl, nl, nl, nr, nr, nr, M, M, nb,
                   nb), dtype=np.int64)
    # F: match_cost, pi, dist, pred_cost, akey, upd_cost, bsum
    lf = np.array((nl, N, N, N, N + 2, M, nb), dtype=np.int64)
    oi = np.empty(li.size + 1, dtype=np.int64)
    of = np.empty(lf.size + 1, dtype=np.int64)
    oi[0] = _H_SIZE
    of[0] = _F_SIZE
    oi[1:] = _H_SIZE + np.cumsum(li)
    of[1:] = _F_SIZE + np.cumsum(lf)
    return oi, of


@njit(cache=True)
def _buffer_sizes(nl, nr):
    """Lengths of the packed buffers I, F, S for n_left = nl, n_right = nr."""
    oi, of = _layout(nl, nr)
    return oi[-1], of[-1], nl + nr + 2 + nr


@njit(cache=True)
def _views(I, F, S, nl, nr):
    """The named arrays inside the packed buffers (offsets from ``_layout``), in the order
    row_to, col_from, hc, hr, tpos, dlist, pred, heap, pos, touched, aref, r_start, r_len,
    r_cap, c_start, c_len, c_cap, mark, upd_idx, dirty, bcnt | match_cost, pi, dist,
    pred_cost, akey, upd_cost, bsum | state, col_sat (bool)."""
    o, f = _layout(nl, nr)
    N = nl + nr + 2
    return (I[o[0]:o[1]], I[o[1]:o[2]], I[o[2]:o[3]], I[o[3]:o[4]], I[o[4]:o[5]],
            I[o[5]:o[6]], I[o[6]:o[7]], I[o[7]:o[8]], I[o[8]:o[9]], I[o[9]:o[10]],
            I[o[10]:o[11]], I[o[11]:o[12]], I[o[12]:o[13]], I[o[13]:o[14]], I[o[14]:o[15]],
            I[o[15]:o[16]], I[o[16]:o[17]], I[o[17]:o[18]], I[o[18]:o[19]], I[o[19]:o[20]],
            I[o[20]:o[21]],
            F[f[0]:f[1]], F[f[1]:f[2]], F[f[2]:f[3]], F[f[3]:f[4]], F[f[4]:f[5]], F[f[5]:f[6]],
            F[f[6]:f[7]],
            S[:N], S[N:N + nr].view(np.bool_))


@njit(cache=True)
def _check_update(ptr, idx, cost, upper, T, I, mark, upd_idx, upd_cost):
    """Check a CSR update (range, NaN, negative, duplicates per owner) and keep cost < T.

    Returns (code, position, kept_ptr, kept_idx, kept_cost); code 0 ok, 1 index out of range,
    2 NaN cost, 3 negative cost, 4 duplicate index within an owner.  The kept lists go to the
    scratch ``upd_idx`` / ``upd_cost`` (room for any one owner's list) and, for one owner, the
    kept ptr to header scratch: no allocation on the common path.  Duplicates are found
    with stamps in ``mark`` (O(length)).
    """
    n = ptr.shape[0] - 1
    m = idx.shape[0]
    if n == 1:
        new_ptr = I[_H_SCR + 7:_H_SCR + 9]
    else:
        new_ptr = np.empty(n + 1, dtype=np.int64)
    new_ptr[0] = 0
    if m <= upd_idx.shape[0]:
        out_i = upd_idx[:m]
        out_c = upd_cost[:m]
    else:
        out_i = np.empty(m, dtype=np.int64)
        out_c = np.empty(m, dtype=np.float64)
    k = 0
    for i in range(n):
        a = ptr[i]
        b = ptr[i + 1]
        for j in range(a, b):
            v = idx[j]
            if v < 0 or v >= upper:
                return 1, j, new_ptr, out_i, out_c
            c = cost[j]
            if c != c:
                return 2, j, new_ptr, out_i, out_c
            if c < 0.0:
                return 3, j, new_ptr, out_i, out_c
        stamp = I[_H_STAMP] + 1
        I[_H_STAMP] = stamp
        dup = False
        for j in range(a, b):
            v = idx[j]
            if mark[v] == stamp:
                dup = True
            mark[v] = stamp
        if dup:       # report the smallest repeated index at its first position
            seg = np.sort(idx[a:b])
            for j in range(1, b - a):
                if seg[j] == seg[j - 1]:
                    for jj in range(a, b):
                        if idx[jj] == seg[j]:
                            return 4, jj, new_ptr, out_i, out_c
        for j in range(a, b):
            if cost[j] < T:
                out_i[k] = idx[j]
                out_c[k] = cost[j]
                k += 1
        new_ptr[i + 1] = k
    return 0, -1, new_ptr, out_i[:k], out_c[:k]


@njit(cache=True)
def _apply_update(by_row, owners, ptr, idx, costs, upper, I, F, S, r_col, r_cost, c_row):
    """One compiled call per update: validate the CSR update, make room, replace the lists,
    decide whether to repair at once, repair the flow (eagerly, feature by feature, while
    the scan stays within the repair budget; the rest is left to ``solve``) and, when the
    repair is complete, store the new cost (``F[_F_COST]``, ``I[_H_VALID] = 1``).

    Returns a code: 0 done, 1-4 a bad entry at position ``I[_H_POS]`` (see
    ``_check_update``; nothing changed), 5 the row / column adjacency needs ``I[_H_NEEDR]``
    / ``I[_H_NEEDC]`` free slots at its top (nothing changed), 6 an excess found no
    deficit (internal error).
    """
    nl = I[_H_NL]
    nr = I[_H_NR]
    (row_to, col_from, hc, hr, tpos, dlist, pred, heap, pos, touched, aref, r_start, r_len,
     r_cap, c_start, c_len, c_cap, mark, upd_idx, dirty, bcnt, match_cost, pi, dist, pred_cost,
     akey, upd_cost, bsum, state, col_sat) = _views(I, F, S, nl, nr)
    t_bal = I[_H_TBAL:_H_TBAL + 1]
    hsz = I[_H_HSZ:_H_HSZ + 2]
    dcnt = I[_H_DCNT:_H_DCNT + 1]
    r_top = I[_H_RTOP:_H_RTOP + 1]
    c_top = I[_H_CTOP:_H_CTOP + 1]
    T = F[_F_T]
    code, j, ptr2, idx2, c2 = _check_update(ptr, idx, costs, upper, T, I, mark, upd_idx,
                                            upd_cost)
    if code:
        I[_H_POS] = j
        return code
    m = idx2.shape[0]
    # worst case of the list relocations _set_list may do (geometric growth)
    other = 0
    for k in range(m):
        if by_row:
            other += 4 * c_cap[idx2[k]] + 8
        else:
            other += 4 * r_cap[idx2[k]] + 8
    need_r = 2 * m if by_row else other
    need_c = other if by_row else 2 * m
    if r_top[0] + need_r > r_col.shape[0] or c_top[0] + need_c > c_row.shape[0]:
        I[_H_NEEDR] = need_r
        I[_H_NEEDC] = need_c
        return 5
    I[_H_VALID] = 0
    n_own = owners.shape[0]
    solved = I[_H_SOLVED] != 0
    # repair at once unless the predicted work exceeds a cold solve's: changed features x
    # (1 + mean nodes scanned per repaired feature), plus the cold solve that follows an
    # abandoned repair times the chance that one of them is abandoned
    eager = False
    budget = _INT_MAX
    if solved and I[_H_EAGER] != 0 and I[_H_FORCE] == 0 and I[_H_SKIP] > 0:
        I[_H_SKIP] -= 1                     # backing off after abandoned repairs
        I[_H_FORCE] = 1
    elif solved and I[_H_EAGER] != 0 and I[_H_FORCE] == 0:
        eager = True
        cold = I[_H_COLD]
        avg = F[_F_AVG]
        if cold >= 0:
            full = cold + (nl + nr) // 8
            pab = F[_F_ABORT]
            if avg == avg and n_own * (1.0 + avg) + min(1.0, n_own * pab) * cold > full:
                eager = False
                I[_H_FORCE] = 1
                F[_F_AVG] = avg * _REC_SCAN_DECAY   # forget slowly: recycling is tried again
                F[_F_ABORT] = pab * _REC_SCAN_DECAY
            else:
                budget = cold // 2 + (nl + nr) // _REC_CAP_DIV - I[_H_ESCAN]
    for i in range(n_own):           # rows whose flow the changed lists may move
        o = owners[i] if by_row else col_from[owners[i]]
        if o >= 0:
            dirty[o >> _BLOCK_SHIFT] = 1
    k_aug = 0
    sc = 0
    done = 0
    aborted = False
    if eager:
        k_aug, sc, done = _eager_updates(by_row, owners, ptr2, idx2, c2, nl, nr, T,
                                         r_start, r_len, r_cap, r_col, r_cost, r_top,
                                         c_start, c_len, c_cap, c_row, c_top,
                                         row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr,
                                         hsz, tpos, dlist, dcnt, dist, pred, pred_cost, state,
                                         heap, pos, touched, akey, aref, budget,
                                         I[_H_SCR + 3:_H_SCR + 7], dirty)
        if k_aug == -2:
            k_aug = 0               # a repair was abandoned at the budget: solve() starts over
            aborted = True
            I[_H_FORCE] = 1
            # and the next 2**j - 1 updates after the j-th abandoned repair in a row too
            I[_H_ABORTS] = min(I[_H_ABORTS] + 1, _REC_MAX_BACKOFF)
            I[_H_SKIP] = (1 << I[_H_ABORTS]) - 1
        elif k_aug < 0:
            return 6
    if done < n_own:
        a0 = ptr2[done]
        rest = ptr2[done:] - a0
        if by_row:
            _update_rows(owners[done:], rest, idx2[a0:], c2[a0:], nl, nr, T, solved,
                         r_start, r_len, r_cap, r_col, r_cost, r_top,
                         c_start, c_len, c_cap, c_row, c_top,
                         row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos,
                         dlist, dcnt)
        else:
            _update_cols(owners[done:], rest, idx2[a0:], c2[a0:], nl, nr, T, solved,
                         r_start, r_len, r_cap, r_col, r_cost, r_top,
                         c_start, c_len, c_cap, c_row, c_top,
                         row_to, match_cost, col_from, col_sat, pi, t_bal, hc, hr, hsz, tpos,
                         dlist, dcnt)
    if not eager or n_own == 0:
        return 0
    I[_H_EAUG] += k_aug
    I[_H_ESCAN] += sc
    if done:
        # running mean of the nodes scanned per repaired feature: a count, not a time, so
        # the decision does not depend on the machine's load
        per = sc / done
        ab = (1.0 if aborted else 0.0) / done
        avg = F[_F_AVG]
        F[_F_AVG] = per if avg != avg else 0.8 * avg + 0.2 * per
        F[_F_ABORT] = 0.8 * F[_F_ABORT] + 0.2 * ab
    if sc > budget and done < n_own:
        I[_H_FORCE] = 1                     # the rest would cost more than a cold solve
    if not aborted and done == n_own:
        I[_H_ABORTS] = 0
    if done == n_own and t_bal[0] == 0 and not aborted:
        cost = _block_cost(nl, nr, T, row_to, match_cost, pi, 16.0 * T, dirty, bcnt, bsum)
        if cost == cost:                    # not NaN: repaired completely, state balanced
            F[_F_COST] = cost
            I[_H_VALID] = 1
    return 0


@njit(cache=True)
def _update_one(by_row, o, idx, costs, upper, I, F, S, r_col, r_cost, c_row):
    """``_apply_update`` for the single feature ``o`` (owner and ptr in header scratch)."""
    I[_H_SCR] = o
    I[_H_SCR + 1] = 0
    I[_H_SCR + 2] = idx.shape[0]
    return _apply_update(by_row, I[_H_SCR:_H_SCR + 1], I[_H_SCR + 1:_H_SCR + 3], idx, costs,
                         upper, I, F, S, r_col, r_cost, c_row)


@njit(cache=True)
def _dual_violation(nl, nr, T, r_start, r_len, r_col, r_cost,
                    row_to, match_cost, col_from, col_sat, pi):
    """Most negative reduced cost over all residual arcs (0 when feasible)."""
    t = nl + nr
    worst = 0.0
    for p in range(nl):
        s = r_start[p]
        for k in range(s, s + r_len[p]):
            q = r_col[k]
            w = nl + q
            if row_to[p] == q:
                rc = -r_cost[k] + pi[w] - pi[p]
            else:
                rc = r_cost[k] + pi[p] - pi[w]
            if rc < worst:
                worst = rc
        if row_to[p] == -1:
            rc = -T + pi[t] - pi[p]
        else:
            rc = T + pi[p] - pi[t]
        if rc < worst:
            worst = rc
    for q in range(nr):
        w = nl + q
        if col_sat[q]:
            rc = pi[t] - pi[w]
        else:
            rc = pi[w] - pi[t]
        if rc < worst:
            worst = rc
    return worst


# ----------------------------------------------------------------------------------------
# edge storage
# ----------------------------------------------------------------------------------------

@njit(cache=True)
def _counting_order(keys, n_keys):
    """Stable order of ``keys`` (ints in [0, n_keys)) by counting sort: O(len + n_keys)."""
    cnt = np.zeros(n_keys + 1, np.int64)
    for i in range(keys.shape[0]):
        cnt[keys[i] + 1] += 1
    for k in range(n_keys):
        cnt[k + 1] += cnt[k]
    order = np.empty(keys.shape[0], np.int64)
    for i in range(keys.shape[0]):
        k = keys[i]
        order[cnt[k]] = i
        cnt[k] += 1
    return order


@njit(cache=True)
def _pair_order(li, ri, nl, nr):
    """Stable row-major order of the pairs (by left index, then right index; the order of
    ``np.lexsort((ri, li))``) by two counting sorts, and the position in that order of the
    first pair equal to its predecessor (-1: no duplicate)."""
    o1 = _counting_order(ri, nr)
    lo = np.empty(o1.shape[0], np.int64)
    for i in range(o1.shape[0]):
        lo[i] = li[o1[i]]
    o2 = _counting_order(lo, nl)
    order = np.empty(o1.shape[0], np.int64)
    for i in range(o1.shape[0]):
        order[i] = o1[o2[i]]
    dup = -1
    for i in range(1, order.shape[0]):
        if li[order[i]] == li[order[i - 1]] and ri[order[i]] == ri[order[i - 1]]:
            dup = i
            break
    return order, dup


def _packed(owner, idx, cost, n):
    """Adjacency lists in one array with 2 free slots per list: ``owner`` (sorted; each list
    in the given order) -> ``(idx int32, cost float64 or None, start, len, cap, used size)``;
    the arrays get 50 % spare room at the top for relocated lists (at least 16 slots).

    Examples
    --------
    >>> idx, cost, start, ln, cap, size = _packed(np.array([0, 0, 2]), np.array([5, 7, 1]), None, 3)
    >>> idx[:size].tolist(), start.tolist(), ln.tolist(), cap.tolist(), cost is None
    ([5, 7, 0, 0, 0, 0, 1, 0, 0], [0, 4, 6], [2, 0, 1], [4, 2, 3], True)
    """
    ln = np.bincount(owner, minlength=n).astype(np.int64)
    cap = ln + 2
    start = np.zeros(n, dtype=np.int64)
    if n:
        start[1:] = np.cumsum(cap)[:-1]
    size = int(cap.sum())
    out = np.zeros(max(size + size // 2, 16), dtype=np.int32)
    out_cost = None if cost is None else np.zeros(out.shape[0], dtype=np.float64)
    if owner.size:
        slot = start[owner] + (np.arange(owner.size) - np.repeat(np.cumsum(ln) - ln, ln))
        out[slot] = idx
        if cost is not None:
            out_cost[slot] = cost
    return out, out_cost, start, ln, cap, size


# ----------------------------------------------------------------------------------------
# input checks
# ----------------------------------------------------------------------------------------

def as_index_array(value, name: str, upper: int) -> np.ndarray:
    """A 1-D int64 copy of ``value`` with every entry in ``[0, upper)``; InputError naming ``name``.

    Examples
    --------
    >>> as_index_array([2, 0], "left_idx", 3).tolist()
    [2, 0]
    """
    arr = np.asarray(value)
    if arr.ndim != 1:
        raise InputError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if arr.size == 0:
        return np.zeros(0, dtype=np.int64)
    if arr.dtype.kind not in "iu":
        if arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise InputError(f"{name} must contain integers, got dtype {arr.dtype}")
    arr = arr.astype(np.int64, copy=True)
    bad = np.flatnonzero((arr < 0) | (arr >= upper))
    if bad.size:
        raise InputError(f"{name} has index {int(arr[bad[0]])} at position {int(bad[0])} "
                         f"outside [0, {upper})")
    return arr


def as_cost_array(value, name: str, length: int) -> np.ndarray:
    """A float64 copy of ``value`` of shape ``(length,)``, checked as the engine's costs are;
    InputError naming ``name``.

    Examples
    --------
    >>> as_cost_array([0.5, 1.0], "cost", 2).tolist()
    [0.5, 1.0]
    """
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {value!r:.80}") from exc
    if arr.ndim == 0 and length == 0:
        arr = arr.reshape(0)
    if arr.ndim != 1 or arr.shape[0] != length:
        raise InputError(f"{name} must have shape ({length},), got {arr.shape}")
    nan = np.flatnonzero(np.isnan(arr))
    if nan.size:
        raise InputError(f"{name} contains NaN at position {int(nan[0])}")
    neg = np.flatnonzero(arr < 0)
    if neg.size:
        raise InputError(f"{name} must be >= 0, got {arr[neg[0]]} at position {int(neg[0])}")
    return arr


def check_candidates(n_left: int, n_right: int, left_idx, right_idx, cost,
                     names=("left_idx", "right_idx", "cost")):
    """Validate a candidate list and return ``(left_idx, right_idx, cost)`` as fresh arrays.

    Raises :class:`~fitmatch.errors.InputError` for indices out of range, duplicate pairs,
    negative or NaN costs, or mismatched lengths.  ``+inf`` costs are allowed (never matched).

    Examples
    --------
    >>> check_candidates(2, 2, [0, 1], [1, 1], [0.5, 2.0])[2]
    array([0.5, 2. ])
    """
    li = as_index_array(left_idx, names[0], n_left)
    ri = as_index_array(right_idx, names[1], n_right)
    if li.shape != ri.shape:
        raise InputError(f"{names[0]} and {names[1]} must have the same length, "
                         f"got {li.shape[0]} and {ri.shape[0]}")
    c = as_cost_array(cost, names[2], li.shape[0])
    if li.size:
        order, dup = _pair_order(li, ri, n_left, n_right)
        if dup >= 0:
            j = order[dup]
            raise InputError(f"duplicate candidate pair ({int(li[j])}, {int(ri[j])}) "
                             f"in {names[0]}/{names[1]} at position {int(j)}")
    return li, ri, c


# ----------------------------------------------------------------------------------------
# public class
# ----------------------------------------------------------------------------------------

class _HeaderFlag:
    """A bool attribute kept in slot ``slot`` of the instance's packed int64 buffer ``_I``
    (where the compiled update reads and writes it)."""

    def __init__(self, slot, doc):
        self.slot = slot
        self.__doc__ = doc

    def __get__(self, obj, owner=None):
        return self if obj is None else bool(obj._I[self.slot])

    def __set__(self, obj, value):
        obj._I[self.slot] = bool(value)


class SparseAssignment:
    """Exact sparse assignment with outlier model and dummy features, with flow recycling.

    Parameters
    ----------
    n_left, n_right : int
        Numbers of left and right features (either may be 0).
    left_idx, right_idx : array_like of int, shape (E,)
        Candidate pairs ``(left_idx[k], right_idx[k])``; no pair may repeat.
    cost : array_like of float, shape (E,)
        ``D_pq >= 0`` of each candidate (``+inf`` allowed: never matched).  Pairs with
        ``D_pq >= outlier_cost`` are dropped: they can never beat the outlier model.
    outlier_cost : float
        ``T > 0``: the cost of a feature going to the outlier model (and of a dummy feature).

    Raises
    ------
    InputError
        Bad input, naming the argument; also ``n_left`` or ``n_right`` above
        :data:`MAX_FEATURES` (refused before any allocation).

    Notes
    -----
    ``solve()`` returns the optimum of the paper's balanced problem,
    ``sum of matched D_pq + T * (max(n_left, n_right) - number matched)``, equal to the optimal
    ``linear_sum_assignment`` cost of the dense square matrix padded with dummies whose entries
    are ``min(D_pq, T)`` for candidates and ``T`` elsewhere.  After ``update_left`` /
    ``update_right`` the next ``solve()`` recycles the previous flow and potentials: only the
    changed features' flow is cancelled and re-augmented.  All indices refer to the caller's
    original numbering; inputs are copied.  With ``eager = True`` (default) an update on a
    solved instance re-augments at once, feature by feature (each change then pairs its own
    excess and deficit, which are usually close); with ``eager = False`` all changed features
    are re-augmented together by the next ``solve()``.  The state (flow + potentials) satisfies
    reduced-cost optimality after every ``solve()``; :meth:`dual_violation` measures it.

    Examples
    --------
    >>> a = SparseAssignment(3, 2, [0, 0, 1, 2], [0, 1, 1, 1], [1.0, 2.0, 0.5, 3.0],
    ...                      outlier_cost=4.0)
    >>> a.solve()        # 0->0 (1.0) + 1->1 (0.5) + left 2 is an outlier (4.0)
    5.5
    >>> a.match_left.tolist()
    [0, 1, -1]
    >>> a.update_left(1, [], [])           # feature 1 loses its candidates
    >>> a.solve()        # 0->0 (1.0) + 2->1 (3.0) + left 1 is an outlier (4.0)
    8.0
    >>> a.match_right.tolist()
    [0, 2]
    """

    def __init__(self, n_left, n_right, left_idx, right_idx, cost, outlier_cost):
        nl = positive_int(n_left, "n_left", minimum=0)
        nr = positive_int(n_right, "n_right", minimum=0)
        for name, v in (("n_left", nl), ("n_right", nr)):
            if v > MAX_FEATURES:
                raise InputError(f"{name} must be <= MAX_FEATURES = {MAX_FEATURES} (about 150 bytes "
                                 f"of solver state per feature), got {v}")
        T = positive_float(outlier_cost, "outlier_cost")
        li, ri, c = check_candidates(nl, nr, left_idx, right_idx, cost)
        self.n_left, self.n_right, self.outlier_cost = nl, nr, T
        keep = np.flatnonzero(c < T)
        li, ri, c = li[keep], ri[keep], c[keep]
        # row-major storage with per-row capacity (slack regions, relocated when they grow)
        order = _pair_order(li, ri, nl, nr)[0]       # = np.lexsort((ri, li)), in O(E + n)
        li, ri, c = li[order], ri[order], c[order]
        r_col, r_cost, r_start, r_len, r_cap, size = _packed(li, ri, c, nl)
        # column-major adjacency (row ids only), for update_right
        corder = _counting_order(ri, nr)             # = np.argsort(ri, kind="stable")
        c_row, _, c_start, c_len, c_cap, csize = _packed(ri[corder], li[corder], None, nr)
        self._r_col, self._r_cost, self._c_row = r_col, r_cost, c_row
        # flow state, potentials, Dijkstra work arrays and recycling bookkeeping, packed in
        # three buffers (see _views); the named arrays below are views into them
        ni, nf, ns = _buffer_sizes(nl, nr)
        self._I = np.zeros(ni, dtype=np.int64)
        self._F = np.zeros(nf, dtype=np.float64)
        self._S = np.zeros(ns, dtype=np.int8)
        (self._row_to, self._col_from, self._hc, self._hr, self._tpos, self._dlist, self._pred,
         self._heap, self._pos, self._touched, self._aref, self._r_start, self._r_len,
         self._r_cap, self._c_start, self._c_len, self._c_cap, _, _, self._dirty, _,
         self._match_cost, self._pi, self._dist, self._pred_cost, self._akey, _, _, self._state,
         self._col_sat) = \
            _views(self._I, self._F, self._S, nl, nr)
        I = self._I
        self._t_bal = I[_H_TBAL:_H_TBAL + 1]
        self._hsz = I[_H_HSZ:_H_HSZ + 2]         # max-heaps (by potential) of the sink's
        self._dcnt = I[_H_DCNT:_H_DCNT + 1]      # residual out-arcs; deficits made by updates
        self._r_top = I[_H_RTOP:_H_RTOP + 1]
        self._c_top = I[_H_CTOP:_H_CTOP + 1]
        self._r_start[:], self._r_len[:], self._r_cap[:] = r_start, r_len, r_cap
        self._c_start[:], self._c_len[:], self._c_cap[:] = c_start, c_len, c_cap
        I[_H_RTOP], I[_H_CTOP], I[_H_NL], I[_H_NR] = size, csize, nl, nr
        I[_H_TBAL] = -nl
        I[_H_EAGER] = 1
        I[_H_COLD] = -1
        self._F[_F_T] = T
        self._F[_F_AVG] = np.nan
        self._row_to[:] = -2
        self._col_from[:] = -1
        self._dirty[:] = 1
        self._dist[:] = np.inf
        self._pred[:] = -1
        self._pos[:] = -1
        self._tpos[:] = -1
        self._arr_pops = _ARR_MAX_POPS
        self._arr_window = _ARR_WINDOW
        self._cold_start = "auto"      # "auto" | "greedy" | "arr" | "dense" | "heap" (tests, benchmarks)
        self.last_stats = {}

    # -- recycling bookkeeping (stored in the packed buffers, where the compiled update
    # reads and writes it) ----------------------------------------------------------------
    eager = _HeaderFlag(_H_EAGER, "Re-augment at once after an update on a solved instance "
                                  "(default True).")
    _solved = _HeaderFlag(_H_SOLVED, "A solve() has run.")
    _force_cold = _HeaderFlag(_H_FORCE, "The next solve() starts over.")

    @property
    def _cost(self):
        """Cost of the current balanced optimal state, or None (changed since)."""
        return float(self._F[_F_COST]) if self._I[_H_VALID] else None

    @_cost.setter
    def _cost(self, value):
        self._I[_H_VALID] = value is not None
        if value is not None:
            self._F[_F_COST] = value

    @property
    def _cold_scanned(self):
        """Work of the last cold solve in scanned-node units (None: no cold solve yet)."""
        v = int(self._I[_H_COLD])
        return None if v < 0 else v

    @_cold_scanned.setter
    def _cold_scanned(self, value):
        self._I[_H_COLD] = -1 if value is None else value

    @property
    def _avg_rec_scan(self):
        """Running mean of the nodes scanned per repaired feature (None: none repaired)."""
        v = float(self._F[_F_AVG])
        return None if v != v else v

    @_avg_rec_scan.setter
    def _avg_rec_scan(self, value):
        self._F[_F_AVG] = np.nan if value is None else value

    @property
    def _eager_stats(self):
        """(augmentations, scanned nodes) of the eager repairs since the last solve()."""
        return [int(self._I[_H_EAUG]), int(self._I[_H_ESCAN])]

    @_eager_stats.setter
    def _eager_stats(self, value):
        self._I[_H_EAUG], self._I[_H_ESCAN] = value

    # -- properties -------------------------------------------------------------------
    @property
    def n_edges(self) -> int:
        """Number of stored candidate edges (those with cost < outlier_cost)."""
        return int(self._r_len.sum())

    @property
    def match_left(self) -> np.ndarray:
        """int array (n_left,): matched right index, or -1 (outlier / matched to a dummy)."""
        self._require_solved("match_left")
        out = self._row_to.copy()
        out[out < 0] = -1
        return out

    @property
    def match_right(self) -> np.ndarray:
        """int array (n_right,): matched left index, or -1."""
        self._require_solved("match_right")
        return self._col_from.copy()

    @property
    def nbytes(self) -> int:
        """Bytes held by the instance (edge storage, state and work arrays)."""
        return int(sum(v.nbytes for v in (self._I, self._F, self._S, self._r_col, self._r_cost,
                                          self._c_row)))

    def _require_solved(self, what):
        if not self._solved or self._cost is None:
            raise InputError(f"{what} is only available after solve()")

    # -- updates ----------------------------------------------------------------------
    def _ensure_space(self, rows: bool, extra: int):
        """Room for ``extra`` more slots at the top of the row (``rows``) or column adjacency,
        grown at least 2x. Never compacted, and it need not be: a list is relocated only to a
        block more than twice its capacity, so the regions it abandoned total less than its
        live capacity, and the garbage of a side stays below the sum of its capacities
        (checked in tests/test_assignment_engine.py)."""
        idx, top = (self._r_col, self._r_top) if rows else (self._c_row, self._c_top)
        need = int(top[0]) + extra
        if need <= idx.shape[0]:
            return
        pad = max(need, 2 * idx.shape[0]) - idx.shape[0]
        if rows:
            self._r_col = np.concatenate([idx, np.zeros(pad, np.int32)])
            self._r_cost = np.concatenate([self._r_cost, np.zeros(pad)])
        else:
            self._c_row = np.concatenate([idx, np.zeros(pad, np.int32)])

    def _state_args(self):
        return (self._row_to, self._match_cost, self._col_from, self._col_sat, self._pi, self._t_bal,
                self._hc, self._hr, self._hsz, self._tpos, self._dlist, self._dcnt)

    def update_left(self, p, right_idx, cost) -> None:
        """Replace left feature ``p``'s candidate pairs by ``(p, right_idx[k])`` with ``cost[k]``.

        The next :meth:`solve` recycles the flow: only ``p``'s unit is re-routed.
        """
        p = self._check_feature(p, "p", self.n_left)
        idx = self._index_arg(right_idx, "right_idx", self.n_right)
        self._update(None, p, idx, cost, self.n_right, "right_idx", True)

    def update_left_many(self, rows, ptr, right_idx, cost) -> None:
        """Replace the candidates of several left features at once (CSR layout).

        Row ``rows[i]`` gets ``right_idx[ptr[i]:ptr[i+1]]`` with ``cost[ptr[i]:ptr[i+1]]``.
        Equivalent to calling :meth:`update_left` for each row, in order.
        """
        rows = self._owners(rows, "rows", self.n_left)
        ptr = self._ptr_arg(ptr, rows.shape[0])
        idx = self._index_arg(right_idx, "right_idx", self.n_right)
        self._update(rows, ptr, idx, cost, self.n_right, "right_idx", True)

    def update_right(self, q, left_idx, cost) -> None:
        """Replace right feature ``q``'s candidate pairs by ``(left_idx[k], q)`` with ``cost[k]``."""
        q = self._check_feature(q, "q", self.n_right)
        idx = self._index_arg(left_idx, "left_idx", self.n_left)
        self._update(None, q, idx, cost, self.n_left, "left_idx", False)

    def update_right_many(self, cols, ptr, left_idx, cost) -> None:
        """Replace the candidates of several right features at once (CSR layout)."""
        cols = self._owners(cols, "cols", self.n_right)
        ptr = self._ptr_arg(ptr, cols.shape[0])
        idx = self._index_arg(left_idx, "left_idx", self.n_left)
        self._update(cols, ptr, idx, cost, self.n_left, "left_idx", False)

    def _owners(self, owners, name, upper):
        owners = np.atleast_1d(np.asarray(owners))
        owners = as_index_array(owners, name, upper) if owners.size else np.zeros(0, np.int64)
        if np.unique(owners).shape[0] != owners.shape[0]:
            raise InputError(f"{name}: features updated together must be distinct, "
                             f"got {owners.tolist()!r:.80}")
        return owners

    @staticmethod
    def _ptr_arg(ptr, n_owners):
        ptr = np.asarray(ptr)
        if ptr.dtype.kind not in "iu" or ptr.shape != (n_owners + 1,) or ptr[0] != 0 \
                or np.any(ptr[1:] < ptr[:-1]):
            raise InputError(f"ptr must be non-decreasing integers of length {n_owners + 1} "
                             f"starting at 0, got {ptr!r:.80}")
        return ptr.astype(np.int64)

    @staticmethod
    def _index_arg(idx, name, upper):
        """Indices as int64 (range, duplicates and costs are checked in the compiled update)."""
        idx = np.asarray(idx)
        if idx.ndim == 1 and idx.dtype == np.int64:
            return idx
        idx = np.atleast_1d(idx)
        if idx.dtype.kind not in "iu" or idx.ndim != 1:
            return as_index_array(idx, name, upper) if idx.size else np.zeros(0, np.int64)
        return idx.astype(np.int64)

    def _check_feature(self, idx, name, upper):
        if isinstance(idx, bool) or not isinstance(idx, (int, np.integer)):
            raise InputError(f"{name} must be an integer feature index, got {idx!r}")
        if not 0 <= idx < upper:
            raise InputError(f"{name}={int(idx)} is not a feature: must be in [0, {upper})")
        return int(idx)

    def _update(self, owners, ptr, idx, cost, upper, name, by_row):
        """Apply an update in one compiled call (``owners is None``: the single feature
        ``ptr``); everything else -- the entries' checks, the decision to repair at once, the
        repair and the recycling bookkeeping -- happens inside it."""
        try:
            c = np.asarray(cost, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"cost must be numeric, got {cost!r:.80}") from exc
        if c.shape != idx.shape:
            c = np.atleast_1d(c)
            if c.shape != idx.shape:
                raise InputError(f"cost must have shape {idx.shape}, got {c.shape}")
        if owners is not None and idx.shape[0] != ptr[-1]:
            raise InputError(f"{name} must have length {int(ptr[-1])}, got {idx.shape[0]}")
        while True:
            if owners is None:
                code = _update_one(by_row, ptr, idx, c, upper, self._I, self._F, self._S,
                                   self._r_col, self._r_cost, self._c_row)
            else:
                code = _apply_update(by_row, owners, ptr, idx, c, upper, self._I, self._F,
                                     self._S, self._r_col, self._r_cost, self._c_row)
            if code != 5:
                break
            self._ensure_space(True, int(self._I[_H_NEEDR]))
            self._ensure_space(False, int(self._I[_H_NEEDC]))
        if code:
            if owners is None:
                owners, ptr = np.array([ptr]), np.array([0, idx.shape[0]])
            self._raise_update_error(code, int(self._I[_H_POS]), owners, ptr, idx, c, upper,
                                     name)

    @staticmethod
    def _raise_update_error(code, j, owners, ptr, idx, c, upper, name):
        if code == 1:
            raise InputError(f"{name} has index {int(idx[j])} at position {j} outside [0, {upper})")
        if code == 2:
            raise InputError(f"cost contains NaN at position {j}")
        if code == 3:
            raise InputError(f"cost must be >= 0, got {c[j]} at position {j}")
        if code == 4:
            owner = int(owners[np.searchsorted(ptr, j, side="right") - 1])
            raise InputError(f"duplicate {name} {int(idx[j])} for feature {owner}")
        raise SolverError(  # pragma: no cover - impossible: the bypass always reaches t
            "assignment: an excess found no deficit (internal error)")

    # -- solving ----------------------------------------------------------------------
    def solve(self, cold: bool = False, fallback: bool = True) -> float:
        """Solve (or re-solve after updates) and return the balanced optimal cost.

        Parameters
        ----------
        cold : bool
            Discard the previous flow and potentials and solve from scratch.
        fallback : bool
            When recycling, solve cold instead if more than ``max(32, n_left // 4)`` units
            are pending, or once the shortest-path searches have scanned more nodes than the
            last cold solve's work in units of a recycling search's scanned node (a
            warm-start row scan counts 1/12, a node of the cold heap column Dijkstra 1/4 and
            of the other cold column Dijkstras 1/2: their costs relative to it), plus
            ``(n_left + n_right) / 8`` (a search that would pass this budget is abandoned
            where it is).  An eager update (see ``eager``) repairs at once only while its
            searches stay within half the cold work plus ``(n_left + n_right) / 16`` nodes,
            and only when the predicted work is below the cold work plus
            ``(n_left + n_right) / 8``: changed features times one plus the running mean of
            the nodes scanned per repaired feature, plus the cold work times the running
            rate of abandoned repairs per feature.  After the j-th abandoned repair in a
            row the next ``2**j - 1`` updates (``j <= 6``) are left to a cold solve.
            Recycling many changed features, or on expander-like graphs, can cost more than
            starting over.  Both routes are exact, and the choice depends on counts only,
            not on timings; ``last_stats['cold']`` / ``['fallback']`` tell which one ran.
        """
        nl, nr, T = self.n_left, self.n_right, self.outlier_cost
        I = self._I
        if not cold and I[_H_VALID] and I[_H_SOLVED]:
            # the eager updates left a balanced optimal state: nothing to re-augment
            ea, es = int(I[_H_EAUG]), int(I[_H_ESCAN])
            I[_H_EAUG:_H_ESCAN + 1] = 0
            I[_H_FORCE] = 0
            self.last_stats = {"augmentations": ea, "scanned_nodes": es, "sources": 0,
                               "cold": False, "fallback": False}
            return float(self._F[_F_COST])
        was_cold = cold or not self._solved
        first = not self._solved
        budget = np.iinfo(np.int64).max
        sources = None
        if not was_cold and fallback:
            if getattr(self, "_cold_scanned", None) is not None:
                budget = self._repair_budget()
            sources = np.flatnonzero(self._row_to == -2)
            pending = sources.shape[0] + max(int(self._t_bal[0]), 0)
            if self._force_cold or pending > max(32, nl // 4):
                was_cold = True       # a quarter of the rows changed: starting over is cheaper
        total = 0
        did_fallback = False
        while True:
            if was_cold:
                self._row_to[:] = -2
                self._col_from[:] = -1
                self._col_sat[:] = False
                self._pi[:] = 0.0
                self._t_bal[0] = -nl
                self._hsz[:] = 0
                self._tpos[:] = -1
                self._dcnt[0] = 0
                pops = cold_ssp = 0
                cold_heap = False
                if self._use_arr():
                    mode = self._cold_start
                    path = self._cold_path()
                    if mode == "arr":     # two passes, capped: then the general heap SSP
                        pops = _arr_init(nl, nr, T, self._r_start, self._r_len, self._r_col,
                                         self._r_cost, *self._state_args()[:10],
                                         self._arr_pops * nl + 64, 0, 2)
                    elif path in ("matrix", "dense"):   # rows are long: two capped passes
                        pops = _arr_init(nl, nr, T, self._r_start, self._r_len, self._r_col,
                                         self._r_cost, *self._state_args()[:10],
                                         min(self._arr_pops, _ARR_DENSE_POPS) * nl + 64, 0,
                                         _ARR_DENSE_PASSES)
                    else:                 # passes until a window of scans frees no row
                        pops = _arr_init(nl, nr, T, self._r_start, self._r_len, self._r_col,
                                         self._r_cost, *self._state_args()[:10],
                                         self._arr_pops * nl + 64,
                                         max(1, int(self._arr_window * nl)), _ARR_MAX_PASSES)
                    if mode != "arr":
                        cold_ssp = self._column_dijkstra(path)
                        cold_heap = path == "heap"
                else:
                    _greedy_init(nl, nr, T, self._r_start, self._r_len, self._r_col,
                                 self._r_cost, *self._state_args()[:10])
                self._solved = True
                budget = np.iinfo(np.int64).max
            if was_cold or sources is None:
                sources = np.flatnonzero(self._row_to == -2)
            if sources.shape[0] == 0 and self._t_bal[0] <= 0:
                n_aug = scanned = 0           # nothing to re-augment (e.g. eager updates did it)
                did_fallback = did_fallback or (was_cold and not (cold or first))
                break
            n_aug, scanned = _run_ssp(sources, nl, nr, T, self._r_start, self._r_len, self._r_col,
                                      self._r_cost, *self._state_args(), self._dist, self._pred,
                                      self._pred_cost, self._state, self._heap, self._pos,
                                      self._touched, self._akey, self._aref, budget, self._dirty)
            total += scanned
            if n_aug == -2:
                was_cold = did_fallback = True
                continue
            did_fallback = did_fallback or (was_cold and not (cold or first))
            break
        if n_aug < 0:  # pragma: no cover - impossible: the bypass always reaches t
            raise SolverError("assignment: an excess found no deficit (internal error)")
        if was_cold:
            # in units of a node of the recycling (general heap) Dijkstra: a row-reduction scan
            # costs ~1/12 of one, a node of the cold heap column Dijkstra ~1/4 (measured: 0.07-0.11
            # and 0.25-0.26 on the geometric, random, random20 and random50 families,
            # n = 5000), a node of the list / matrix column Dijkstra (long rows) counts 1/2
            self._cold_scanned = int(scanned) + int(cold_ssp) // (4 if cold_heap else 2) \
                + int(pops) // 12
        # keep potentials small: a constant shift changes no reduced cost
        self._cost = float(_finish(nl, nr, T, self._row_to, self._match_cost, self._pi, -1.0))
        self._dirty[:] = 1          # the block sums of eager updates start afresh
        ea, es = self._eager_stats
        self._eager_stats = [0, 0]
        self._force_cold = False
        if was_cold:
            ea = es = 0
        self.last_stats = {"augmentations": int(n_aug) + ea, "scanned_nodes": int(total) + es,
                           "sources": int(sources.shape[0]), "cold": bool(was_cold),
                           "fallback": did_fallback}
        return self._cost

    def _repair_budget(self) -> int:
        """Scanned nodes after which recycling is deemed dearer than a cold solve: the
        last cold solve's work (in scanned-node units) plus (n_left + n_right) / 8."""
        return self._cold_scanned + (self.n_left + self.n_right) // 8

    def _use_arr(self) -> bool:
        """Cold start by augmenting row reduction (dense-ish graphs) or plain greedy."""
        mode = self._cold_start
        if mode == "auto":
            return self.n_edges >= _ARR_MIN_DEGREE * max(self.n_left, 1)
        return mode in ("arr", "matrix", "dense", "heap")

    def _use_dense(self) -> bool:
        """Heap-free column Dijkstra for the cold phase when rows have many arcs."""
        return self._cold_path() != "heap"

    def _cold_path(self) -> str:
        """Column Dijkstra of the cold phase: ``"matrix"`` (dense cost matrix, when rows have
        many arcs, the graph fills at least 1/_MATRIX_MIN_FILL of the matrix and the matrix
        has at most _MATRIX_MAX_ENTRIES entries), ``"dense"`` (reached columns in a list;
        other graphs with long rows) or ``"heap"`` (binary heap; sparse graphs)."""
        mode = self._cold_start
        if mode in ("matrix", "dense", "heap"):
            return mode
        nl, nr, e = self.n_left, self.n_right, self.n_edges
        if e < _DENSE_MIN_DEGREE * max(nl, 1):
            return "heap"
        if nl * nr <= _MATRIX_MAX_ENTRIES and e * _MATRIX_MIN_FILL >= nl * nr:
            return "matrix"
        return "dense"

    def _column_dijkstra(self, path) -> int:
        """Run the cold shortest-path phase on ``path`` (see ``_cold_path``); returns the
        number of scanned nodes."""
        nl, nr, T = self.n_left, self.n_right, self.outlier_cost
        if not np.any(self._row_to == -2):
            return 0                      # the row reduction left no free row
        if path == "matrix":
            C = _dense_matrix(nl, nr, self._r_start, self._r_len, self._r_col, self._r_cost)
            return _matrix_ssp(nl, nr, T, C, *self._state_args()[:10], self._dist, self._pred,
                               self._pred_cost, self._state, self._touched, np.empty(nr),
                               np.empty(nr, np.int32), np.empty(nr))[1]
        use_heap = path == "heap"
        m = self.n_edges + 1 if use_heap else 0
        return _column_ssp(nl, nr, T, self._r_start, self._r_len, self._r_col, self._r_cost,
                           *self._state_args()[:10], self._dist, self._pred, self._pred_cost,
                           self._state, self._heap, self._touched, np.empty(m),
                           np.empty(m, np.int64), use_heap)[1]

    def dual_violation(self) -> float:
        """Largest violation of reduced-cost optimality (``>= 0``; 0 up to rounding).

        Examples
        --------
        >>> a = SparseAssignment(2, 2, [0, 1], [1, 0], [1.0, 1.0], outlier_cost=3.0)
        >>> _ = a.solve(); a.dual_violation() <= 1e-12
        True
        """
        self._require_solved("dual_violation")
        return -float(_dual_violation(self.n_left, self.n_right, self.outlier_cost, self._r_start,
                                      self._r_len, self._r_col, self._r_cost, self._row_to,
                                      self._match_cost, self._col_from, self._col_sat, self._pi))

    def _check_invariants(self) -> None:
        """Assert the internal bookkeeping (for tests): the sink's arc heaps hold exactly the
        saturated columns / bypass rows and satisfy the max-heap property on potentials."""
        nl = self.n_left
        for which, h, members in ((0, self._hc, nl + np.flatnonzero(self._col_sat)),
                                  (1, self._hr, np.flatnonzero(self._row_to == -1))):
            size = int(self._hsz[which])
            assert sorted(h[:size].tolist()) == sorted(members.tolist())
            assert np.all(self._tpos[h[:size]] == np.arange(size))
            keys = self._pi[h[:size]]
            assert np.all(keys[(np.arange(1, size) - 1) // 2] >= keys[1:size])
        matched = self._row_to >= 0
        assert np.all(self._col_from[self._row_to[matched]] == np.flatnonzero(matched))
        assert np.all(self._col_sat[self._row_to[matched]])

    def candidates(self):
        """Current candidate list as ``(left_idx, right_idx, cost)`` (stored edges only)."""
        rows = np.repeat(np.arange(self.n_left), self._r_len)
        idx = np.concatenate([np.arange(s, s + m) for s, m in zip(self._r_start, self._r_len)]) \
            if self.n_left else np.zeros(0, np.int64)
        idx = idx.astype(np.int64)
        return rows, self._r_col[idx].astype(np.int64), self._r_cost[idx].copy()
