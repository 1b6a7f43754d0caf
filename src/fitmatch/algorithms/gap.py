"""GAP, LS-GAP, H-GAP and LC-GAP (Isack & Boykov 2014, sections 3.1-3.4) on the sparse
assignment engine.

Per-model cost layout (shared by every function here)
----------------------------------------------------
Four arrays of equal length ``E`` (COO "triplets")::

    left_idx[k], right_idx[k], model_idx[k], cost[k]   meaning   D_pq(theta_h) = cost[k]
                                                        for p = left_idx[k], q = right_idx[k],
                                                            h = model_idx[k]

* ``0 <= p < n_left``, ``0 <= q < n_right``, ``0 <= h < n_models``; a triple ``(p, q, h)`` may
  appear once.  A missing triple means model ``h`` does not propose ``(p, q)`` (cost +inf).
* ``cost >= 0`` (``+inf`` allowed); triplets with ``cost >= outlier_cost`` are ignored: the
  outlier model phi (cost ``T`` for every pair, section 2.2) is always at least as good.
* The outlier model and the dummy features that balance ``n_left != n_right`` are implicit; a
  feature not matched goes to phi.  Matching cost is the balanced cost of the engine:
  ``sum of matched D_pq(theta_{f_p}) + T * (max(n_left, n_right) - number matched)``.

Energy (7): ``matching cost + beta * (number of models used by at least one match)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from fitmatch.engines.assignment import SparseAssignment, as_cost_array, as_index_array
from fitmatch.errors import InputError
from fitmatch.validation import positive_float, positive_int
from fitmatch.results import Result

__all__ = ["GAPResult", "Move", "gap", "ls_gap", "h_gap", "lc_gap"]


# ----------------------------------------------------------------------------------------
# results
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Move(Result):
    """One accepted local-search move: ``kind`` in {'add', 'delete', 'swap'}; ``added`` /
    ``removed`` model ids (-1 when none); ``energy`` after the move; ``evaluation`` is the
    index of the GAP instance that was accepted."""

    kind: str
    added: int
    removed: int
    energy: float
    evaluation: int


@dataclass(frozen=True)
class GAPResult(Result):
    """Matching with each match's model.

    Attributes
    ----------
    match_left : ndarray of int (n_left,)
        Matched right feature, or -1 (outlier model / dummy).
    match_right : ndarray of int (n_right,)
        Matched left feature, or -1.
    match_model : ndarray of int (n_left,)
        Model ``f_p`` of left feature p's match (-1 if unmatched).
    matching_cost : float
        ``sum D_pq(theta_{f_p}) + T * (max(n_left, n_right) - n_matched)``.
    label_cost : float
        ``beta * len(models_used)`` (0 for :func:`gap` and :func:`lc_gap`).
    energy : float
        ``matching_cost + label_cost`` (energy (7); energy (10) for LC-GAP).
    models_used : ndarray of int
        Sorted models assigned to at least one match.
    labels : ndarray of int
        Sorted label subset the matching was solved over (``L_t``).
    history : tuple of Move
        Accepted moves, in order (local searches only).
    n_evaluations : int
        Number of GAP instances solved.
    """

    match_left: np.ndarray
    match_right: np.ndarray
    match_model: np.ndarray
    matching_cost: float
    label_cost: float
    energy: float
    models_used: np.ndarray
    labels: np.ndarray
    history: tuple = field(default_factory=tuple)
    n_evaluations: int = 1

    @property
    def n_matched(self) -> int:
        return int((self.match_left >= 0).sum())


# ----------------------------------------------------------------------------------------
# triplet preprocessing
# ----------------------------------------------------------------------------------------

class _Triplets:
    """Validated triplets sorted by (p, q, cost, h); per-row CSR and per-model row lists."""

    def __init__(self, n_left, n_right, left_idx, right_idx, model_idx, cost, outlier_cost,
                 n_models=None):
        self.nl = positive_int(n_left, "n_left", minimum=0)
        self.nr = positive_int(n_right, "n_right", minimum=0)
        self.T = positive_float(outlier_cost, "outlier_cost")
        li = as_index_array(left_idx, "left_idx", self.nl)
        ri = as_index_array(right_idx, "right_idx", self.nr)
        if n_models is None:
            mi0 = np.asarray(model_idx)
            n_models = int(mi0.max()) + 1 if mi0.size else 0
            if mi0.size and mi0.min() < 0:
                raise InputError(f"model_idx has index {int(mi0.min())} outside [0, n_models)")
        self.K = positive_int(n_models, "n_models", minimum=0)
        hi = as_index_array(model_idx, "model_idx", max(self.K, 0))
        if not (li.shape == ri.shape == hi.shape):
            raise InputError(f"left_idx, right_idx and model_idx must have the same length, got "
                             f"{li.shape[0]}, {ri.shape[0]} and {hi.shape[0]}")
        c = as_cost_array(cost, "cost", li.shape[0])
        if li.size:
            key = (li * max(self.nr, 1) + ri) * max(self.K, 1) + hi
            srt = np.argsort(key, kind="stable")
            d = np.flatnonzero(key[srt][1:] == key[srt][:-1])
            if d.size:
                j = srt[d[0] + 1]
                raise InputError(f"duplicate triplet (p, q, h) = ({int(li[j])}, {int(ri[j])}, "
                                 f"{int(hi[j])}) at position {int(j)}")
        keep = c < self.T
        li, ri, hi, c = li[keep], ri[keep], hi[keep], c[keep]
        order = np.lexsort((hi, c, ri, li))
        self.p, self.q, self.h, self.c = li[order], ri[order], hi[order], c[order]
        self.row_ptr = np.zeros(self.nl + 1, dtype=np.int64)
        np.cumsum(np.bincount(self.p, minlength=self.nl), out=self.row_ptr[1:])
        # rows touched by each model
        pairs = np.unique(self.h * max(self.nl, 1) + self.p)
        mh, mp = pairs // max(self.nl, 1), pairs % max(self.nl, 1)
        self.model_ptr = np.zeros(self.K + 1, dtype=np.int64)
        np.cumsum(np.bincount(mh, minlength=self.K), out=self.model_ptr[1:])
        self.model_rows = mp.astype(np.int64)

    def mask(self, models) -> np.ndarray:
        m = np.zeros(self.K, dtype=np.bool_)
        if models is not None:
            idx = as_index_array(np.atleast_1d(np.asarray(models)), "models", self.K) \
                if len(np.atleast_1d(models)) else np.zeros(0, np.int64)
            m[idx] = True
        return m

    def rows_of(self, models) -> np.ndarray:
        if len(models) == 0:
            return np.zeros(0, dtype=np.int64)
        parts = [self.model_rows[self.model_ptr[h]:self.model_ptr[h + 1]] for h in models]
        return np.unique(np.concatenate(parts))


@njit(cache=True)
def _best_lists(rows, row_ptr, tq, tc, th, mask, old_mask, only_changed):
    """For each row, the best (lowest-cost) model of each (p, q) among ``mask``.

    Triplets are sorted by (p, q, cost, h), so the best model of a pair is the first triplet
    of its group whose model is in the mask.  With ``only_changed`` rows whose best list is
    the same under ``old_mask`` are skipped.  Returns (rows_out, ptr, cols, costs).
    """
    n = rows.shape[0]
    total = 0
    for i in range(n):
        p = rows[i]
        total += row_ptr[p + 1] - row_ptr[p]
    out_rows = np.empty(n, dtype=np.int64)
    ptr = np.zeros(n + 1, dtype=np.int64)
    cols = np.empty(total, dtype=np.int64)
    costs = np.empty(total, dtype=np.float64)
    n_out = 0
    m = 0
    for i in range(n):
        p = rows[i]
        start_m = m
        changed = not only_changed
        k = row_ptr[p]
        end = row_ptr[p + 1]
        while k < end:
            q = tq[k]
            g_end = k
            while g_end < end and tq[g_end] == q:
                g_end += 1
            new_k = -1
            old_k = -1
            for j in range(k, g_end):
                if new_k < 0 and mask[th[j]]:
                    new_k = j
                if old_k < 0 and old_mask[th[j]]:
                    old_k = j
            if new_k >= 0:
                cols[m] = q
                costs[m] = tc[new_k]
                m += 1
            if new_k != old_k:
                if new_k < 0 or old_k < 0 or tc[new_k] != tc[old_k]:
                    changed = True
            k = g_end
        if changed:
            out_rows[n_out] = p
            n_out += 1
            ptr[n_out] = m
        else:
            m = start_m
    return out_rows[:n_out], ptr[:n_out + 1], cols[:m], costs[:m]


@njit(cache=True)
def _match_models(match_left, row_ptr, tq, th, mask):
    """Model of each match: the first (cheapest, then lowest id) triplet of the pair in mask."""
    out = np.full(match_left.shape[0], -1, dtype=np.int64)
    for p in range(match_left.shape[0]):
        q = match_left[p]
        if q < 0:
            continue
        for k in range(row_ptr[p], row_ptr[p + 1]):
            if tq[k] == q and mask[th[k]]:
                out[p] = th[k]
                break
    return out


def _check_beta(beta):
    return positive_float(beta, "beta", allow_zero=True)


# ----------------------------------------------------------------------------------------
# the recycled GAP oracle used by the local searches
# ----------------------------------------------------------------------------------------

class _GapOracle:
    """Solves GAP restricted to label subsets, moving one SparseAssignment between subsets by
    updating only the left features whose best-model candidate list changes."""

    def __init__(self, trip: _Triplets, beta: float, initial_mask: np.ndarray):
        self.trip, self.beta = trip, beta
        self.loaded = initial_mask.copy()
        rows = np.arange(trip.nl, dtype=np.int64)
        r, ptr, cols, costs = _best_lists(rows, trip.row_ptr, trip.q, trip.c, trip.h,
                                          self.loaded, self.loaded, False)
        li = np.repeat(r, np.diff(ptr))
        self.a = SparseAssignment(trip.nl, trip.nr, li, cols, costs, outlier_cost=trip.T)
        self.n_evaluations = 0
        self.rows_updated = 0

    def energy(self, mask: np.ndarray):
        """(energy, matching cost, number of models used) of GAP over ``mask``."""
        trip = self.trip
        diff = np.flatnonzero(mask != self.loaded)
        if diff.size or self.n_evaluations == 0:
            rows = trip.rows_of(diff)
            r, ptr, cols, costs = _best_lists(rows, trip.row_ptr, trip.q, trip.c, trip.h,
                                              mask, self.loaded, True)
            if r.size:
                self.a.update_left_many(r, ptr, cols, costs)
                self.rows_updated += int(r.size)
            self.loaded = mask.copy()
        cost = self.a.solve()
        self.n_evaluations += 1
        ml = self.a.match_left
        models = _match_models(ml, trip.row_ptr, trip.q, trip.h, self.loaded)
        n_used = int(np.unique(models[models >= 0]).size)
        return cost + self.beta * n_used, cost, n_used

    def result(self, history=()):
        trip = self.trip
        cost = self.a.solve()
        ml = self.a.match_left
        models = _match_models(ml, trip.row_ptr, trip.q, trip.h, self.loaded)
        used = np.unique(models[models >= 0])
        return GAPResult(ml, self.a.match_right, models, float(cost), self.beta * used.size,
                         float(cost + self.beta * used.size), used,
                         np.flatnonzero(self.loaded), tuple(history), self.n_evaluations)


def _better(e_new, e_cur):
    return e_new < e_cur - 1e-9 * max(1.0, abs(e_cur))


# ----------------------------------------------------------------------------------------
# public functions
# ----------------------------------------------------------------------------------------

def gap(n_left, n_right, left_idx, right_idx, model_idx, cost, outlier_cost, *,
        n_models=None, models=None, method="lap") -> GAPResult:
    """GAP (7)-(8) with beta = 0: optimal matching and match-to-model assignment.

    Parameters
    ----------
    n_left, n_right : int
        Numbers of left / right features.
    left_idx, right_idx, model_idx, cost : array_like, shape (E,)
        Per-model candidate costs ``D_pq(theta_h)`` in the triplet layout of this module.
    outlier_cost : float
        ``T > 0``, cost of the outlier model phi and of dummy features.
    n_models : int, optional
        Number of models (default ``max(model_idx) + 1``).
    models : array_like of int, optional
        Restrict the label space to this subset ``L_c`` (default: all models).
    method : {'lap', 'gstar'}
        'lap': reduction to a sparse LAP with the best model per pair (section 3.1.2).
        'gstar': min-cost flow on the graph G* of section 3.1.3, built literally with dummy
        features and the outlier model as an explicit complete model (O(n^2 |L|) arcs; a slow
        cross-check for small instances, Lemma 3.1).

    Returns
    -------
    GAPResult

    Examples
    --------
    >>> r = gap(2, 2, [0, 0, 1, 1], [0, 0, 1, 0], [0, 1, 1, 0], [0.5, 0.2, 0.1, 0.3],
    ...         outlier_cost=1.0)
    >>> r.match_left.tolist(), r.match_model.tolist(), round(r.matching_cost, 6)
    ([0, 1], [1, 1], 0.3)
    >>> round(gap(2, 2, [0, 0, 1, 1], [0, 0, 1, 0], [0, 1, 1, 0], [0.5, 0.2, 0.1, 0.3],
    ...           outlier_cost=1.0, method="gstar").matching_cost, 6)
    0.3
    """
    trip = _Triplets(n_left, n_right, left_idx, right_idx, model_idx, cost, outlier_cost, n_models)
    mask = np.ones(trip.K, dtype=np.bool_) if models is None else trip.mask(models)
    if method == "lap":
        oracle = _GapOracle(trip, 0.0, mask)
        oracle.energy(mask)
        return oracle.result()
    if method == "gstar":
        return _gap_gstar(trip, mask)
    raise InputError(f"method must be 'lap' or 'gstar', got {method!r}")


def ls_gap(n_left, n_right, left_idx, right_idx, model_idx, cost, outlier_cost, beta, *,
           n_models=None, initial=None, max_evaluations=None, seed=None) -> GAPResult:
    """LS-GAP (section 3.2): local search over label subsets for energy (7), beta >= 0.

    Starting from ``initial`` (default the empty set), the add / delete / swap neighbourhood
    ``N*`` of the current subset ``L_t`` is scanned (adds, then deletes, then swaps; in a
    random order within each kind when ``seed`` is given); the first subset whose GAP solution
    has lower energy (7) is accepted and the scan restarts around it.  Stops when no neighbour
    improves (a local minimum of energy (7) over GAP solutions) or after ``max_evaluations``
    GAP instances.  Every instance is solved exactly by recycling the previous flow: only the
    left features whose best-model candidate list changes are updated. The parameters not
    listed are as in :func:`gap`; ``result.history`` lists the accepted moves.

    Parameters
    ----------
    beta : float
        Label cost per model used (>= 0).
    initial : array_like of int, optional
        Starting label subset.
    max_evaluations : int, optional
        Cap on the number of GAP instances solved.
    seed : int, optional
        Shuffle the scanning order within each move kind.

    Examples
    --------
    >>> # two left features; model 0 matches both cheaply, model 1 only one
    >>> r = ls_gap(2, 2, [0, 1, 0], [0, 1, 0], [0, 0, 1], [0.2, 0.2, 0.0], 1.0, beta=0.5)
    >>> r.labels.tolist(), round(r.energy, 6), [m.kind for m in r.history]
    ([0], 0.9, ['add'])
    """
    trip = _Triplets(n_left, n_right, left_idx, right_idx, model_idx, cost, outlier_cost, n_models)
    beta = _check_beta(beta)
    cap = None if max_evaluations is None else positive_int(max_evaluations, "max_evaluations")
    cur = trip.mask(initial)
    oracle = _GapOracle(trip, beta, cur)
    e_cur, _, _ = oracle.energy(cur)
    rng = None if seed is None else np.random.default_rng(seed)
    history = []
    K = trip.K

    def neighbours(mask):
        inside = np.flatnonzero(mask)
        outside = np.flatnonzero(~mask)
        if rng is not None:
            inside, outside = rng.permutation(inside), rng.permutation(outside)
        for h in outside:
            yield "add", int(h), -1
        for h in inside:
            yield "delete", -1, int(h)
        for h in inside:
            for ell in outside:
                yield "swap", int(ell), int(h)

    improved = K > 0
    while improved:
        improved = False
        for kind, add, rem in neighbours(cur):
            if cap is not None and oracle.n_evaluations >= cap:
                break
            cand = cur.copy()
            if add >= 0:
                cand[add] = True
            if rem >= 0:
                cand[rem] = False
            e, _, _ = oracle.energy(cand)
            if _better(e, e_cur):
                cur, e_cur = cand, e
                history.append(Move(kind, add, rem, float(e), oracle.n_evaluations - 1))
                improved = True
                break
    oracle.energy(cur)
    return oracle.result(history)


def h_gap(n_left, n_right, left_idx, right_idx, model_idx, cost, outlier_cost, beta, *,
          n_models=None, max_evaluations=None) -> GAPResult:
    """H-GAP (section 3.3): greedy label addition for energy (7).

    From the empty set, repeatedly evaluate every single-model addition (recycled GAP solves)
    and add the best one while it lowers energy (7); at most ``|L|`` rounds, ``O(|L|^2)`` GAP
    instances.  Parameters as in :func:`ls_gap`.

    Examples
    --------
    >>> r = h_gap(2, 2, [0, 1, 0], [0, 1, 0], [0, 0, 1], [0.2, 0.2, 0.0], 1.0, beta=0.5)
    >>> r.labels.tolist(), round(r.energy, 6)
    ([0], 0.9)
    """
    trip = _Triplets(n_left, n_right, left_idx, right_idx, model_idx, cost, outlier_cost, n_models)
    beta = _check_beta(beta)
    cap = None if max_evaluations is None else positive_int(max_evaluations, "max_evaluations")
    cur = np.zeros(trip.K, dtype=np.bool_)
    oracle = _GapOracle(trip, beta, cur)
    e_cur, _, _ = oracle.energy(cur)
    history = []
    while True:
        best = (np.inf, -1)
        for h in np.flatnonzero(~cur):
            if cap is not None and oracle.n_evaluations >= cap:
                break
            cand = cur.copy()
            cand[h] = True
            e, _, _ = oracle.energy(cand)
            if e < best[0]:
                best = (e, int(h))
        if best[1] < 0 or not _better(best[0], e_cur):
            break
        cur = cur.copy()
        cur[best[1]] = True
        e_cur = best[0]
        history.append(Move("add", best[1], -1, float(e_cur), oracle.n_evaluations - 1))
    oracle.energy(cur)
    return oracle.result(history)


def lc_gap(n_left, n_right, left_idx, right_idx, model_idx, cost, outlier_cost, labels, *,
           n_models=None) -> GAPResult:
    """LC-GAP (section 3.4): optimal matching under a fixed labelling f, energy (10).

    Left feature ``p`` may only be matched through model ``labels[p]`` (its candidates are the
    triplets ``(p, q, labels[p])``), or go to the outlier model; ``labels[p] = -1`` leaves p
    only the outlier model.  Equivalent to min-cost flow on G*_f.

    Examples
    --------
    >>> r = lc_gap(2, 2, [0, 0, 1], [0, 1, 1], [0, 1, 1], [0.1, 0.0, 0.2], 1.0, labels=[0, 1])
    >>> r.match_left.tolist(), r.match_model.tolist(), round(r.energy, 6)
    ([0, 1], [0, 1], 0.3)
    """
    trip = _Triplets(n_left, n_right, left_idx, right_idx, model_idx, cost, outlier_cost, n_models)
    lab = np.asarray(labels)
    if lab.shape != (trip.nl,):
        raise InputError(f"labels must have shape ({trip.nl},), got {lab.shape}")
    if lab.size and (lab.dtype.kind not in "iu" or lab.min() < -1 or lab.max() >= trip.K):
        raise InputError(f"labels must be integers in [-1, {trip.K}), got "
                         f"{lab.min() if lab.dtype.kind in 'iu' else lab.dtype}")
    lab = lab.astype(np.int64)
    sel = trip.h == lab[trip.p] if trip.p.size else np.zeros(0, bool)
    a = SparseAssignment(trip.nl, trip.nr, trip.p[sel], trip.q[sel], trip.c[sel], outlier_cost=trip.T)
    cost_ = a.solve()
    ml = a.match_left
    mm = np.where(ml >= 0, lab, -1)
    return GAPResult(ml, a.match_right, mm, float(cost_), 0.0, float(cost_),
                     np.unique(mm[mm >= 0]), np.unique(lab[lab >= 0]), (), 1)


# ----------------------------------------------------------------------------------------
# GAP directly on G* (section 3.1.3): independent min-cost-flow cross-check
# ----------------------------------------------------------------------------------------

def _min_cost_flow(n_nodes, arcs, source, sink, amount):
    """Successive shortest paths with Bellman-Ford on the residual graph (pure Python).

    ``arcs``: list of (u, v, cost) unit-capacity arcs.  Returns (cost, flow per arc)."""
    head, cost_, cap, adj = [], [], [], [[] for _ in range(n_nodes)]
    for u, v, c in arcs:
        adj[u].append(len(head)); head.append(v); cost_.append(c); cap.append(1)
        adj[v].append(len(head)); head.append(u); cost_.append(-c); cap.append(0)
    total = 0.0
    for _ in range(amount):
        dist = [np.inf] * n_nodes
        pred = [-1] * n_nodes
        dist[source] = 0.0
        queue, inq = [source], [False] * n_nodes
        inq[source] = True
        while queue:                       # SPFA (Bellman-Ford with a queue)
            u = queue.pop(0)
            inq[u] = False
            for e in adj[u]:
                if cap[e] and dist[u] + cost_[e] < dist[head[e]] - 1e-12:
                    dist[head[e]] = dist[u] + cost_[e]
                    pred[head[e]] = e
                    if not inq[head[e]]:
                        inq[head[e]] = True
                        queue.append(head[e])
        if not np.isfinite(dist[sink]):
            raise RuntimeError("G*: no augmenting path (infeasible)")
        v = sink
        while v != source:
            e = pred[v]
            cap[e] -= 1
            cap[e ^ 1] += 1
            v = head[e ^ 1]
        total += dist[sink]
    flow = [1 - cap[2 * i] for i in range(len(arcs))]
    return total, flow


def _gap_gstar(trip: _Triplets, mask: np.ndarray) -> GAPResult:
    nl, nr, T, K = trip.nl, trip.nr, trip.T, trip.K
    n = max(nl, nr)
    models = list(np.flatnonzero(mask)) + ["phi"]
    H = len(models)
    # node numbering: s, t, n_p (n), n_q (n), n_ph (n*H), n_qh (n*H); features >= nl / nr are dummies
    s, t = 0, 1
    def n_p(p): return 2 + p
    def n_q(q): return 2 + n + q
    def n_ph(p, j): return 2 + 2 * n + p * H + j
    def n_qh(q, j): return 2 + 2 * n + n * H + q * H + j
    arcs, pair_arcs = [], []
    for p in range(n):
        arcs.append((s, n_p(p), 0.0))
        for j in range(H):
            arcs.append((n_p(p), n_ph(p, j), 0.0))
    for q in range(n):
        arcs.append((n_q(q), t, 0.0))
        for j in range(H):
            arcs.append((n_qh(q, j), n_q(q), 0.0))
    col = {h: j for j, h in enumerate(models[:-1])}
    for p, q, h, c in zip(trip.p, trip.q, trip.h, trip.c):
        if mask[h]:
            pair_arcs.append((len(arcs), int(p), int(q), int(h), float(c)))
            arcs.append((n_ph(p, col[h]), n_qh(q, col[h]), float(c)))
    phi = H - 1
    for p in range(n):          # outlier model: complete, cost T, dummies included
        for q in range(n):
            pair_arcs.append((len(arcs), p, q, -1, T))
            arcs.append((n_ph(p, phi), n_qh(q, phi), T))
    total, flow = _min_cost_flow(2 + 2 * n + 2 * n * H, arcs, s, t, n)
    ml = np.full(nl, -1, dtype=np.int64)
    mr = np.full(nr, -1, dtype=np.int64)
    mm = np.full(nl, -1, dtype=np.int64)
    for idx, p, q, h, c in pair_arcs:
        if flow[idx] and h >= 0:
            ml[p], mr[q], mm[p] = q, p, h
    used = np.unique(mm[mm >= 0])
    return GAPResult(ml, mr, mm, float(total), 0.0, float(total), used, np.flatnonzero(mask), (), 1)
