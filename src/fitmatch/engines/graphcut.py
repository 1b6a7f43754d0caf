"""α-expansion with label costs and Potts terms over a permissively licensed max-flow.

The energy of a labelling ``f`` of N sites with L labels is

.. math::

    E(f) = \\sum_p D_p(f_p) + \\sum_{(p,q) \\in \\mathcal{N}} w_{pq} [f_p \\ne f_q]
           + \\sum_{l} h_l \\, \\delta_l(f),   \\qquad \\delta_l(f) = [\\exists p: f_p = l]

(data, smooth and label parts; energies (6) and (9) of Isack & Boykov with ``w = λ``,
``h = β``). Optional per-label Potts factors ``c_l`` (``label_weights``) make the pairwise term
``w_{pq} min(c_{f_p}, c_{f_q}) [f_p ≠ f_q]``; with every ``c_l`` in [0.5, 1] it stays a metric
(``V(a, b) <= V(a, c) + V(c, b)``), so every expansion move stays submodular, and the pruning
bound below stays valid. An outlier label is simply a column of ``data_cost`` with a constant value and
``label_cost`` 0; the engine knows nothing of models.

An expansion move on label α lets every site keep its label (``x_p = 0``) or switch to α
(``x_p = 1``). Its binary energy is built following Delong, Osokin, Isack & Boykov,
"Fast approximate energy minimization with label costs" (IJCV 2012):

* Potts term (Kolmogorov–Zabih): ``E00 = w[f_p≠f_q]``, ``E01 = w[f_p≠α]``,
  ``E10 = w[α≠f_q]``, ``E11 = 0``; submodular because Potts is a metric.
* label cost of a used label ``l ≠ α``: an auxiliary node ``y_l`` (1 = "l disappears"),
  ``h_l (1 - y_l) + Σ_{p: f_p = l} h_l y_l (1 - x_p)`` — ``h_l`` is paid unless *all* sites
  of ``l`` switch to α (minimising over ``y_l`` gives exactly ``h_l [∃p∈P_l: x_p=0]``).
* label cost of α when α is unused: an auxiliary node ``z`` (1 = "α appears"),
  ``h_α z + Σ_p h_α (1 - z) x_p`` (exactly ``h_α [∃p: x_p = 1]``).

All pairwise terms are submodular, so the optimal move is a minimum s-t cut, solved by
:func:`min_cut` with our numba Dinic (:mod:`fitmatch.engines.maxflow`, the default: fastest
in ``benchmarks/graphcut_engines.py``) or Boykov–Kolmogorov, ``scipy.sparse.csgraph.maximum_flow``
(BSD) or OR-tools' ``SimpleMaxFlow`` (Apache-2.0). All need integer capacities: every move is scaled
to a fixed integer budget and rounded, and the move is then re-evaluated in floating point;
a move is accepted only when its float energy is lower, and the engine asserts that the
float energy of the cut never exceeds the current energy by more than the rounding bound.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from fitmatch.engines.maxflow import bk_source_side, dinic_source_side
from fitmatch.errors import InputError, SolverError

BACKENDS = ("numba", "dinic", "bk", "ortools", "scipy")

# compiled max-flow of each compiled backend ("numba" is the default: Dinic, the faster of the
# two on PEARL's expansion graphs in benchmarks/graphcut_engines.py)
_COMPILED_MAXFLOW = {"numba": dinic_source_side, "dinic": dinic_source_side, "bk": bk_source_side}

# integer budget (sum of all rounded capacities of one cut problem) per backend
_CAP_BUDGET = {"scipy": float(2**30), "ortools": float(2**52), "numba": float(2**52),
               "dinic": float(2**52), "bk": float(2**52)}

# numba backend: build each move's graph, cut it and compute the pruning bounds in compiled
# kernels (True, default) or with the numpy construction + :func:`min_cut` (False; the code
# path before the kernels, kept for tests and ``benchmarks/adelaide_pearl.py --timing``)
_COMPILED = True
# pruning bounds are computed for at most this many upcoming labels at a time (compiled path)
_BOUND_CHUNK = 64


# --------------------------------------------------------------------------------------
# min cut
# --------------------------------------------------------------------------------------
def min_cut(n_nodes: int, tails: np.ndarray, heads: np.ndarray, capacities: np.ndarray,
            source_caps: np.ndarray, sink_caps: np.ndarray, backend: str = "numba"):
    """Minimum s-t cut of a graph with float capacities (rounded to integers internally).

    Parameters
    ----------
    n_nodes : int
        Number of non-terminal nodes ``0..n_nodes-1``.
    tails, heads : ndarray of int, shape (M,)
        Directed arcs ``tails[k] -> heads[k]`` between non-terminal nodes.
    capacities : ndarray of float, shape (M,)
        Arc capacities, ``>= 0``; an arc is cut when its tail is on the source side and
        its head on the sink side.
    source_caps, sink_caps : ndarray of float, shape (n_nodes,)
        Capacities of ``s -> node`` (cut when the node is on the sink side) and
        ``node -> t`` (cut when the node is on the source side), ``>= 0``.
    backend : {"numba", "dinic", "bk", "ortools", "scipy"}
        Max-flow: our compiled Dinic (``"numba"``, the default, same as ``"dinic"``) or
        Boykov–Kolmogorov (``"bk"``) from :mod:`fitmatch.engines.maxflow`, OR-tools
        ``SimpleMaxFlow`` or ``scipy.sparse.csgraph.maximum_flow``. The compiled ones return
        the same cut (the smallest source side).

    Returns
    -------
    sink_side : ndarray of bool, shape (n_nodes,)
        True for nodes on the sink side of a minimum cut (for the rounded capacities).
    cut_value : float
        Float value (unrounded capacities) of the returned cut.
    tolerance : float
        Bound on ``cut_value - true minimum``: the rounding error of all capacities.

    Examples
    --------
    >>> import numpy as np
    >>> side, value, _ = min_cut(2, np.array([0]), np.array([1]), np.array([1.0]),
    ...                          np.array([3.0, 0.0]), np.array([0.0, 2.0]))
    >>> side.tolist(), round(value, 6)
    ([False, True], 1.0)
    """
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {BACKENDS}, got {backend!r}")
    tails = np.asarray(tails, dtype=np.int64)
    heads = np.asarray(heads, dtype=np.int64)
    capacities = np.asarray(capacities, dtype=np.float64)
    source_caps = np.asarray(source_caps, dtype=np.float64)
    sink_caps = np.asarray(sink_caps, dtype=np.float64)
    s, t = n_nodes, n_nodes + 1
    nodes = np.arange(n_nodes, dtype=np.int64)
    ms, mt = source_caps > 0, sink_caps > 0
    ma = capacities > 0
    all_t = np.concatenate([np.full(int(ms.sum()), s, np.int64), nodes[mt], tails[ma]])
    all_h = np.concatenate([nodes[ms], np.full(int(mt.sum()), t, np.int64), heads[ma]])
    all_c = np.concatenate([source_caps[ms], sink_caps[mt], capacities[ma]])
    total = float(all_c.sum())
    scale = _CAP_BUDGET[backend] / total if total > 0 else 1.0
    icap = np.rint(all_c * scale).astype(np.int64)
    tolerance = 0.5 * len(all_c) / scale if total > 0 else 0.0
    if backend in _COMPILED_MAXFLOW:
        source_side = _COMPILED_MAXFLOW[backend](n_nodes + 2, all_t, all_h, icap, s, t)[1]
    elif backend == "ortools":
        source_side = _reach_ortools(n_nodes + 2, all_t, all_h, icap, s, t)
    else:
        source_side = _reach_scipy(n_nodes + 2, all_t, all_h, icap, s, t)
    sink_side = ~source_side[:n_nodes]
    # float value of this cut
    side_full = np.concatenate([sink_side, [False, True]])
    cut = (~side_full[all_t]) & side_full[all_h]
    return sink_side, float(all_c[cut].sum()), tolerance


def _reach_ortools(n, tails, heads, icap, s, t):
    try:
        from ortools.graph.python import max_flow
    except ImportError as exc:
        raise ImportError("backend='ortools' needs the optional package ortools: "
                          "pip install 'fitmatch[ortools]'") from exc

    smf = max_flow.SimpleMaxFlow()
    source_side = np.zeros(n, dtype=bool)
    if len(tails) == 0:
        source_side[s] = True
        return source_side
    smf.add_arcs_with_capacity(tails, heads, icap)
    # OR-tools sizes its graph by the largest node index seen: make sure s and t exist
    smf.add_arc_with_capacity(t, s, 0)
    status = smf.solve(s, t)
    if status != smf.OPTIMAL:
        raise SolverError(f"OR-tools max-flow returned status {status}")
    idx = np.asarray(smf.get_source_side_min_cut(), dtype=np.int64)
    source_side[idx] = True
    return source_side


def _reach_scipy(n, tails, heads, icap, s, t):
    import scipy.sparse as sp
    from scipy.sparse.csgraph import breadth_first_order, maximum_flow

    source_side = np.zeros(n, dtype=bool)
    if len(tails) == 0:
        source_side[s] = True
        return source_side
    C = sp.csr_array((icap.astype(np.int32), (tails, heads)), shape=(n, n))
    C.sum_duplicates()
    res = maximum_flow(C, s, t, method="dinic")
    F = res.flow
    R = (C - F).tocsr()  # residual: cap - flow (reverse arcs get +flow)
    R.data[R.data < 0] = 0  # cannot happen for a valid flow; guard
    R.eliminate_zeros()
    order = breadth_first_order(R, s, directed=True, return_predecessors=False)
    source_side[order] = True
    return source_side


# --------------------------------------------------------------------------------------
# energy
# --------------------------------------------------------------------------------------
def energy_parts(data_cost: np.ndarray, label_cost: np.ndarray, edges: np.ndarray,
                 edge_weights: np.ndarray, labels: np.ndarray,
                 label_weights: np.ndarray | None = None) -> tuple[float, float, float]:
    """(data, smooth, label) parts of the energy of ``labels`` (see the module docstring);
    ``label_weights`` (L,): the per-label Potts factors ``c_l`` (None: all 1).

    Examples
    --------
    >>> import numpy as np
    >>> D = np.array([[0.0, 1.0], [1.0, 0.0]])
    >>> energy_parts(D, np.array([5.0, 7.0]), np.array([[0, 1]]), np.array([2.0]), np.array([0, 1]))
    (0.0, 2.0, 12.0)
    """
    labels = np.asarray(labels)
    data = float(data_cost[np.arange(len(labels)), labels].sum())
    if len(edges) and label_weights is not None:
        a, b = labels[edges[:, 0]], labels[edges[:, 1]]
        c = np.asarray(label_weights, dtype=np.float64)
        cut = a != b
        smooth = float((edge_weights[cut] * np.minimum(c[a[cut]], c[b[cut]])).sum())
    elif len(edges):
        smooth = float(edge_weights[labels[edges[:, 0]] != labels[edges[:, 1]]].sum())
    else:
        smooth = 0.0
    used = np.zeros(data_cost.shape[1], dtype=bool)
    used[labels] = True
    return data, smooth, float(label_cost[used].sum())


def expansion_move(data_cost: np.ndarray, label_cost: np.ndarray, edges: np.ndarray,
                   edge_weights: np.ndarray, labels: np.ndarray, alpha: int,
                   backend: str = "numba", label_weights: np.ndarray | None = None):
    """The optimal α-expansion of ``labels`` (for the rounded capacities).

    Inputs are taken as validated (use :func:`alpha_expansion` for checked entry);
    ``label_weights``: per-label Potts factors (None: all 1).

    Returns
    -------
    new_labels : ndarray of int64, shape (N,)
    cut_value : float
        Float energy of the binary move problem at the returned cut (``>=`` the energy of
        ``new_labels``; equal unless an auxiliary node is not at its optimum).
    tolerance : float
        Rounding bound of the cut (see :func:`min_cut`).

    Examples
    --------
    >>> import numpy as np
    >>> D = np.array([[0.0, 3.0], [0.0, 3.0], [3.0, 0.0]])
    >>> new, value, _ = expansion_move(D, np.array([1.0, 1.0]), np.zeros((0, 2), int),
    ...                                np.zeros(0), np.array([0, 0, 0]), alpha=1)
    >>> new.tolist(), round(value, 6)
    ([0, 0, 1], 2.0)
    """
    if backend in _COMPILED_MAXFLOW and _COMPILED:  # compiled graph construction (same graph as below)
        return _expansion_move_compiled(*_contiguous(data_cost, label_cost, edges, edge_weights, labels),
                                        int(alpha), None, _COMPILED_MAXFLOW[backend],
                                        lw=_label_weights(label_weights, data_cost.shape[1]))
    N, L = data_cost.shape
    f = labels
    idx = np.arange(N)
    u0 = data_cost[idx, f].astype(np.float64, copy=True)
    u1 = data_cost[:, alpha].astype(np.float64, copy=True)
    const = 0.0
    tails_l, heads_l, caps_l = [], [], []
    if len(edges):
        p, q = edges[:, 0], edges[:, 1]
        fp, fq = f[p], f[q]
        A = edge_weights * (fp != fq)
        B = edge_weights * (fp != alpha)
        C = edge_weights * (fq != alpha)
        if label_weights is not None:
            c = np.asarray(label_weights, dtype=np.float64)
            A = A * np.minimum(c[fp], c[fq])
            B = B * np.minimum(c[fp], c[alpha])
            C = C * np.minimum(c[fq], c[alpha])
        const += float(A.sum())
        # E = A + (C - A) x_p + (0 - C) x_q + (B + C - A) (1 - x_p) x_q
        u1 += np.bincount(p, weights=C - A, minlength=N) - np.bincount(q, weights=C, minlength=N)
        pc = B + C - A
        keep = pc > 0
        tails_l.append(p[keep])
        heads_l.append(q[keep])
        caps_l.append(pc[keep])
    used = np.zeros(L, dtype=bool)
    used[f] = True
    aux_u0, aux_u1 = [], []
    n_nodes = N
    # label cost of used labels other than alpha: y_l = 1 means l disappears
    for lab in np.flatnonzero(used & (label_cost > 0)):
        if lab == alpha:
            continue
        h = float(label_cost[lab])
        y = n_nodes
        n_nodes += 1
        aux_u0.append(h)
        aux_u1.append(0.0)
        members = np.flatnonzero(f == lab)
        tails_l.append(members)
        heads_l.append(np.full(len(members), y, np.int64))
        caps_l.append(np.full(len(members), h))
    if used[alpha]:
        const += float(label_cost[alpha])
    elif label_cost[alpha] > 0:
        h = float(label_cost[alpha])
        z = n_nodes
        n_nodes += 1
        aux_u0.append(0.0)
        aux_u1.append(h)
        cand = np.flatnonzero(u1 < np.inf)
        tails_l.append(np.full(len(cand), z, np.int64))
        heads_l.append(cand)
        caps_l.append(np.full(len(cand), h))
    U0 = np.concatenate([u0, np.asarray(aux_u0, dtype=np.float64)])
    U1 = np.concatenate([u1, np.asarray(aux_u1, dtype=np.float64)])
    m = np.minimum(U0, U1)
    const += float(m.sum())
    src_caps = U1 - m  # paid when on the sink side (x = 1)
    snk_caps = U0 - m  # paid when on the source side (x = 0)
    tails = np.concatenate(tails_l) if tails_l else np.zeros(0, np.int64)
    heads = np.concatenate(heads_l) if heads_l else np.zeros(0, np.int64)
    caps = np.concatenate(caps_l) if caps_l else np.zeros(0)
    sink_side, cut_value, tol = min_cut(n_nodes, tails, heads, caps, src_caps, snk_caps, backend)
    new = f.copy()
    new[sink_side[:N]] = alpha
    return new, const + cut_value, tol


# --------------------------------------------------------------------------------------
# alpha-expansion
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExpansionResult:
    """Result of :func:`alpha_expansion`.

    Attributes
    ----------
    labels : ndarray of int64, shape (N,)
        Column of ``data_cost`` chosen for each site.
    energy : float
        ``data + smooth + label``.
    data, smooth, label : float
        The three energy parts.
    n_sweeps : int
        Sweeps over the labels performed (the last one made no move, unless
        ``max_sweeps`` stopped the loop).
    n_moves : int
        Accepted (energy-decreasing) expansion moves.
    trace : ndarray, shape (n_moves + 1, 3)
        (data, smooth, label) after the initial labelling and after each accepted move.
    converged : bool
        True when the last sweep made no move.
    """

    labels: np.ndarray
    energy: float
    data: float
    smooth: float
    label: float
    n_sweeps: int
    n_moves: int
    trace: np.ndarray = field(repr=False)
    converged: bool = True


def _check_problem(data_cost, label_cost, edges, edge_weights):
    D = np.array(data_cost, dtype=np.float64, copy=True)
    if D.ndim != 2 or D.shape[0] < 1 or D.shape[1] < 1:
        raise InputError(f"data_cost must be a non-empty (N, L) array, got shape {D.shape}")
    if not np.all(np.isfinite(D)):
        raise InputError("data_cost must be finite")
    N, L = D.shape
    h = np.array(label_cost, dtype=np.float64, copy=True).reshape(-1) if np.ndim(label_cost) else \
        np.full(L, float(label_cost))
    if h.shape != (L,):
        raise InputError(f"label_cost must be a scalar or have shape ({L},), got {h.shape}")
    if not np.all(np.isfinite(h)) or np.any(h < 0):
        raise InputError(f"label_cost must be finite and >= 0, got min {h.min()!r}")
    if edges is None:
        e = np.zeros((0, 2), dtype=np.int64)
    else:
        e = np.array(edges, copy=True)
        if e.size == 0:
            e = np.zeros((0, 2), dtype=np.int64)
        if e.ndim != 2 or e.shape[1] != 2:
            raise InputError(f"edges must have shape (E, 2), got {e.shape}")
        if not np.issubdtype(e.dtype, np.integer):
            raise InputError(f"edges must be integer site indices, got dtype {e.dtype}")
        e = e.astype(np.int64)
        if len(e) and (e.min() < 0 or e.max() >= N):
            raise InputError(f"edges index sites 0..{N - 1}, got range {e.min()}..{e.max()}")
        if np.any(e[:, 0] == e[:, 1]):
            raise InputError("edges must not contain self-loops")
    if edge_weights is None:
        w = np.ones(len(e))
    elif np.ndim(edge_weights) == 0:
        w = np.full(len(e), float(edge_weights))
    else:
        w = np.array(edge_weights, dtype=np.float64, copy=True).reshape(-1)
    if w.shape != (len(e),):
        raise InputError(f"edge_weights must be a scalar or have shape ({len(e)},), got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InputError("edge_weights must be finite and >= 0")
    return D, h, e, w


def _label_weights(label_weights, L: int) -> np.ndarray:
    """The per-label Potts factors as the compiled kernels take them (all 1 when None)."""
    if label_weights is None:
        return np.ones(L)
    return np.ascontiguousarray(label_weights, dtype=np.float64)


def check_label_weights(label_weights, L: int):
    """``label_weights`` as a float (L,) array with every entry in [0.5, 1] (None stays None)."""
    if label_weights is None:
        return None
    c = np.array(label_weights, dtype=np.float64, copy=True).reshape(-1)
    if c.shape != (L,):
        raise InputError(f"label_weights must have shape ({L},), got {c.shape}")
    if not np.all((c >= 0.5) & (c <= 1.0)):
        raise InputError("label_weights must lie in [0.5, 1] (a metric Potts term)")
    return c


def _contiguous(D, h, e, w, f):
    """The arrays the compiled kernels take (no copy when already in that form)."""
    return (np.ascontiguousarray(D, dtype=np.float64), np.ascontiguousarray(h, dtype=np.float64),
            np.ascontiguousarray(np.reshape(e, (-1, 2)), dtype=np.int64),
            np.ascontiguousarray(w, dtype=np.float64), np.ascontiguousarray(f, dtype=np.int64))


def _cut_weight(N, e, w, f):
    """Per site: total weight of its incident edges whose ends have different labels."""
    if len(e) == 0:
        return np.zeros(N)
    cw = w * (f[e[:, 0]] != f[e[:, 1]])
    return np.bincount(e[:, 0], weights=cw, minlength=N) + np.bincount(e[:, 1], weights=cw, minlength=N)


def move_gain_bound(data_cost, label_cost, labels, alpha, cut_weight, data_now=None) -> float:
    """Lower bound on ``E(move) - E(labels)`` over all expansion moves of an *unused* label α.

    With ``g_p = D[p, α] - D[p, f_p] - c_p / 2`` (``c_p``: weight of p's currently cut
    edges; a Potts edge can only get cheaper when both its ends switch, by at most its
    weight, split half to each end) and ``P_l`` the sites of label l, any non-empty switched set S
    changes the energy by at least

    ``h_α + Σ_l [ Σ_{p∈P_l} min(0, g_p) + min(0, Σ_{p∈P_l} max(0, g_p) - h_l) ]``

    (label l's cost ``h_l`` is saved only when all of ``P_l`` switches). When the bound is
    ``>= 0`` no move on α can lower the energy, and :func:`alpha_expansion` skips the cut.

    Examples
    --------
    >>> import numpy as np
    >>> D = np.array([[1.0, 0.0], [1.0, 0.5]])
    >>> move_gain_bound(D, np.array([0.0, 2.0]), np.array([0, 0]), 1, np.zeros(2))
    0.5
    """
    N, L = data_cost.shape
    idx = np.arange(N)
    d_now = data_cost[idx, labels] if data_now is None else data_now
    g = data_cost[:, alpha] - d_now - 0.5 * cut_weight
    neg = np.bincount(labels, weights=np.minimum(g, 0.0), minlength=L)
    pos = np.bincount(labels, weights=np.maximum(g, 0.0), minlength=L)
    present = np.bincount(labels, minlength=L) > 0
    elim = np.minimum(0.0, pos - label_cost) * present
    return float(label_cost[alpha] + neg.sum() + elim.sum())


def _gain_bounds(D, h, f, alphas, cut_weight, d_now, DT=None):
    """:func:`move_gain_bound` for several (unused) labels at once, shape (len(alphas),)."""
    if len(alphas) == 0:
        return np.zeros(0)
    if not _COMPILED:
        return _gain_bounds_numpy(D, h, f, alphas, cut_weight, d_now)
    if DT is None:
        DT = np.ascontiguousarray(np.asarray(D, dtype=np.float64).T)
    return _gain_bounds_kernel(DT,
                               np.ascontiguousarray(h, dtype=np.float64),
                               np.ascontiguousarray(f, dtype=np.int64),
                               np.ascontiguousarray(alphas, dtype=np.int64),
                               d_now + 0.5 * cut_weight)


def _gain_bounds_numpy(D, h, f, alphas, cut_weight, d_now):
    """Reference (numpy) version of :func:`_gain_bounds`, kept for the tests."""
    G = D[:, alphas] - (d_now + 0.5 * cut_weight)[:, None]
    out = h[alphas] + np.minimum(G, 0.0).sum(axis=0)
    np.maximum(G, 0.0, out=G)
    for lab in np.unique(f):
        if h[lab] > 0:
            out += np.minimum(0.0, G[f == lab].sum(axis=0) - h[lab])
    return out


def alpha_expansion(data_cost, label_cost, edges=None, edge_weights=None, init_labels=None,
                    max_sweeps: int = 20, *, backend: str = "numba", label_order=None,
                    check: bool = True, prune: bool = True, label_weights=None) -> ExpansionResult:
    """Minimise data + Potts + label-cost energy by α-expansion (Delong et al.'s moves).

    Parameters
    ----------
    data_cost : array_like, shape (N, L)
        ``D[p, l]``, finite; an outlier label is an ordinary column (constant value,
        ``label_cost`` 0).
    label_cost : float or array_like, shape (L,)
        ``h_l >= 0`` paid once when label l is used by at least one site.
    edges : array_like of int, shape (E, 2), optional
        Neighbour pairs (each unordered pair once; no self-loops). None: no smoothness.
    edge_weights : float or array_like, shape (E,), optional
        Potts weights ``w_pq >= 0`` (default 1 per edge).
    init_labels : array_like of int, shape (N,), optional
        Starting labelling; default: every site on the label with the smallest total
        ``data_cost`` column sum plus label cost.
    max_sweeps : int
        Maximum number of sweeps over all labels (each label expanded once per sweep).
    backend : {"numba", "dinic", "bk", "ortools", "scipy"}
        Max-flow used for each move (see :func:`min_cut`; identical results up to ties).
    label_order : array_like of int, optional
        Order in which labels are expanded within a sweep (default ``0..L-1``); may be a
        subset, then only those labels are expanded.
    check : bool
        Validate and copy the inputs (False skips it for callers that already did).
    prune : bool
        Skip the cut for an unused label whose :func:`move_gain_bound` shows that no move
        can lower the energy (exact: the result is the same as without pruning). On the
        compiled backends the bound is first tightened along the Potts edges (a site that
        gains from the label pays for the edges to neighbours that would not switch), which
        skips most of the cuts of PEARL's first expansion over its proposals.
    label_weights : array_like, shape (L,), optional
        Per-label Potts factors ``c_l`` in [0.5, 1]: a cut edge between labels a and b costs
        ``w_pq · min(c_a, c_b)`` (e.g. a cheaper boundary between a model and the outlier
        label). Default: all 1 (plain Potts).

    Returns
    -------
    ExpansionResult

    Notes
    -----
    Each accepted move strictly lowers the float energy; the engine raises
    :class:`~fitmatch.errors.SolverError` if a min cut ever returned a move whose float
    energy exceeds the current one by more than the rounding bound (a max-flow bug).

    Examples
    --------
    Three sites on a chain, two labels plus an outlier column of constant cost 1.5:

    >>> import numpy as np
    >>> D = np.array([[0.0, 5.0, 1.5], [0.2, 5.0, 1.5], [5.0, 0.0, 1.5]])
    >>> res = alpha_expansion(D, [1.0, 1.0, 0.0], edges=[[0, 1], [1, 2]], edge_weights=0.5)
    >>> res.labels.tolist(), round(res.energy, 6)
    ([0, 0, 1], 2.7)
    """
    if check:
        D, h, e, w = _check_problem(data_cost, label_cost, edges, edge_weights)
    else:
        D, h, e, w = data_cost, label_cost, edges, edge_weights
    N, L = D.shape
    c = check_label_weights(label_weights, L) if check else label_weights
    lw = _label_weights(c, L)
    if isinstance(max_sweeps, bool) or not isinstance(max_sweeps, (int, np.integer)) or max_sweeps < 1:
        raise InputError(f"max_sweeps must be an integer >= 1, got {max_sweeps!r}")
    if init_labels is None:
        f = np.full(N, int(np.argmin(D.sum(axis=0) + h)), dtype=np.int64)
    else:
        f = np.array(init_labels, copy=True)
        if f.shape != (N,) or not np.issubdtype(f.dtype, np.integer):
            raise InputError(f"init_labels must be an integer array of shape ({N},), got "
                             f"{f.shape} {f.dtype}")
        f = f.astype(np.int64)
        if f.min() < 0 or f.max() >= L:
            raise InputError(f"init_labels must lie in 0..{L - 1}, got range {f.min()}..{f.max()}")
    if label_order is None:
        order = np.arange(L)
    else:
        order = np.asarray(label_order, dtype=np.int64).reshape(-1)
        if len(order) and (order.min() < 0 or order.max() >= L):
            raise InputError(f"label_order must lie in 0..{L - 1}")
    compiled = backend in _COMPILED_MAXFLOW and _COMPILED
    if compiled:
        D, h, e, w, f = _contiguous(D, h, e, w, f)
    parts = energy_parts(D, h, e, w, f, c)
    E = sum(parts)
    trace = [parts]
    n_moves = 0
    sweeps = 0
    converged = False
    idx = np.arange(N)
    cutw = _cut_weight(N, e, w, f) if prune else None
    d_now = D[idx, f]
    base = d_now + 0.5 * cutw if prune else None  # the site terms of move_gain_bound
    used = np.zeros(L, dtype=bool)
    used[f] = True
    bound = np.zeros(L)
    failed_at = np.full(L, -1, dtype=np.int64)  # n_moves when the cut on l last gave no move
    fresh = np.zeros(L, dtype=bool)  # bound[l] valid for the current f
    DT = None  # D transposed for the compiled bounds (made on first use)
    for sweeps in range(1, max_sweeps + 1):
        moved = False
        stale = True
        for i, alpha in enumerate(order):
            if failed_at[alpha] == n_moves:
                continue  # same labelling as when this move last failed: same cut, fails again
            if prune and not used[alpha]:
                if stale or not fresh[alpha]:
                    # bounds, for the current f, of the next unused labels still to visit in this
                    # sweep (a chunk: a move makes them stale, so don't compute far ahead)
                    rest = order[i:]
                    rest = rest[~used[rest]]
                    if _COMPILED:
                        rest = rest[:_BOUND_CHUNK]
                        fresh[:] = False
                    fresh[rest] = True
                    if DT is None and _COMPILED:
                        DT = np.ascontiguousarray(np.asarray(D, dtype=np.float64).T)
                    bound[rest] = _gain_bounds(D, h, f, rest, cutw, d_now, DT)
                    # tightened where the plain bound does not prune (derived for plain Potts
                    # capacities: not used with per-label factors)
                    if _COMPILED and len(e) and c is None:
                        lo = rest[bound[rest] < 0]
                        if len(lo):
                            bound[lo] = _pushed_gain_bounds(DT, h, e, w, f, lo, base)
                    stale = False
                if bound[alpha] >= 0:
                    continue
            if compiled:
                new, cut_value, tol, new_parts = _expansion_move_compiled(D, h, e, w, f, int(alpha), None,
                                                                          _COMPILED_MAXFLOW[backend], True, lw)
            else:
                new, cut_value, tol = expansion_move(D, h, e, w, f, int(alpha), backend, c)
                new_parts = energy_parts(D, h, e, w, new, c)
            E_new = sum(new_parts)
            slack = 2 * tol + 1e-9 * max(1.0, abs(E))
            if E_new > cut_value + slack:
                raise SolverError(f"expansion on label {alpha}: labelling energy {E_new} exceeds "
                                  f"its cut value {cut_value}")
            if cut_value > E + slack:
                raise SolverError(f"expansion on label {alpha}: min cut {cut_value} exceeds the "
                                  f"current energy {E} (max-flow failure)")
            if E_new < E - 1e-12 * max(1.0, abs(E)):
                f, E, parts = new, E_new, new_parts
                if prune:
                    stale = True
                    cutw = _cut_weight(N, e, w, f)
                    d_now = D[idx, f]
                    base = d_now + 0.5 * cutw
                    used[:] = False
                    used[f] = True
                trace.append(parts)
                n_moves += 1
                moved = True
            elif _COMPILED:
                failed_at[alpha] = n_moves
        if not moved:
            converged = True
            break
    return ExpansionResult(labels=f, energy=float(E), data=parts[0], smooth=parts[1], label=parts[2],
                           n_sweeps=sweeps, n_moves=n_moves, trace=np.asarray(trace, dtype=np.float64),
                           converged=converged)


# --------------------------------------------------------------------------------------
# compiled kernels (numba backend): move graph, min cut, pruning bounds
# --------------------------------------------------------------------------------------
@njit(cache=True)
def _move_graph(D, h, e, w, f, alpha, used, lw):
    """Arcs of the binary problem of the α-move, in :func:`min_cut`'s order.

    Same construction (and the same arc order, floating-point accumulation order of the unary
    terms included) as the numpy path of :func:`expansion_move`; returns
    ``(n_nodes, tails, heads, caps, const)`` with terminal arcs first (``s = n_nodes``,
    ``t = n_nodes + 1``) and zero capacities dropped.
    """
    N = D.shape[0]
    L = D.shape[1]
    E = e.shape[0]
    u0 = np.empty(N)
    u1 = np.empty(N)
    plus = np.zeros(N)
    minus = np.zeros(N)
    for p in range(N):
        u0[p] = D[p, f[p]]
    const = 0.0
    n_pair = 0
    pc = np.empty(E)
    for k in range(E):
        p, q = e[k, 0], e[k, 1]
        fp, fq = f[p], f[q]
        A = w[k] * min(lw[fp], lw[fq]) if fp != fq else 0.0
        B = w[k] * min(lw[fp], lw[alpha]) if fp != alpha else 0.0
        C = w[k] * min(lw[fq], lw[alpha]) if fq != alpha else 0.0
        const += A
        plus[p] += C - A
        minus[q] += C
        pc[k] = B + C - A
        if pc[k] > 0:
            n_pair += 1
    for p in range(N):
        u1[p] = D[p, alpha] + plus[p] - minus[p]
    # auxiliary nodes: one per used label l != alpha with h_l > 0, then z for unused alpha
    n_aux_y = 0
    n_member = 0
    for lab in range(L):
        if used[lab] and h[lab] > 0 and lab != alpha:
            n_aux_y += 1
    for p in range(N):
        lab = f[p]
        if lab != alpha and h[lab] > 0:
            n_member += 1
    has_z = (not used[alpha]) and h[alpha] > 0
    if used[alpha]:
        const += h[alpha]
    n_nodes = N + n_aux_y + (1 if has_z else 0)
    U0 = np.empty(n_nodes)
    U1 = np.empty(n_nodes)
    U0[:N] = u0
    U1[:N] = u1
    ynode = np.full(L, -1, np.int64)
    y = N
    for lab in range(L):
        if used[lab] and h[lab] > 0 and lab != alpha:
            ynode[lab] = y
            U0[y] = h[lab]
            U1[y] = 0.0
            y += 1
    if has_z:
        U0[y] = 0.0
        U1[y] = h[alpha]
    m_inner = n_pair + n_member + (N if has_z else 0)
    n_src = 0
    n_snk = 0
    src = np.empty(n_nodes)
    snk = np.empty(n_nodes)
    for v in range(n_nodes):
        mv = min(U0[v], U1[v])
        const += mv
        src[v] = U1[v] - mv
        snk[v] = U0[v] - mv
        if src[v] > 0:
            n_src += 1
        if snk[v] > 0:
            n_snk += 1
    # inner arcs in the numpy path's order: Potts pairs, members of each used label (by label), z
    it = np.empty(m_inner, np.int64)
    ih = np.empty(m_inner, np.int64)
    ic = np.empty(m_inner)
    j = 0
    for k in range(E):
        if pc[k] > 0:
            it[j] = e[k, 0]
            ih[j] = e[k, 1]
            ic[j] = pc[k]
            j += 1
    if n_member:
        # members grouped by label (ascending), each group in site order
        count = np.zeros(L + 1, np.int64)
        for p in range(N):
            if ynode[f[p]] >= 0:
                count[f[p] + 1] += 1
        for lab in range(L):
            count[lab + 1] += count[lab]
        for p in range(N):
            lab = f[p]
            if ynode[lab] >= 0:
                r = j + count[lab]
                count[lab] += 1
                it[r] = p
                ih[r] = ynode[lab]
                ic[r] = h[lab]
        j += n_member
    if has_z:
        for p in range(N):
            it[j] = n_nodes - 1
            ih[j] = p
            ic[j] = h[alpha]
            j += 1
    n_inner = 0
    for k in range(m_inner):
        if ic[k] > 0:
            n_inner += 1
    M = n_src + n_snk + n_inner
    tails = np.empty(M, np.int64)
    heads = np.empty(M, np.int64)
    caps = np.empty(M)
    s, t = n_nodes, n_nodes + 1
    j = 0
    for v in range(n_nodes):
        if src[v] > 0:
            tails[j] = s
            heads[j] = v
            caps[j] = src[v]
            j += 1
    for v in range(n_nodes):
        if snk[v] > 0:
            tails[j] = v
            heads[j] = t
            caps[j] = snk[v]
            j += 1
    for k in range(m_inner):
        if ic[k] > 0:
            tails[j] = it[k]
            heads[j] = ih[k]
            caps[j] = ic[k]
            j += 1
    return n_nodes, tails, heads, caps, const


@njit(cache=True)
def _gain_bounds_kernel(DT, h, f, alphas, base):
    """:func:`move_gain_bound` for several labels: ``DT = D.T``, ``base = d_now + cut_weight / 2``."""
    N = DT.shape[1]
    L = DT.shape[0]
    slot = np.full(L, -1, np.int64)
    K = 0
    for p in range(N):
        if slot[f[p]] < 0:
            slot[f[p]] = K
            K += 1
    labs = np.empty(K, np.int64)
    for lab in range(L):
        if slot[lab] >= 0:
            labs[slot[lab]] = lab
    A = len(alphas)
    neg = np.zeros(A)
    pos = np.zeros((A, K))
    for k in range(A):  # DT = D.T (C-contiguous): one contiguous row per label
        col = DT[alphas[k]]
        for p in range(N):
            g = col[p] - base[p]
            if g < 0:
                neg[k] += g
            else:
                pos[k, slot[f[p]]] += g
    out = np.empty(A)
    for k in range(A):
        val = h[alphas[k]] + neg[k]
        for i in range(K):
            hl = h[labs[i]]
            if hl > 0:
                d = pos[k, i] - hl
                if d < 0:
                    val += d
        out[k] = val
    return out


@njit(cache=True)
def _pushed_gain_bounds(DT, h, e, w, f, alphas, base):
    """:func:`move_gain_bound` of unused labels ``alphas``, tightened along the Potts edges.

    ``DT = D.T``, ``base = d_now + cut_weight / 2``. The bound is a dual one: with the site
    terms ``a_p = D[p, α] - base[p]``, each Potts edge (p, q) may move up to ``w - A / 2``
    (``A = w [f_p ≠ f_q]``) of ``a`` from one end to the other and the bound stays valid (in
    the move's graph this is a flow on the arc ``p -> q`` of capacity ``2w - A`` between 0 and
    that capacity, where :func:`move_gain_bound` uses ``w - A / 2``). One pass over the edges
    moves surplus (``a > 0``) towards deficit (``a < 0``): a site that gains from α but whose
    neighbours would not switch is charged for the edges it would cut. Every transfer lowers
    the deficit by what it takes from a surplus, so the result is never below
    :func:`move_gain_bound`; it is a lower bound on ``E(move) - E(labels)`` of every non-empty
    move on α, and ``>= 0`` proves that the cut on α finds no lower energy.
    """
    N = f.shape[0]
    L = DT.shape[0]
    E = e.shape[0]
    r = np.empty(E)  # how much of a each edge may move
    for k in range(E):
        r[k] = w[k] - (0.5 * w[k] if f[e[k, 0]] != f[e[k, 1]] else 0.0)
    slot = np.full(L, -1, np.int64)  # the used labels, numbered
    K = 0
    for p in range(N):
        if slot[f[p]] < 0:
            slot[f[p]] = K
            K += 1
    hl = np.empty(K)
    for lab in range(L):
        if slot[lab] >= 0:
            hl[slot[lab]] = h[lab]
    a = np.empty(N)
    pos = np.empty(K)
    out = np.empty(len(alphas))
    for i in range(len(alphas)):
        col = DT[alphas[i]]
        for p in range(N):
            a[p] = col[p] - base[p]
        for k in range(E):
            p, q = e[k, 0], e[k, 1]
            if a[q] < 0 < a[p]:
                d = min(r[k], a[p], -a[q])
                a[p] -= d
                a[q] += d
            elif a[p] < 0 < a[q]:
                d = min(r[k], a[q], -a[p])
                a[q] -= d
                a[p] += d
        val = h[alphas[i]]
        pos[:] = 0.0
        for p in range(N):
            if a[p] < 0:
                val += a[p]
            else:
                pos[slot[f[p]]] += a[p]
        for j in range(K):
            if hl[j] > 0 and pos[j] < hl[j]:
                val += pos[j] - hl[j]
        out[i] = val
    return out


@njit(cache=True)
def _apply_cut(side, tails, heads, caps, f, alpha):
    """New labels (sites on the sink side take α) and the float value of the cut."""
    new = f.copy()
    for p in range(len(f)):
        if not side[p]:
            new[p] = alpha
    value = 0.0
    for k in range(len(tails)):
        if side[tails[k]] and not side[heads[k]]:
            value += caps[k]
    return new, value


@njit(cache=True)
def _scaled_move_graph(D, h, e, w, f, alpha, budget, lw):
    """:func:`_move_graph` (the used labels taken from f) plus the integer capacities scaled to
    ``budget`` and the rounding bound of the cut."""
    used = np.zeros(D.shape[1], np.bool_)
    for p in range(f.shape[0]):
        used[f[p]] = True
    n_nodes, tails, heads, caps, const = _move_graph(D, h, e, w, f, alpha, used, lw)
    total = 0.0
    for k in range(caps.shape[0]):
        total += caps[k]
    scale = budget / total if total > 0 else 1.0
    icap = np.rint(caps * scale).astype(np.int64)
    tol = 0.5 * caps.shape[0] / scale if total > 0 else 0.0
    return n_nodes, tails, heads, caps, icap, const, tol


@njit(cache=True)
def _energy_kernel(D, h, e, w, f, lw):
    """(data, smooth, label) of labelling f, summed in site / edge / label order."""
    data = 0.0
    for p in range(f.shape[0]):
        data += D[p, f[p]]
    smooth = 0.0
    for k in range(e.shape[0]):
        a, b = f[e[k, 0]], f[e[k, 1]]
        if a != b:
            smooth += w[k] * min(lw[a], lw[b])
    used = np.zeros(D.shape[1], np.bool_)
    for p in range(f.shape[0]):
        used[f[p]] = True
    label = 0.0
    for lab in range(D.shape[1]):
        if used[lab]:
            label += h[lab]
    return data, smooth, label


def _expansion_move_compiled(D, h, e, w, f, alpha, used=None, maxflow=dinic_source_side, parts=False, lw=None):
    """The compiled α-move: (new labels, cut value, rounding bound[, energy parts of the new labels]);
    ``lw``: per-label Potts factors (None: all 1)."""
    if lw is None:
        lw = np.ones(D.shape[1])
    n_nodes, tails, heads, caps, icap, const, tol = _scaled_move_graph(D, h, e, w, f, alpha, _CAP_BUDGET["numba"], lw)
    # max-flow kernels called from here, not from a compiled caller: numba's cache of a caller
    # does not notice edits of a callee in another module
    side = maxflow(n_nodes + 2, tails, heads, icap, n_nodes, n_nodes + 1)[1]
    new, value = _apply_cut(side, tails, heads, caps, f, alpha)
    if parts:
        return new, const + value, tol, _energy_kernel(D, h, e, w, new, lw)
    return new, const + value, tol
