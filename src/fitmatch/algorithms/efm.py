"""Energy-based joint fitting & matching, EFM1 / EFM2 (Isack & Boykov 2014, sections 2-3).

Energies, for left features ``F_l`` (image 1), right features ``F_r`` (image 2), a labelling ``f``
of the left features (a model index, or the outlier model φ), models ``θ`` (homographies 1 -> 2)
and a one-to-one matching ``M``, with dummy features and the outlier model of cost ``T``:

    E1 = sum_p ρ_p + T·max(0, |F_r| - |F_l|) + β·#{models used by f}                     (3)
    E2 = E1 + λ·sum_{(p, p') in N} [f_p != f_p']                                         (5)

where ``ρ_p = min(D_{p M(p)}(θ_{f_p}), T)`` when ``p`` is matched and labelled with a model, and
``T`` otherwise (unmatched: matched to a dummy or through φ); ``D`` is eq. (2) with the
appearance penalty Q. ``N = N(M)`` is the Delaunay triangulation of the left features that are in
the matching M (matched through a model or through φ) -- the graph PEARL uses on a fixed
matching, so that energy (9) is E2 for fixed M. (A graph over *all* left features, with φ for
the unmatched ones, makes every match pay λ per unmatched neighbour -- most neighbours on real
images -- and leaves no λ that both keeps true matches and removes split models.) The data and
label terms are exactly the balanced cost "matched D + T·(max(|F_l|, |F_r|) - #matched)" of the
assignment engine plus β per model.

Algorithms (block coordinate descent; every step's energy is recorded in ``energy_trace``):

* ``"efm1"``: initial matching by second-best-ratio SIFT matching, then alternate PEARL for
  ``(f, θ)`` with ``M`` fixed (energy (6)) and LS-GAP for ``(M, f)`` with ``θ`` fixed (energy
  (7)-(8)) until E1 stops decreasing.
* ``"efm2"``: EFM1, then ``efm2_iterations`` rounds (the paper suggests one) of PEARL with the
  Potts term (energy (9)) and LC-GAP for ``M`` with ``f, θ`` fixed (energy (10)), on E2.
* ``"ef"``: the baseline: PEARL (with the Potts term) on the SBR matches only.
* ``"noinit"``: no initial matching: proposals from random minimal samples of all
  appearance-compatible matches, H-GAP to select models and matching, Levenberg-Marquardt
  refits of the models, alternating until E1 stops decreasing.

A block step whose result would raise the energy (PEARL is a randomised local method and its
labelling of the unmatched features is fixed to φ) is rejected and the previous state kept, so
the energy trace never increases; this is asserted.

Examples
--------
>>> import numpy as np
>>> from fitmatch.algorithms.efm import efm, synthetic_pair
>>> f1, f2, H, gt = synthetic_pair(n=120, seed=0)
>>> res = efm(f1, f2, threshold=2.0, label_cost=40.0, seed=0, variant="efm1", n_proposals=50, restarts=1)
>>> len(res.models), len(res.matches) >= 100
(1, True)
>>> e = [s["energy"] for s in res.energy_trace]
>>> all(b <= a + 1e-9 for a, b in zip(e, e[1:]))
True
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from fitmatch.algorithms.efm_candidates import all_model_candidates, pair_costs
from fitmatch.errors import InputError
from fitmatch.features import Features, appearance_ok, match_ratio, nearest_descriptors
from fitmatch.geometry.homography import dlt_homography, is_degenerate_sample
from fitmatch.geometry.ste_refine import refine_homography_ste
from fitmatch.validation import positive_float, positive_int
from fitmatch.results import Result

VARIANTS = ("efm1", "efm2", "ef", "noinit")
DEFAULT_RESTARTS = {"efm1": 3, "efm2": 3}  # restarts=None; other variants: 1
MIN_FEATURES = 8


@dataclass(frozen=True)
class EFMResult(Result):
    """Result of :func:`efm`.

    Attributes
    ----------
    models : list of ndarray (3, 3)
        Homographies image 1 -> image 2 (only models with at least one match).
    matches : ndarray (k, 2) int64
        ``(i, j)``: feature i of ``f1`` matched to feature j of ``f2`` through a model.
    labels : ndarray (k,) int64
        Model of each match (index into ``models``).
    energy : float
        Final energy (E2 for ``efm2`` / ``ef``, E1 otherwise).
    energy_trace : list of dict
        After every step: ``step`` (name), ``energy``, ``data``, ``smooth``, ``label``,
        ``n_matches``, ``n_models``, ``accepted``, ``seconds`` (since the start of the call),
        ``restart`` (the run it belongs to; only the kept run's trace is returned).
    variant : str
    initial_matches : ndarray (m, 2) int64
        The SBR matching the run started from (empty for ``noinit``).
    timings : dict
        Seconds spent in ``initial_matching``, ``pearl`` (its proposals, expansions and
        refits), ``polish`` (EFM1's polished LS-GAP proposals), ``candidates``, ``assignment`` (GAP family), ``refits`` (LM, ``noinit``),
        ``proposals`` (``noinit``), summed over all restarts; ``label_cost`` (a named β rule, once).
    restart_energies : list of float
        Final energy of every restart (``restarts`` entries); ``energy`` is their minimum.
    parameters : dict
        The values used: ``threshold``, ``label_cost`` (β, also when a rule chose it),
        ``label_cost_rule`` (the rule's name or None), ``smoothness`` (λ), ``sbr``,
        ``n_proposals``, ``max_candidates``, ``restarts``, ``seed``.
    """

    models: list
    matches: np.ndarray
    labels: np.ndarray
    energy: float
    energy_trace: list
    variant: str
    initial_matches: np.ndarray
    timings: dict = field(default_factory=dict)
    restart_energies: list = field(default_factory=list)
    parameters: dict = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# state and energy
# --------------------------------------------------------------------------------------------
@dataclass
class _State:
    match_left: np.ndarray   # (n1,) right index or -1
    label_left: np.ndarray   # (n1,) model index or -1 (φ)
    models: list


class _Problem:
    def __init__(self, f1: Features, f2: Features, T, beta, lam, max_candidates):
        self.xy1, self.xy2 = f1.xy, f2.xy
        # float64 once: the candidate costs take dot products of descriptor rows many times
        self.d1 = np.asarray(f1.descriptors, np.float64)
        self.d2 = np.asarray(f2.descriptors, np.float64)
        self.n1, self.n2 = len(f1), len(f2)
        self.T, self.beta, self.lam = T, beta, lam
        self.max_candidates = max_candidates
        self.tree2 = cKDTree(self.xy2)
        self._edge_cache: dict = {}

    def edges(self, s: _State) -> np.ndarray:
        """The neighbour graph N(M): Delaunay edges (m, 2) between the left features of M."""
        matched = np.flatnonzero(s.match_left >= 0)
        key = matched.tobytes()
        if key not in self._edge_cache:
            if len(self._edge_cache) > 8:
                self._edge_cache.clear()
            self._edge_cache[key] = matched[delaunay_edges(self.xy1[matched])] if len(matched) else \
                np.zeros((0, 2), np.int64)
        return self._edge_cache[key]

    def rho(self, s: _State) -> np.ndarray:
        c = np.full(self.n1, self.T)
        sel = np.flatnonzero((s.label_left >= 0) & (s.match_left >= 0))
        for h in np.unique(s.label_left[sel]):
            idx = sel[s.label_left[sel] == h]
            d = pair_costs(s.models[h], self.xy1, self.xy2, self.d1, self.d2, idx, s.match_left[idx])
            c[idx] = np.minimum(d, self.T)
        return c

    def energy(self, s: _State, smooth: bool) -> dict:
        data = float(self.rho(s).sum() + self.T * max(0, self.n2 - self.n1))
        lab = float(self.beta * len(np.unique(s.label_left[s.label_left >= 0])))
        sm = 0.0
        if smooth and self.lam > 0:
            e = self.edges(s)
            sm = float(self.lam * np.count_nonzero(s.label_left[e[:, 0]] != s.label_left[e[:, 1]]))
        return {"energy": data + sm + lab, "data": data, "smooth": sm, "label": lab}

    def candidates(self, models):
        return all_model_candidates(models, self.xy1, self.xy2, self.d1, self.d2, self.T,
                                    max_per_left=self.max_candidates, tree2=self.tree2)


def delaunay_edges(xy: np.ndarray) -> np.ndarray:
    """Unique undirected edges ``(a, b)``, ``a < b``, of the Delaunay triangulation of ``xy``.

    Fewer than 3 points (or all collinear) give the path through the points in x order.

    Examples
    --------
    >>> import numpy as np
    >>> delaunay_edges(np.array([[0., 0.], [1., 0.], [0., 1.]])).tolist()
    [[0, 1], [0, 2], [1, 2]]
    """
    n = len(xy)
    if n < 2:
        return np.zeros((0, 2), np.int64)
    try:
        tri = Delaunay(xy)
        s = tri.simplices
        e = np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]]])
    except Exception:  # collinear / too few points
        o = np.argsort(xy[:, 0], kind="stable")
        e = np.stack([o[:-1], o[1:]], axis=1)
    e = np.sort(e, axis=1).astype(np.int64)
    return np.unique(e, axis=0)


def _compact(s: _State) -> _State:
    """Drop models no feature is labelled with; renumber labels."""
    used = np.unique(s.label_left[s.label_left >= 0])
    remap = np.full(len(s.models) + 1, -1, np.int64)
    remap[used] = np.arange(len(used))
    lab = np.where(s.label_left >= 0, remap[np.maximum(s.label_left, 0)], -1)
    return _State(s.match_left.copy(), lab, [s.models[u] for u in used])


def _clean(s: _State, P: _Problem) -> _State:
    """Unmatched features (and matches no cheaper than T) go to φ in E1 (never raises E1)."""
    rho = P.rho(s)
    lab = s.label_left.copy()
    ml = s.match_left.copy()
    bad = (ml < 0) | (rho >= P.T)
    lab[bad] = -1
    return _compact(_State(ml, lab, s.models))


# --------------------------------------------------------------------------------------------
# adapters to the engines (PEARL: fitmatch.algorithms.pearl; GAP family: fitmatch.assignment)
# --------------------------------------------------------------------------------------------
def _pearl_step(P: _Problem, s: _State, smooth: bool, n_proposals: int, seed: int, pearl_kwargs) -> _State:
    from fitmatch.algorithms.pearl import pearl

    sites = np.flatnonzero(s.match_left >= 0)
    if len(sites) < 4:
        return s
    src, dst = P.xy1[sites], P.xy2[s.match_left[sites]]
    nb = None
    lam = P.lam if smooth else 0.0
    if lam > 0:  # the edges of N between two sites, renumbered to site order
        nb = delaunay_edges(src)
    kw = dict(threshold=P.T, label_cost=P.beta, smoothness=lam, n_proposals=n_proposals, seed=seed,
              initial_models=[np.asarray(H) for H in s.models] or None)
    if nb is not None:
        kw["neighbors"] = nb
    kw.update(pearl_kwargs or {})
    res = pearl(src, dst, **kw)
    lab = np.full(P.n1, -1, np.int64)
    lab[sites] = np.asarray(res.labels, np.int64)
    return _compact(_State(s.match_left.copy(), lab, [np.asarray(H, float) for H in res.models]))


def _triplets(per_model):
    """Per-model ``(left_idx, right_idx, cost)`` lists -> the assignment engine's COO triplets."""
    if not per_model:
        z = np.zeros(0, np.int64)
        return z, z, z, np.zeros(0)
    li = np.concatenate([np.asarray(t[0], np.int64) for t in per_model])
    ri = np.concatenate([np.asarray(t[1], np.int64) for t in per_model])
    mi = np.concatenate([np.full(len(t[0]), h, np.int64) for h, t in enumerate(per_model)])
    c = np.concatenate([np.asarray(t[2], np.float64) for t in per_model])
    return li, ri, mi, c


def _from_gap(res, models) -> _State:
    ml = np.asarray(res.match_left, np.int64)
    fl = np.asarray(res.match_model, np.int64)
    return _compact(_State(ml, np.where(ml >= 0, fl, -1), list(models)))


def _ls_gap_step(P: _Problem, s: _State, per_model, models=None, seed=None) -> _State:
    """LS-GAP over the label set ``models`` (default ``s.models``), started from the labels in use.

    ``models`` must begin with ``s.models`` (extra proposals are appended after them), so the
    start subset is the current one and LS-GAP can only improve on its GAP solution.
    """
    from fitmatch.assignment import ls_gap

    models = s.models if models is None else models
    init = np.unique(s.label_left[s.label_left >= 0])
    li, ri, mi, c = _triplets(per_model)
    res = ls_gap(P.n1, P.n2, li, ri, mi, c, P.T, P.beta, n_models=max(1, len(per_model)), initial=init, seed=seed)
    return _from_gap(res, models)


def polish_schedule(T: float, radius: float, start_radius: float | None = None) -> list:
    """The outlier-cost radii (px) of the polish stage's graduated re-fitting, loosest first.

    Without ``start_radius`` (or when it is not above ``radius``): ``[radius, T]`` (``[T]`` if
    ``radius <= T``), the single loose stage. Otherwise the radii halve from ``start_radius``
    while they stay above ``radius``, then ``radius`` and ``T``: a proposal a few pixels off a
    plane over most of its extent is first pulled onto the plane with a wide radius, then
    tightened step by step (graduated, like a continuation in the threshold).

    Examples
    --------
    >>> polish_schedule(1.0, 2.0)
    [2.0, 1.0]
    >>> polish_schedule(1.0, 2.0, start_radius=8.0)
    [8.0, 4.0, 2.0, 1.0]
    >>> polish_schedule(2.0, 4.0, start_radius=8.0), polish_schedule(3.0, 6.0, start_radius=8.0)
    ([8.0, 4.0, 2.0], [8.0, 6.0, 3.0])
    >>> polish_schedule(5.0, 10.0, start_radius=8.0)
    [10.0, 5.0]
    """
    radii = []
    if start_radius is not None and start_radius > radius:
        r = float(start_radius)
        while r > radius * (1 + 1e-9):
            radii.append(r)
            r /= 2.0
    if radius > T:
        radii.append(float(radius))
    radii.append(float(T))
    return radii


def polished_proposals(P: "_Problem", src: np.ndarray, dst: np.ndarray, n_samples: int, n_keep: int,
                       radius: float, rng: np.random.Generator, n_score: int = 30, loose_iterations: int = 10,
                       refine_iterations: int = 10, max_nfev: int = 20, *, start_radius: float | None = None,
                       exclusive: bool = False, sample_threshold: float | None = None) -> list:
    """Proposals for LS-GAP's label set, polished on all features (the "seed" stage of EFM1).

    1. ``n_samples`` random minimal samples of the SBR matches ``src -> dst`` (local sampling on
       their Delaunay graph, as PEARL), each polished by 2 rounds of inlier DLT at ``T``;
    2. the ``n_score`` proposals with most SBR matches within ``radius`` (STE, px) are scored by
       the number of *all* left features with a candidate ``D < radius`` (appearance gate
       included); the ``n_keep`` best (distinct, in score order) are kept;
    3. each is polished by the section-4 alternation of re-matching (one-model balanced assignment
       over all features with dummies) and re-fitting (LM on the symmetric transfer error),
       :func:`single_model_refine`, with the outlier costs of :func:`polish_schedule`: by
       default first ``radius`` (at most ``loose_iterations`` rounds), then ``T`` (at most
       ``refine_iterations``); with ``start_radius`` the loose stage is graduated
       (``start_radius``, halved while above ``radius``, then ``radius``; each at most
       ``loose_iterations`` rounds). Each LM refit is bounded by ``max_nfev`` (the outer
       alternation continues the descent).
       A ranked proposal that maps the SBR left points to within ``radius`` (median) of a model
       already polished is skipped (it would polish to the same plane), so the stage polishes
       at most ``n_keep`` distinct planes and usually far fewer proposals than ``n_score``.

    With ``exclusive`` the ranking is sequential (a RANSAC cascade): after each polished model,
    the SBR matches within ``radius`` (STE) of it and the left features with a candidate within
    ``radius`` of it no longer count in the two supports of step 2, and the remaining proposals
    are ranked again, so the next polished proposal is on a plane the kept ones do not explain.
    Polishing itself still uses all features.

    The result only enlarges the label set searched by LS-GAP; the energy is always evaluated
    at the user's ``T`` and ``β``, so this stage cannot raise E1.

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.algorithms.efm import _Problem, polished_proposals, synthetic_pair
    >>> from fitmatch.features import match_ratio
    >>> from fitmatch.geometry.homography import transfer_error
    >>> f1, f2, H, gt = synthetic_pair(n=150, seed=4, noise=0.2)
    >>> P = _Problem(f1, f2, 1.0, 20.0, 0.0, 0)     # T = 1 px, β = 20
    >>> m = match_ratio(f1, f2, 0.8)
    >>> out = polished_proposals(P, f1.xy[m[:, 0]], f2.xy[m[:, 1]], 60, 2, 2.0, np.random.default_rng(0),
    ...                          start_radius=8.0, exclusive=True)
    >>> len(out) >= 1, bool(np.median(transfer_error(out[0], f1.xy[gt[:, 0]], f2.xy[gt[:, 1]])) < 0.3)
    (True, True)
    """
    from fitmatch.algorithms.efm_candidates import model_candidates
    from fitmatch.geometry.homography import symmetric_transfer_error
    from fitmatch.problems.multi_homography import inlier_dlt_refine, sample_homographies, \
        transfer_cost_matrix

    if n_keep <= 0 or len(src) < 4:
        return []
    props = sample_homographies(src, dst, n_samples, rng, edges=delaunay_edges(src))
    if not props:
        return []
    props = inlier_dlt_refine(props, src, dst, P.T if sample_threshold is None else sample_threshold, iterations=2)
    D = transfer_cost_matrix(props, src, dst, cap=10.0 * radius)
    sbr_in = D < radius                      # (m SBR matches, k proposals)
    radii = polish_schedule(P.T, radius, start_radius)
    explained_sbr = np.zeros(len(src), bool)
    explained = np.zeros(P.n1, bool)
    left_of: dict = {}                       # proposal -> left features with a candidate D < radius
    tried: set = set()
    out: list = []

    def ranking():
        sbr_support = (sbr_in & ~explained_sbr[:, None]).sum(axis=0) if exclusive else sbr_in.sum(axis=0)
        order = [h for h in np.argsort(-sbr_support, kind="stable") if h not in tried][:n_score]
        full = []
        for h in order:
            if h not in left_of:
                li, _, _ = model_candidates(props[h], P.xy1, P.xy2, P.d1, P.d2, radius, tree2=P.tree2,
                                            max_per_left=P.max_candidates)
                left_of[h] = np.unique(li)
            full.append(np.count_nonzero(~explained[left_of[h]]) if exclusive else len(left_of[h]))
        return [order[i] for i in np.argsort(-np.asarray(full), kind="stable")]

    ranked = ranking()
    while len(out) < n_keep and ranked:
        h = ranked.pop(0)
        tried.add(h)
        H = props[h]
        # a proposal that maps the SBR left points to within `radius` of an already polished
        # model (median) would polish to the same plane: skip it instead of polishing it again
        if out and min(_median_map_distance(H, G, src) for G in out) < radius:
            continue
        H = polish_model(P, H, radii, loose_iterations=loose_iterations, refine_iterations=refine_iterations,
                         max_nfev=max_nfev)
        if any(np.allclose(H, G, rtol=1e-6, atol=1e-6) for G in out):
            continue
        out.append(H)
        if exclusive and len(out) < n_keep:
            li, _, _ = model_candidates(H, P.xy1, P.xy2, P.d1, P.d2, radius, tree2=P.tree2,
                                        max_per_left=P.max_candidates)
            explained[li] = True
            with np.errstate(all="ignore"):
                explained_sbr |= symmetric_transfer_error(H, src, dst) < radius
            ranked = ranking()
    return out


def polish_model(P: "_Problem", H: np.ndarray, radii, *, loose_iterations: int = 10, refine_iterations: int = 10,
                 max_nfev: int = 20) -> np.ndarray:
    """One proposal polished on all features: :func:`single_model_refine` at each outlier cost of
    ``radii`` (loosest first; at most ``loose_iterations`` rounds each, ``refine_iterations`` at
    the last), normalised to ``H[2, 2] = 1``. Deterministic."""
    from fitmatch.algorithms.efm_candidates import single_model_refine

    for r in radii:
        H = single_model_refine(H, P.xy1, P.xy2, P.d1, P.d2, r, tree2=P.tree2, max_nfev=max_nfev,
                                max_iterations=refine_iterations if r == radii[-1] else loose_iterations)[1]
    return np.asarray(H, float) / H[2, 2]


def _overlap_points(P: "_Problem", G: np.ndarray) -> np.ndarray:
    """The left features that ``G`` maps into the bounding box of the right features (all of them
    if fewer than 4 do): where two models of image 1 -> image 2 can be compared."""
    from fitmatch.geometry.homography import apply_homography

    with np.errstate(all="ignore"):
        q = apply_homography(G, P.xy1)
    lo, hi = P.xy2.min(axis=0), P.xy2.max(axis=0)
    inside = np.all((q >= lo) & (q <= hi), axis=1)
    return P.xy1[inside] if np.count_nonzero(inside) >= 4 else P.xy1


def _check_proposals(proposals) -> list:
    """The user's initial homographies as a list of finite 3x3 arrays (InputError otherwise)."""
    if proposals is None:
        return []
    if hasattr(proposals, "models") and not isinstance(proposals, np.ndarray):  # a ViewProposals
        proposals = proposals.models
    arr = [np.asarray(H, dtype=float) for H in (proposals if not isinstance(proposals, np.ndarray) or
                                                 proposals.ndim == 3 else [proposals])]
    out = []
    for k, H in enumerate(arr):
        if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12 or \
                abs(np.linalg.det(H / H[2, 2])) < 1e-12:
            raise InputError(f"proposals[{k}] must be a finite, invertible 3x3 homography with H[2, 2] != 0, "
                             f"got shape {H.shape}")
        out.append(H / H[2, 2])
    return out


def _ste_refit_step(P: "_Problem", s: _State, max_nfev: int = 50) -> _State:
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
    return _State(s.match_left.copy(), s.label_left.copy(), models)


def _median_map_distance(H: np.ndarray, G: np.ndarray, pts: np.ndarray) -> float:
    """Median over ``pts`` of ``||H p - G p||`` (px; ``inf`` where a point maps to infinity)."""
    from fitmatch.geometry.homography import apply_homography

    with np.errstate(all="ignore"):
        d = np.linalg.norm(apply_homography(H, pts) - apply_homography(G, pts), axis=1)
    d[~np.isfinite(d)] = np.inf
    return float(np.median(d))


def _lc_gap_step(P: _Problem, s: _State, per_model) -> _State:
    from fitmatch.assignment import lc_gap

    li, ri, mi, c = _triplets(per_model)
    res = lc_gap(P.n1, P.n2, li, ri, mi, c, P.T, s.label_left, n_models=max(1, len(per_model)))
    # labels are fixed: a feature whose model finds no partner keeps its label (dummy, cost T)
    return _State(np.asarray(res.match_left, np.int64), s.label_left.copy(), s.models)


def _h_gap_step(P: _Problem, proposals, per_model) -> _State:
    from fitmatch.assignment import h_gap

    li, ri, mi, c = _triplets(per_model)
    res = h_gap(P.n1, P.n2, li, ri, mi, c, P.T, P.beta, n_models=len(per_model))
    return _from_gap(res, proposals)


def _gap_fixed_labels(P: _Problem, s: _State, per_model) -> _State:
    """GAP (β = 0) restricted to the current label set (used after LM refits in ``noinit``)."""
    from fitmatch.assignment import gap

    labels = np.unique(s.label_left[s.label_left >= 0])
    li, ri, mi, c = _triplets(per_model)
    res = gap(P.n1, P.n2, li, ri, mi, c, P.T, n_models=len(per_model), models=labels)
    return _from_gap(res, s.models)


# --------------------------------------------------------------------------------------------
# proposals for the variant without an initial matching
# --------------------------------------------------------------------------------------------
def random_match_proposals(f1: Features, f2: Features, n_proposals: int, seed: int = 0, k_appearance: int = 3,
                           neighbourhood: int = 12) -> list:
    """Homographies from random minimal samples of all possible matches (no SIFT pre-matching).

    "All possible matches" are bounded by a documented candidate limit: each left feature may
    pair with its ``k_appearance`` nearest right descriptors that pass the Q gate (not the
    ratio test). A sample takes a random left feature, 3 more among its ``neighbourhood``
    nearest left features, and a random allowed partner for each; degenerate samples are
    skipped.

    Examples
    --------
    >>> from fitmatch.algorithms.efm import synthetic_pair
    >>> f1, f2, H, _ = synthetic_pair(n=60, seed=1)
    >>> len(random_match_proposals(f1, f2, 20, seed=0)) > 0
    True
    """
    rng = np.random.default_rng(seed)
    d1, d2 = f1.descriptors.astype(np.float32), f2.descriptors.astype(np.float32)
    k = min(k_appearance, len(f2))
    nn, _ = nearest_descriptors(d1, d2, k)     # exact, blocked matrix products
    ok = np.stack([appearance_ok(d1, d2[nn[:, j]]) for j in range(k)], axis=1)
    usable = np.flatnonzero(ok.any(axis=1))
    if len(usable) < 4:
        return []
    tree1 = cKDTree(f1.xy[usable])
    kk = min(neighbourhood, len(usable))
    props = []
    tries = 0
    while len(props) < n_proposals and tries < 20 * n_proposals:
        tries += 1
        a = rng.integers(len(usable))
        _, nb = tree1.query(f1.xy[usable[a]], k=kk)
        nb = np.atleast_1d(nb)
        pick = np.r_[a, rng.choice(nb[nb != a], size=3, replace=False)] if len(nb) > 3 else None
        if pick is None:
            break
        ps = usable[pick]
        qs = np.array([nn[p][rng.choice(np.flatnonzero(ok[p]))] for p in ps])
        src, dst = f1.xy[ps], f2.xy[qs]
        if is_degenerate_sample(src, 1e-3) or is_degenerate_sample(dst, 1e-3):
            continue
        try:
            props.append(dlt_homography(src, dst))
        except InputError:
            continue
    return props


# --------------------------------------------------------------------------------------------
# the public entry point
# --------------------------------------------------------------------------------------------
def _check_features(f, name):
    if not isinstance(f, Features):
        raise InputError(f"{name} must be fitmatch.Features (from fitmatch.detect), got {type(f).__name__}")
    if len(f) < MIN_FEATURES:
        raise InputError(f"{name} has {len(f)} features; at least {MIN_FEATURES} are needed")
    if f.xy.ndim != 2 or f.xy.shape[1] != 2 or len(f.descriptors) != len(f.xy):
        raise InputError(f"{name}: xy must be (n, 2) with one descriptor per point, got {f.xy.shape} "
                         f"and {f.descriptors.shape}")
    if not np.all(np.isfinite(f.xy)) or not np.all(np.isfinite(f.descriptors)):
        raise InputError(f"{name} contains non-finite positions or descriptors")


def efm(f1: Features, f2: Features, threshold: float = 2.0, label_cost: float | str | None = None, smoothness: float | None = None,
        seed: int = 0, variant: str = "efm2", *, sbr: float = 0.8, n_proposals: int = 300,
        max_iterations: int = 10, efm2_iterations: int = 1, tol: float = 1e-6, max_candidates: int = 0,
        polish_proposals: int = 3, polish_radius: float = 2.0, polish_samples: int = 300,
        polish_start: float | None = 8.0, polish_exclusive: bool = False, polish_continuation: bool = True,
        ste_refit: bool = False, restarts: int | None = None, proposals=None, pearl_kwargs: dict | None = None,
        progress=None) -> EFMResult:
    """Joint fitting & matching of homographies between two sets of features.

    Parameters
    ----------
    f1, f2 : Features
        Features of image 1 (left) and image 2 (right), e.g. :func:`fitmatch.detect`. Bound the
        work on large images at detection: ``fitmatch.detect(img, max_features=8000)`` keeps the
        strongest 8000 (see docs/efm.md for the measured effect).
    threshold : float, default 2.0
        ``T`` in pixels: the outlier / dummy cost and so the largest accepted symmetric transfer
        error ``||Hp - q|| + ||H^-1 q - p||``.
    label_cost : float or str, optional
        ``β``, the cost of each model used (in the units of D, pixels). A model is kept only if its
        data saving (Σ (T − D) over its matches) exceeds β. Default (``None``): the
        scene-dependent rule ``"support"`` of :func:`fitmatch.algorithms.label_cost.label_cost_rule`,
        ``β = max(10·T, 0.3·S_max)`` where ``S_max`` is the exact one-model saving of the strongest
        of 3 polished SBR proposals, computed once from this call's SBR matching and ``seed``
        (``res.timings["label_cost"]``, 0.5–4 s on the shipped pairs): a further model must save at
        least 30 % of what the strongest one does, so one large plane is not split (Graffiti 1→2:
        β = 310), a weak scene gets a small β (CMP BruggeSquare: 33), and the floor keeps wrong
        models out when nothing is found. Measured better than the earlier default
        ``T · min(|F_l|, |F_r|) / 50`` (``"n/50"``, 109 on Graffiti at T = 2) or within 0.001 of it
        in TPR and GQ on every shipped pair tested (docs/efm.md, "A scene-dependent β"). Other
        strings: ``"n/50"``, ``"support<F>"`` (fraction F, e.g. ``"support0.45"``). A number is
        used as β as given; lower values let E1 split one plane into several near-identical
        models (measured in docs/efm.md); lower it for scenes with small planes.
    smoothness : float, optional
        ``λ`` (default ``T / 4``, 0.5 at T = 2), the Potts weight on the Delaunay graph N(M) of the matched left features (E2;
        ``efm2``, ``ef``).
    seed : int, default 0
        Seeds every random choice; equal seeds give equal results.
    variant : {"efm2", "efm1", "ef", "noinit"}, default "efm2"
    sbr : float, default 0.8
        Second-best-ratio threshold of the initial SIFT matching (``efm1``, ``efm2``, ``ef``).
    n_proposals : int, default 300
        Random proposals per PEARL run (and for ``noinit``).
    max_iterations : int, default 10
        Outer iterations of EFM1 (and of ``noinit``).
    efm2_iterations : int, default 1
        Outer iterations of EFM2 after EFM1 (the paper suggests one).
    tol : float, default 1e-6
        Relative decrease below which an outer loop stops.
    max_candidates : int, default 0
        At most this many candidate right features per left feature and model (0: all pairs
        with ``D < T``). A candidate limit for very large images.
    polish_proposals : int, default 3
        On by default (measured in docs/efm.md: it lets EFM find the Graffiti 1→4 plane, whose
        SBR inliers cannot pay β, and costs ≈ 1–3 s per run with the analytic-Jacobian refit).
        EFM1's first LS-GAP searches the label set of the models PEARL kept *plus* this many
        proposals polished on all features (:func:`polished_proposals`): sampled from the SBR
        matches (``polish_samples`` of them; inlier DLT at ``polish_radius · T`` with
        ``polish_continuation``), ranked by their support among all features within
        ``polish_radius · T`` (as a cascade with ``polish_exclusive``), and re-fitted by
        alternating one-model assignment over all features and STE refits, at the outlier costs
        of :func:`polish_schedule` (``polish_start``, halved down to ``polish_radius · T``, then
        ``T``). This lets a plane whose
        SBR support is too small to pay β in PEARL (wide viewpoint) enter through an LS-GAP add
        move. LS-GAP accepts a proposal only if it lowers E1 (at the user's ``T`` and ``β``).
        0 disables the stage (LS-GAP over PEARL's models only, the behaviour before this
        parameter existed).
    polish_radius : float, default 2.0
        The looser radius of that stage, as a multiple of ``T`` (>= 1).
    polish_samples : int, default 300
        Minimal samples of the SBR matches drawn for that stage.
    polish_start : float or None, default 8.0
        Pixels. When above ``polish_radius · T`` (T < 4 px with the defaults), the loose
        re-fitting of that stage is graduated: outlier costs ``polish_start``, halved while above
        ``polish_radius · T``, then ``polish_radius · T`` and ``T`` (:func:`polish_schedule`;
        T = 1: 8, 4, 2, 1 px; T = 2: 8, 4, 2). A proposal a few pixels off a plane over most
        of its extent is pulled onto the plane by the wide radius before the radius tightens.
        None: one loose stage at ``polish_radius · T`` (the behaviour before this parameter).
    polish_exclusive : bool, default False
        Rank that stage's proposals as a cascade: after each polished model, the SBR matches and
        left features it explains (within ``polish_radius · T``) no longer count in the ranking
        of the next one (:func:`polished_proposals`), so the next polished proposal is on a plane
        the kept ones do not explain (without it, the few ranked proposals are often all on the
        plane with most SBR matches). Off by default: on Merton at T = 2 it adds a third plane
        (the roof) whose runs end at higher E2 in 5 of 10 seeds (mean +11.7, measured on branch
        mertont1; docs/efm.md); it
        helps when a plane has very few SBR matches (tests/test_efm_polish.py).
    polish_continuation : bool, default True
        Threshold continuation of that stage's proposals: the inlier DLT of its minimal samples
        is fitted at ``polish_radius · T`` instead of ``T``. At small T the inliers of a sample
        within T are a local patch, and a DLT on them extrapolates several pixels off the plane
        (measured on Merton at T = 1: no proposal within 2 px of the second facade).
    The three were measured together on Merton College I and Oxford Graffiti (docs/efm.md,
    "Polish stage at small T"); the energy at the user's ``T`` and ``β`` stays the only judge,
    since they only change which proposals LS-GAP may add.
    ste_refit : bool, default False
        After every LS-GAP (EFM1) and LC-GAP (EFM2) step, refit each model on its matches by
        minimising their summed symmetric transfer error
        (:func:`fitmatch.geometry.ste_refine.refine_homography_ste`, analytic-Jacobian LM): the
        exact data term of E1 / E2 for fixed matches and labels (PEARL's refit minimises squared
        errors). Accepted only if the energy does not increase, like every step. Off by default:
        measured on Graffiti 1→4 (6 seeds) it lowered the final energy by ≤ 0.1 and changed no
        run's TPR by more than 0.005, for +0.5 s per run (docs/efm.md).
    restarts : int, optional
        Independent runs of the whole method from the same initial SBR matching (computed once),
        each with its own random stream (restart 0 uses ``seed`` as a single run does, restart
        ``r`` the spawned ``SeedSequence(seed, spawn_key=(r,))``); the run with the lowest final
        energy (E2 for ``efm2`` / ``ef``, E1 otherwise; the first of equal ones) is returned, with
        its own energy trace. All final energies are in ``restart_energies``. Default: 3 for
        ``efm1`` / ``efm2`` (measured on Graffiti 1→2, 1→3, 1→4 over 50 seeds: lower final
        energy at every pair, no split-wall local minimum at 1→2, TPR at 1→4 0.947 → 0.959, for
        2.1–2.7× the time, 6–12 s per run; docs/efm.md), 1 for ``ef`` (the paper's EF baseline is
        one PEARL run) and ``noinit`` (not measured). The time grows about linearly with it.
    proposals : list of ndarray (3, 3) or ViewProposals, optional
        Extra initial homographies (image 1 -> image 2) from another source, e.g.
        :func:`fitmatch.view_proposals` (affine view simulation, which reaches planes at wide
        viewpoints that the SBR matching misses: Graffiti 1→5 / 1→6, docs/efm.md "Wide
        viewpoints"). Each is polished once on all features like the polish stage's proposals
        (same schedule; ``res.timings["polish"]``; one that then maps the left features to within
        ``polish_radius · T`` (median over those the earlier one maps into image 2) of an earlier
        one is dropped as the same plane). They are searched in one extra run after the
        ``restarts`` runs (random stream of restart number ``restarts``), where they are added to
        the label set of EFM1's first LS-GAP (to the H-GAP proposals for ``noinit``); the other
        runs, and β, are exactly those of a call without proposals, so the returned energy is
        never higher than without them (``res.restart_energies`` has one more entry, the last).
        An extra run rather than extra labels in every run: measured on Graffiti 1→3, the view
        proposal entering every run's LS-GAP led all 10 seeds to a higher final energy
        (6849.9 against 6848.3). The matched features and the energy are unchanged. Not accepted
        with ``ef`` (PEARL on the SBR matching, by definition).
    pearl_kwargs : dict, optional
        Extra keyword arguments for :func:`fitmatch.pearl`.
    progress : callable, optional
        Called as ``progress(step_dict)`` after every step.

    Returns
    -------
    EFMResult

    Raises
    ------
    InputError
        Non-Features input, fewer than 8 features in an image, descriptor sizes that differ,
        ``threshold <= 0``, an unknown variant, too few initial matches for PEARL, or
        ``proposals`` that are not finite invertible 3x3 matrices (or given with ``ef``).
    """
    _check_features(f1, "f1")
    _check_features(f2, "f2")
    if f1.descriptors.shape[1] != f2.descriptors.shape[1]:
        raise InputError(f"descriptor sizes differ: f1 has {f1.descriptors.shape[1]}, f2 has "
                         f"{f2.descriptors.shape[1]}")
    T = positive_float(threshold, "threshold")
    rule = label_cost if isinstance(label_cost, str) else ("support" if label_cost is None else None)
    if rule is not None:  # a named, scene-dependent rule (fitmatch.algorithms.label_cost): set below
        from fitmatch.algorithms.label_cost import label_cost_rule, parse_rule

        parse_rule(rule)  # InputError for an unknown name, before any work
        beta = 0.0
    else:
        beta = positive_float(label_cost, "label_cost", allow_zero=True)
    lam = 0.25 * T if smoothness is None else positive_float(smoothness, "smoothness", allow_zero=True)
    if variant not in VARIANTS:
        raise InputError(f"variant must be one of {VARIANTS}, got {variant!r}")
    if not (isinstance(sbr, float | int) and 0 < sbr <= 1):
        raise InputError(f"sbr must be in (0, 1], got {sbr!r}")
    n_proposals = positive_int(n_proposals, "n_proposals")
    max_iterations = positive_int(max_iterations, "max_iterations")
    efm2_iterations = positive_int(efm2_iterations, "efm2_iterations", minimum=0)
    max_candidates = positive_int(max_candidates, "max_candidates", minimum=0)
    polish_proposals = positive_int(polish_proposals, "polish_proposals", minimum=0)
    polish_samples = positive_int(polish_samples, "polish_samples")
    polish_radius = positive_float(polish_radius, "polish_radius")
    if polish_radius < 1:
        raise InputError(f"polish_radius must be >= 1 (a multiple of threshold), got {polish_radius!r}")
    polish_start = None if polish_start is None else positive_float(polish_start, "polish_start")
    polish_exclusive, polish_continuation = bool(polish_exclusive), bool(polish_continuation)
    restarts = DEFAULT_RESTARTS.get(variant, 1) if restarts is None else positive_int(restarts, "restarts")
    seed = int(seed)
    given = _check_proposals(proposals)
    if given and variant == "ef":
        raise InputError("proposals are not used by variant 'ef' (PEARL on the SBR matching); use efm1, efm2 "
                         "or noinit")

    P = _Problem(f1, f2, T, beta, lam, max_candidates)
    timings = {"initial_matching": 0.0, "pearl": 0.0, "polish": 0.0, "candidates": 0.0, "assignment": 0.0,
               "refits": 0.0, "proposals": 0.0, "label_cost": 0.0}

    @contextlib.contextmanager
    def timed(key):
        start = time.perf_counter()
        try:
            yield
        finally:
            timings[key] += time.perf_counter() - start

    def run(restart, extra=()):
        trace: list[dict] = []

        def record(step, s, smooth, accepted=True):
            e = P.energy(s, smooth)
            e.update(step=step, accepted=accepted, n_models=len(s.models), restart=restart,
                     n_matches=int(np.count_nonzero((s.label_left >= 0) & (s.match_left >= 0) & (P.rho(s) < T))),
                     seconds=time.perf_counter() - t0)
            trace.append(e)
            if progress is not None:
                progress(e)
            return e["energy"]

        def try_step(step, cur, new, cur_e, smooth):
            new_e = P.energy(new, smooth)["energy"]
            if new_e <= cur_e + 1e-9 * max(1.0, abs(cur_e)):
                return new, record(step, new, smooth, True)
            record(step + " (rejected)", cur, smooth, False)
            return cur, cur_e

        def rematch(step, cur, cur_e, smooth, models, solve):
            """Candidates of ``models``, then ``solve(per_model)`` (a GAP-family step), kept if E does not rise."""
            with timed("candidates"):
                per_model = P.candidates(models)
            with timed("assignment"):
                new = solve(per_model)
            return try_step(step, cur, new, cur_e, smooth)

        empty = _State(np.full(P.n1, -1, np.int64), np.full(P.n1, -1, np.int64), [])
        # restart 0 draws from SeedSequence(seed) (so restarts=1 is the single run of before), restart
        # r >= 1 from its spawned child SeedSequence(seed, spawn_key=(r,)): reproducible from seed
        rng_seed = np.random.SeedSequence(seed) if restart == 0 else np.random.SeedSequence(seed, spawn_key=(restart,))
        seeds = iter(int(x) for x in rng_seed.generate_state(4 * (max_iterations + efm2_iterations + 2)))

        if variant in ("efm1", "efm2", "ef"):
            ml = np.full(P.n1, -1, np.int64)
            ml[init[:, 0]] = init[:, 1]
            cur = _State(ml, np.full(P.n1, -1, np.int64), [])
            smooth = variant == "ef"
            cur_e = record("initial matching", cur, smooth)
            with timed("pearl"):
                new = _pearl_step(P, cur, smooth, n_proposals, next(seeds), pearl_kwargs)
                if not smooth:
                    new = _clean(new, P)
            if smooth:  # EF is PEARL's result on the fixed matching, by definition
                cur = new
                cur_e = record("pearl", cur, smooth)
            else:
                cur, cur_e = try_step("pearl", cur, new, cur_e, smooth)
            if variant in ("efm1", "efm2"):
                polish_seed = next(seeds)
                for it in range(max_iterations):
                    start_e = cur_e
                    label_set = list(cur.models)
                    if it == 0:
                        label_set += list(extra)
                    if it == 0 and polish_proposals:
                        with timed("polish"):
                            label_set += polished_proposals(P, P.xy1[init[:, 0]], P.xy2[init[:, 1]], polish_samples,
                                                            polish_proposals, polish_radius * T,
                                                            np.random.default_rng(polish_seed),
                                                            start_radius=polish_start,
                                                            exclusive=polish_exclusive,
                                                            sample_threshold=polish_radius * T if polish_continuation else None)
                    cur, cur_e = rematch("ls-gap", cur, cur_e, False, label_set,
                                         lambda pm: _ls_gap_step(P, cur, pm, label_set))
                    if ste_refit and cur.models:
                        with timed("refits"):
                            new = _clean(_ste_refit_step(P, cur), P)
                        cur, cur_e = try_step("ste refit", cur, new, cur_e, False)
                    with timed("pearl"):
                        new = _clean(_pearl_step(P, cur, False, n_proposals, next(seeds), pearl_kwargs), P)
                    cur, cur_e = try_step("pearl", cur, new, cur_e, False)
                    if start_e - cur_e <= tol * max(1.0, abs(start_e)):
                        break
            if variant == "efm2":
                cur_e = record("E2 of EFM1 result", cur, True)
                for it in range(efm2_iterations):
                    start_e = cur_e
                    with timed("pearl"):
                        new = _pearl_step(P, cur, True, n_proposals, next(seeds), pearl_kwargs)
                    cur, cur_e = try_step("pearl+potts", cur, new, cur_e, True)
                    cur, cur_e = rematch("lc-gap", cur, cur_e, True, cur.models, lambda pm: _lc_gap_step(P, cur, pm))
                    if ste_refit and cur.models:
                        with timed("refits"):
                            new = _ste_refit_step(P, cur)
                        cur, cur_e = try_step("ste refit", cur, new, cur_e, True)
                    if start_e - cur_e <= tol * max(1.0, abs(start_e)):
                        break
        else:  # noinit
            with timed("proposals"):
                props = random_match_proposals(f1, f2, n_proposals, seed=next(seeds)) + list(extra)
            cur = empty
            cur_e = record("empty", cur, False)
            if not props:
                raise InputError("no non-degenerate proposal could be sampled from the possible matches")
            cur, cur_e = rematch("h-gap", cur, cur_e, False, props, lambda pm: _h_gap_step(P, props, pm))
            for it in range(max_iterations):
                start_e = cur_e
                with timed("refits"):
                    new = _ste_refit_step(P, cur, max_nfev=200)
                cur, cur_e = try_step("lm refit", cur, new, cur_e, False)
                cur, cur_e = rematch("gap", cur, cur_e, False, cur.models, lambda pm: _gap_fixed_labels(P, cur, pm))
                if start_e - cur_e <= tol * max(1.0, abs(start_e)):
                    break

        # the E1 -> E2 switch adds the (non-negative) smoothness term once; within each energy the
        # trace must never increase
        if variant != "ef":
            _assert_monotone(trace)
        return trace, cur

    t0 = time.perf_counter()
    init = np.zeros((0, 2), np.int64)
    if variant in ("efm1", "efm2", "ef"):
        with timed("initial_matching"):
            init = match_ratio(f1, f2, sbr)
            # a pair with Q = inf can only go to the outlier model: not part of M
            init = init[appearance_ok(f1.descriptors[init[:, 0]], f2.descriptors[init[:, 1]])]
        if len(init) < 4:
            raise InputError(f"the SBR matching (sbr={sbr}) found {len(init)} matches; at least 4 are needed "
                             "(raise sbr, or use variant='noinit')")
    given_polished: list = []
    if given:  # polished once (deterministic), shared by every restart
        with timed("polish"):
            radii = polish_schedule(T, polish_radius * T, polish_start)
            for H in given:  # a proposal polished to within polish_radius·T of a kept one is the same plane
                H = polish_model(P, H, radii)
                if not any(_median_map_distance(H, G, _overlap_points(P, G)) < polish_radius * T
                           for G in given_polished):
                    given_polished.append(H)
    if rule is not None:  # from the SBR matching just computed (efm1 / efm2 / ef), once for all restarts
        with timed("label_cost"):
            P.beta = label_cost_rule(rule, f1, f2, T, seed=seed, matches=init if len(init) else None)
    # independent restarts from the same initial matching; the lowest final energy is kept (the
    # first of equal ones)
    trace, final, restart_energies = None, None, []
    # the user's proposals get a run of their own (the restart after the last), so the other runs
    # and hence the best of them are those of a call without proposals: the returned energy is
    # never higher than without them
    for r, extra in [(r, ()) for r in range(restarts)] + ([(restarts, given_polished)] if given_polished else []):
        tr, st = run(r, extra)
        restart_energies.append(float(tr[-1]["energy"]))
        if trace is None or restart_energies[-1] < trace[-1]["energy"]:
            trace, final = tr, st
    rho = P.rho(final)
    good = np.flatnonzero((final.label_left >= 0) & (final.match_left >= 0) & (rho < T))
    final_lab = final.label_left[good]
    used = np.unique(final_lab)
    remap = {int(u): i for i, u in enumerate(used)}
    matches = np.stack([good, final.match_left[good]], axis=1).astype(np.int64) if len(good) else \
        np.zeros((0, 2), np.int64)
    labels = np.array([remap[int(x)] for x in final_lab], np.int64)
    return EFMResult(models=[final.models[int(u)] for u in used], matches=matches, labels=labels,
                     energy=float(trace[-1]["energy"]), energy_trace=trace, variant=variant,
                     initial_matches=init, timings=timings, restart_energies=restart_energies,
                     parameters={"threshold": T, "label_cost": float(P.beta), "label_cost_rule": rule,
                                 "smoothness": lam, "sbr": sbr, "n_proposals": n_proposals,
                                 "max_candidates": max_candidates, "restarts": restarts, "seed": seed})


def _assert_monotone(trace):
    seg = []
    for s in trace:
        if s["step"] == "E2 of EFM1 result":
            seg = []
        seg.append(s["energy"])
        if len(seg) > 1:
            assert seg[-1] <= seg[-2] + 1e-9 * max(1.0, abs(seg[-2])), \
                f"energy increased at step {s['step']!r}: {seg[-2]} -> {seg[-1]}"


# --------------------------------------------------------------------------------------------
# a synthetic pair for tests and examples
# --------------------------------------------------------------------------------------------
def synthetic_pair(n: int = 200, seed: int = 0, n_outliers_left: int = 20, n_outliers_right: int = 30,
                   noise: float = 0.3, occluded: int = 10, H: np.ndarray | None = None, size: float = 600.0,
                   dim: int = 32, descriptor_noise: float = 0.25, repeated: int = 0):
    """Two feature sets related by a known homography, with planted outliers and occlusions.

    ``n`` left inliers are mapped by ``H`` (plus Gaussian noise ``noise`` px per coordinate);
    ``occluded`` of them lose their right partner; ``n_outliers_left/right`` random extra
    features have random descriptors. Descriptors of true pairs are a shared random unit vector
    perturbed by ``descriptor_noise``; ``repeated`` inliers share one descriptor (repetitive
    texture, defeating the ratio test).

    Returns
    -------
    f1, f2 : Features
    H : ndarray (3, 3)
    gt : ndarray (k, 2) int64
        The true matches (indices into f1, f2).

    Examples
    --------
    >>> f1, f2, H, gt = synthetic_pair(n=50, seed=0)
    >>> len(f1), len(f2), len(gt)
    (70, 70, 40)
    """
    rng = np.random.default_rng(seed)
    if H is None:
        H = np.array([[0.9, 0.08, 30.0], [-0.05, 1.05, 10.0], [1e-4, -5e-5, 1.0]])
    from fitmatch.geometry.homography import apply_homography

    p = rng.uniform(0, size, (n, 2))
    q = apply_homography(H, p) + rng.normal(0, noise, (n, 2))
    base = rng.normal(size=(n, dim))
    if repeated:
        base[:repeated] = base[0]
    base /= np.linalg.norm(base, axis=1, keepdims=True)

    def jitter(b):
        x = b + rng.normal(0, descriptor_noise / np.sqrt(dim), b.shape)
        return x / np.linalg.norm(x, axis=1, keepdims=True)

    d1, d2 = jitter(base), jitter(base)
    keep = np.ones(n, bool)
    keep[rng.choice(n, occluded, replace=False)] = False
    o1 = rng.uniform(0, size, (n_outliers_left, 2))
    o2 = rng.uniform(0, size, (n_outliers_right, 2))
    od1 = rng.normal(size=(n_outliers_left, dim))
    od2 = rng.normal(size=(n_outliers_right, dim))
    od1 /= np.linalg.norm(od1, axis=1, keepdims=True)
    od2 /= np.linalg.norm(od2, axis=1, keepdims=True)
    xy1 = np.vstack([p, o1])
    de1 = np.vstack([d1, od1])
    xy2 = np.vstack([q[keep], o2])
    de2 = np.vstack([d2[keep], od2])
    perm1, perm2 = rng.permutation(len(xy1)), rng.permutation(len(xy2))
    inv1, inv2 = np.argsort(perm1), np.argsort(perm2)
    right_of = np.full(n, -1)
    right_of[np.flatnonzero(keep)] = np.arange(keep.sum())
    gt = np.array([[inv1[i], inv2[right_of[i]]] for i in range(n) if keep[i]], np.int64)
    gt = gt[np.argsort(gt[:, 0])]
    f1 = Features(xy1[perm1], de1[perm1].astype(np.float32), (int(size), int(size)))
    f2 = Features(xy2[perm2], de2[perm2].astype(np.float32), (int(size), int(size)))
    return f1, f2, H, gt
