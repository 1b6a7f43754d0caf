"""EFM's block steps: adapters from a :class:`~fitmatch.algorithms.efm.problem.State` to PEARL
(:func:`fitmatch.pearl`) and to the GAP family (:mod:`fitmatch.assignment`), and the STE refit."""

from __future__ import annotations

import numpy as np

from fitmatch.algorithms.efm.problem import Problem, State, compact
from fitmatch.algorithms.pearl import pearl
from fitmatch.assignment import gap, h_gap, lc_gap, ls_gap
from fitmatch.geometry.graph import delaunay_edges
from fitmatch.geometry.ste_refine import refine_homography_ste


def pearl_step(P: Problem, s: State, smooth: bool, n_proposals: int, seed: int, pearl_kwargs) -> State:
    sites = np.flatnonzero(s.match_left >= 0)
    if len(sites) < max(4, P.model.min_matches):
        return s
    src, dst = P.xy1[sites], P.xy2[s.match_left[sites]]
    nb = None
    lam = P.lam if smooth else 0.0
    if lam > 0:  # the edges of N between two sites, renumbered to site order
        nb = delaunay_edges(src, duplicates="qhull")
    kw = dict(threshold=P.T, label_cost=P.beta, smoothness=lam, n_proposals=n_proposals, seed=seed,
              initial_models=[np.asarray(H) for H in s.models] or None, model=P.model,
              # proposals polished on their inliers within T itself (EFM's T is the matching threshold;
              # PEARL's wider per-class default for F is tuned for its own T on given matches; so are
              # its restarts, EFM alternates its own steps)
              polish_radius=1.0, restarts=0, consensus_runs=1,
              # EFM's own re-estimation budget (PEARL's per-class default is chosen on given matches)
              refit_nfev=50,
              # EFM's energy has one Potts weight for every cut edge
              outlier_smoothness=1.0)
    if nb is not None:
        kw["neighbors"] = nb
    kw.update(pearl_kwargs or {})
    res = pearl(src, dst, **kw)
    lab = np.full(P.n1, -1, np.int64)
    lab[sites] = np.asarray(res.labels, np.int64)
    return compact(State(s.match_left.copy(), lab, [np.asarray(H, float) for H in res.models]))


def triplets(per_model):
    """Per-model ``(left_idx, right_idx, cost)`` lists -> the assignment engine's COO triplets."""
    if not per_model:
        z = np.zeros(0, np.int64)
        return z, z, z, np.zeros(0)
    li = np.concatenate([np.asarray(t[0], np.int64) for t in per_model])
    ri = np.concatenate([np.asarray(t[1], np.int64) for t in per_model])
    mi = np.concatenate([np.full(len(t[0]), h, np.int64) for h, t in enumerate(per_model)])
    c = np.concatenate([np.asarray(t[2], np.float64) for t in per_model])
    return li, ri, mi, c


def from_gap(res, models) -> State:
    ml = np.asarray(res.match_left, np.int64)
    fl = np.asarray(res.match_model, np.int64)
    return compact(State(ml, np.where(ml >= 0, fl, -1), list(models)))


def ls_gap_step(P: Problem, s: State, per_model, models=None, seed=None) -> State:
    """LS-GAP over the label set ``models`` (default ``s.models``), started from the labels in use.

    ``models`` must begin with ``s.models`` (extra proposals are appended after them), so the
    start subset is the current one and LS-GAP can only improve on its GAP solution.
    """
    models = s.models if models is None else models
    init = np.unique(s.label_left[s.label_left >= 0])
    li, ri, mi, c = triplets(per_model)
    res = ls_gap(P.n1, P.n2, li, ri, mi, c, P.T, P.beta, n_models=max(1, len(per_model)), initial=init, seed=seed)
    return from_gap(res, models)


def ste_refit_step(P: Problem, s: State, max_nfev: int = 50) -> State:
    """Every model refitted on its matches by minimising their summed STE (the data term of E1
    for fixed matches and labels) — the criterion PEARL's default refit (``pearl(refit="ste")``)
    also uses, but here on EFM's re-matched pairs instead of PEARL's fixed SBR matches.

    :func:`refine_homography_ste` returns a model only if it lowers the summed STE of its matches,
    so ``Σ min(D, T)`` over them cannot increase; the caller's guard checks the energy anyway.
    """
    models = []
    for h, H in enumerate(s.models):
        idx = np.flatnonzero((s.label_left == h) & (s.match_left >= 0))
        models.append(refine_homography_ste(H, P.xy1[idx], P.xy2[s.match_left[idx]], max_nfev=max_nfev)
                      if len(idx) >= 4 else H)
    return State(s.match_left.copy(), s.label_left.copy(), models)


def lc_gap_step(P: Problem, s: State, per_model) -> State:
    li, ri, mi, c = triplets(per_model)
    res = lc_gap(P.n1, P.n2, li, ri, mi, c, P.T, s.label_left, n_models=max(1, len(per_model)))
    # labels are fixed: a feature whose model finds no partner keeps its label (dummy, cost T)
    return State(np.asarray(res.match_left, np.int64), s.label_left.copy(), s.models)


def h_gap_step(P: Problem, proposals, per_model) -> State:
    li, ri, mi, c = triplets(per_model)
    res = h_gap(P.n1, P.n2, li, ri, mi, c, P.T, P.beta, n_models=len(per_model))
    return from_gap(res, proposals)


def gap_fixed_labels(P: Problem, s: State, per_model) -> State:
    """GAP (β = 0) restricted to the current label set (used after LM refits in ``noinit``)."""
    labels = np.unique(s.label_left[s.label_left >= 0])
    li, ri, mi, c = triplets(per_model)
    res = gap(P.n1, P.n2, li, ri, mi, c, P.T, n_models=len(per_model), models=labels)
    return from_gap(res, s.models)
