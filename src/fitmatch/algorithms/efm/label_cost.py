"""Scene-dependent label costs β for EFM (:func:`fitmatch.efm`), and the savings they are measured by.

In E1 a model ``θ`` is worth keeping when its **data saving** exceeds the label cost β:

    saving(θ) = T·max(|F_l|, |F_r|) - A(θ)  =  Σ_{(p, q) matched through θ} (T - D_pq(θ))

where ``A(θ)`` is the optimal one-model balanced assignment cost (matched D + T per unmatched
feature, dummies and the outlier model at T: the section-4 objective, solved exactly by
:class:`fitmatch.assignment.SparseAssignment`). A model with ``saving <= β`` raises E1.

Chance level (a-contrario). A homography that does not describe the scene still saves something:
every left feature whose image lands within T of an appearance-compatible right feature (Q = 0)
can be matched. :func:`chance_savings` measures that on the feature set itself: it takes
homographies from random minimal samples of all appearance-compatible pairs
(:func:`fitmatch.algorithms.efm.random_match_proposals`), displaces each in image 2 by a random
translation of ``shift`` px (so that it cannot coincide with the scene's geometry), and computes
the exact saving of each displaced model; with ``refine`` the displaced models are also polished
by the section-4 alternation (what EFM's search does to a proposal), which gives the saving a
*wrong* model can reach once optimised.

:func:`label_cost_rule` turns savings into β by a named rule: ``"support"`` (EFM's default,
:func:`support_label_cost`: a fraction of the saving of the strongest single model found before
the search, with a floor) or ``"n/50"`` (``T·min(|F_l|, |F_r|)/50``; ``"n/<K>"`` divides by K).
The feature-count rules need no model and also apply to fundamental matrices: a wrong F keeps
the pairs that fall by chance into its epipolar bands, a number that grows with the features.

Examples
--------
>>> from fitmatch.algorithms.efm import synthetic_pair
>>> from fitmatch.algorithms.label_cost import model_saving, chance_savings
>>> f1, f2, H, gt = synthetic_pair(n=120, seed=0)
>>> s_true = model_saving(H, f1, f2, 2.0)
>>> s_wrong = chance_savings(f1, f2, 2.0, n_samples=20, seed=0)
>>> bool(s_true > 100 > s_wrong.max())
True
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from fitmatch.algorithms.efm.polish import polished_proposals
from fitmatch.algorithms.efm.problem import Problem, polish_stream
from fitmatch.algorithms.efm.proposals import random_match_proposals
from fitmatch.algorithms.efm_candidates import model_candidates, single_model_refine
from fitmatch.assignment import SparseAssignment
from fitmatch.errors import InputError
from fitmatch.features import Features, appearance_ok, match_ratio
from fitmatch.validation import fraction, positive_float, positive_int

RULES = ("n/50", "support")  # and "support<F>", "n/<K>", see parse_rule


def _arrays(f1, f2):
    for name, f in (("f1", f1), ("f2", f2)):
        if not isinstance(f, Features):
            raise InputError(f"{name} must be fitmatch.Features, got {type(f).__name__}")
        if len(f) < 4:
            raise InputError(f"{name} has {len(f)} features; at least 4 are needed")
    if f1.descriptors.shape[1] != f2.descriptors.shape[1]:
        raise InputError(f"descriptor sizes differ: f1 has {f1.descriptors.shape[1]}, f2 has "
                         f"{f2.descriptors.shape[1]}")
    return (f1.xy, f2.xy, np.asarray(f1.descriptors, np.float64), np.asarray(f2.descriptors, np.float64))


def model_saving(H, f1: Features, f2: Features, threshold: float, *, tree2: cKDTree | None = None) -> float:
    """Exact data saving of one homography: ``T·max(|F_l|, |F_r|)`` minus its optimal one-model
    balanced assignment cost (= Σ (T - D) over its optimal matching; 0 if nothing matches).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.features import Features
    >>> xy = np.array([[0., 0.], [50., 0.], [0., 50.], [50., 50.]]); d = np.eye(4)
    >>> f = Features(xy, d)
    >>> model_saving(np.eye(3), f, Features(xy + [0.5, 0.], d), 2.0)   # 4 matches at D = 1
    4.0
    """
    T = positive_float(threshold, "threshold")
    xy1, xy2, d1, d2 = _arrays(f1, f2)
    H = np.asarray(H, np.float64)
    if H.shape != (3, 3) or not np.all(np.isfinite(H)):
        raise InputError(f"H must be a finite 3x3 array, got shape {H.shape}")
    return saving(H, xy1, xy2, d1, d2, T, tree2)


def saving(H, xy1, xy2, d1, d2, T, tree2=None) -> float:
    """:func:`model_saving` on arrays (no checks)."""
    li, ri, c = model_candidates(H, xy1, xy2, d1, d2, T, tree2=tree2)
    a = SparseAssignment(len(xy1), len(xy2), li, ri, c, outlier_cost=T)
    return float(T * max(len(xy1), len(xy2)) - a.solve())


def chance_savings(f1: Features, f2: Features, threshold: float, *, n_samples: int = 60, shift: float = 40.0,
                   refine: int = 0, seed: int = 0) -> np.ndarray:
    """Savings (:func:`model_saving`) of ``n_samples`` wrong homographies built from this feature set.

    Each is a homography of a random minimal sample of appearance-compatible pairs
    (:func:`fitmatch.algorithms.efm.random_match_proposals`) followed by a translation in image 2
    of length ``shift`` px in a random direction (``shift`` ≫ T, so the displaced model cannot
    explain a plane the sample may have hit). With ``refine > 0`` each displaced model is then
    polished by at most ``refine`` rounds of the section-4 alternation
    (:func:`fitmatch.algorithms.efm_candidates.single_model_refine` at T): the saving EFM's search
    could reach from it. Deterministic for a given ``seed``.

    Returns
    -------
    ndarray (k,)
        The savings, k <= ``n_samples`` (fewer if fewer non-degenerate samples exist), in the order drawn.
    """
    T = positive_float(threshold, "threshold")
    n_samples = positive_int(n_samples, "n_samples")
    shift = positive_float(shift, "shift")
    refine = positive_int(refine, "refine", minimum=0)
    xy1, xy2, d1, d2 = _arrays(f1, f2)
    rng = np.random.default_rng(seed)
    props = random_match_proposals(f1, f2, n_samples, seed=int(rng.integers(2**31)))
    tree2 = cKDTree(xy2)
    out = []
    for H in props:
        a = rng.uniform(0, 2 * np.pi)
        S = np.array([[1.0, 0, shift * np.cos(a)], [0, 1.0, shift * np.sin(a)], [0, 0, 1.0]])
        G = S @ H
        if refine:
            G = np.asarray(single_model_refine(G, xy1, xy2, d1, d2, T, max_iterations=refine, tree2=tree2,
                                               max_nfev=20)[1], np.float64)
        out.append(model_saving(G, f1, f2, T, tree2=tree2))
    return np.asarray(out, np.float64)


def _sbr_matches(f1, f2, sbr, matches):
    if matches is None:
        m = match_ratio(f1, f2, fraction(sbr, "sbr"))
    else:
        m = np.asarray(matches)
        if m.ndim != 2 or m.shape[1] != 2 or (len(m) and not np.issubdtype(m.dtype, np.integer)):
            raise InputError(f"matches must be a (k, 2) integer array, got shape {m.shape} and dtype {m.dtype}")
        m = m.astype(np.int64)
        if len(m) and (m.min() < 0 or m[:, 0].max() >= len(f1) or m[:, 1].max() >= len(f2)):
            raise InputError("matches index features outside f1 / f2")
    return m[appearance_ok(f1.descriptors[m[:, 0]], f2.descriptors[m[:, 1]])] if len(m) else m


#: The polish stage whose proposals the ``"support"`` rule measures (:func:`strongest_savings`'s
#: defaults, equal to :func:`fitmatch.efm`'s ``polish_*`` defaults, so that a default EFM call
#: takes β from its own polish stage instead of running the stage twice).
SUPPORT_STAGE = {"n_samples": 300, "n_keep": 3, "radius": 2.0, "start_radius": 8.0}


def stage_savings(P: Problem, models) -> np.ndarray:
    """Exact savings (:func:`model_saving`) of ``models`` on the features of ``P`` at ``P.T``,
    largest first."""
    out = [saving(H, P.xy1, P.xy2, P.d1, P.d2, P.T, P.tree2) for H in models]
    return np.sort(np.asarray(out, np.float64))[::-1]


def strongest_savings(f1: Features, f2: Features, threshold: float, *, sbr: float = 0.8,
                      n_samples: int = SUPPORT_STAGE["n_samples"], n_keep: int = SUPPORT_STAGE["n_keep"],
                      radius: float = SUPPORT_STAGE["radius"], start_radius: float | None = SUPPORT_STAGE["start_radius"],
                      seed: int = 0, matches=None) -> np.ndarray:
    """Savings of the strongest single models found before EFM's search, from the SBR matching.

    The models are those of EFM's polish stage
    (:func:`fitmatch.algorithms.efm.polish.polished_proposals` with threshold continuation):
    ``n_samples`` local minimal samples of the SBR (``sbr``) matches (PEARL's sampler, 2 rounds
    of inlier DLT at ``radius·T``), ranked by their support among all features within
    ``radius·T``; up to ``n_keep`` of them that map the SBR left points to more than ``radius·T``
    (median) from an already polished one are polished by the section-4 alternation
    (:func:`fitmatch.algorithms.efm_candidates.single_model_refine`, graduated outlier costs
    from ``start_radius`` down to T, :func:`fitmatch.algorithms.efm.polish.polish_schedule`),
    with the random stream of restart 0's polish stage of ``efm(seed=seed)``
    (:func:`fitmatch.algorithms.efm.problem.polish_stream`). Their exact savings
    (:func:`model_saving`) are returned, largest first. Empty if the SBR matching has fewer than
    4 matches. Deterministic for a given ``seed``. ``matches`` ((k, 2) indices into f1 / f2)
    replaces the SBR matching (EFM passes its own, so it is not computed twice).
    """
    T = positive_float(threshold, "threshold")
    n_samples = positive_int(n_samples, "n_samples")
    n_keep = positive_int(n_keep, "n_keep")
    radius = positive_float(radius, "radius")
    start_radius = None if start_radius is None else positive_float(start_radius, "start_radius")
    xy1, xy2 = _arrays(f1, f2)[:2]
    init = _sbr_matches(f1, f2, sbr, matches)
    if len(init) < 4:
        return np.zeros(0)
    P = Problem(f1, f2, T, 0.0, 0.0, 0)
    models = polished_proposals(P, xy1[init[:, 0]], xy2[init[:, 1]], n_samples, n_keep, radius * T,
                                polish_stream(seed), start_radius=start_radius, sample_threshold=radius * T)
    return stage_savings(P, models)


def support_label_cost(f1: Features, f2: Features, threshold: float, *, fraction: float = 0.3,
                       floor: float = 10.0, seed: int = 0, matches=None, savings=None) -> float:
    """β = max(``floor``·T, ``fraction`` · S_max): relative to the strongest model of the scene.

    ``S_max`` is the largest of :func:`strongest_savings` (the exact one-model saving of the
    strongest of up to 3 distinct polished SBR proposals, computed before EFM's search). A
    further model pays β only if it saves at least ``fraction`` of what the strongest one saves,
    so scenes with a large plane keep a large β (the split pieces of a large plane save little
    relative to it) and scenes whose best plane is weak get a small one. The floor (``floor·T``,
    20 at T = 2) keeps wrong models out when no real plane is found (an empty SBR matching gives
    the floor). Both constants are empirical; their measurements are in the project's results
    log. ``savings``: :func:`strongest_savings` if already computed (then ``f1``, ``f2``,
    ``seed`` and ``matches`` are not used for it).

    Examples
    --------
    >>> from fitmatch.algorithms.efm import synthetic_pair
    >>> from fitmatch.algorithms.label_cost import model_saving, support_label_cost
    >>> f1, f2, H, gt = synthetic_pair(n=150, seed=0)
    >>> beta = support_label_cost(f1, f2, 2.0)
    >>> bool(20.0 <= beta < model_saving(H, f1, f2, 2.0))
    True
    """
    T = positive_float(threshold, "threshold")
    fraction = positive_float(fraction, "fraction")
    floor = positive_float(floor, "floor", allow_zero=True)
    if fraction >= 1:
        raise InputError(f"fraction must be < 1 (else the strongest model itself cannot pay), got {fraction!r}")
    s = strongest_savings(f1, f2, T, seed=seed, matches=matches) if savings is None else np.asarray(savings, float)
    return float(max(floor * T, fraction * (s.max() if len(s) else 0.0)))


def label_cost_rule(rule: str, f1: Features, f2: Features, threshold: float, *, seed: int = 0,
                    matches=None) -> float:
    """β of a named rule (deterministic for the given features, threshold and seed).

    Parameters
    ----------
    rule : str
        ``"n/50"``: ``T·min(|F_l|, |F_r|)/50`` (``"n/<K>"``, e.g.
        ``"n/25"``: divided by K > 0 instead; :func:`count_divisor`). ``"support"``:
        :func:`support_label_cost` with its defaults, ``max(10·T, 0.3·S_max)``;
        ``"support<F>"`` (e.g. ``"support0.45"``): the same with ``fraction=F`` (0 < F < 1).
    f1, f2 : Features
    threshold : float
        T (px).
    seed : int, default 0
    matches : ndarray (k, 2), optional
        The SBR matching to start from (default: computed, ratio 0.8).

    Examples
    --------
    >>> from fitmatch.algorithms.efm import synthetic_pair
    >>> f1, f2, H, gt = synthetic_pair(n=120, seed=0)
    >>> label_cost_rule("n/50", f1, f2, 2.0)
    5.6
    >>> label_cost_rule("n/25", f1, f2, 2.0)
    11.2
    >>> label_cost_rule("support", f1, f2, 2.0) == label_cost_rule("support", f1, f2, 2.0)
    True
    """
    T = positive_float(threshold, "threshold")
    fraction = parse_rule(rule)
    _arrays(f1, f2)
    if fraction is None:
        return T * min(len(f1), len(f2)) / count_divisor(rule)
    return support_label_cost(f1, f2, T, fraction=fraction, seed=seed, matches=matches)


def count_divisor(rule) -> float | None:
    """K of a feature-count rule ``"n/<K>"`` (K > 0; β = ``T·min(|F_l|, |F_r|)/K``), else None.

    Examples
    --------
    >>> count_divisor("n/50"), count_divisor("n/22.5"), count_divisor("support"), count_divisor("n/0")
    (50.0, 22.5, None, None)
    """
    if isinstance(rule, str) and rule.startswith("n/"):
        try:
            k = float(rule[2:])
        except ValueError:
            return None
        if np.isfinite(k) and k > 0:
            return k
    return None


def parse_rule(rule) -> float | None:
    """Check a rule name: ``None`` for a feature-count rule ``"n/<K>"`` (e.g. ``"n/50"``), the
    fraction of a ``"support[F]"`` rule.

    Examples
    --------
    >>> parse_rule("support"), parse_rule("support0.45"), parse_rule("n/50"), parse_rule("n/25")
    (0.3, 0.45, None, None)
    """
    if isinstance(rule, str):
        if count_divisor(rule) is not None:
            return None
        if rule == "support":
            return 0.3
        if rule.startswith("support"):
            try:
                f = float(rule[len("support"):])
            except ValueError:
                f = -1.0
            if 0 < f < 1:
                return f
    raise InputError(f"label_cost: the label cost rule must be one of {RULES}, 'n/<K>' with K > 0 or 'support<F>' "
                     f"with 0 < F < 1, got {rule!r}")
