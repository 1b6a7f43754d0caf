"""The EFM driver: :func:`efm` (block coordinate descent over the steps, restarts)."""

from __future__ import annotations

import contextlib
import inspect
import time

import numpy as np

from fitmatch.algorithms.efm.label_cost import (SUPPORT_STAGE, count_divisor, label_cost_rule, parse_rule,
                                                stage_savings, support_label_cost)
from fitmatch.algorithms.efm.final_refit import FINAL_FITS, final_fundamental, final_homography
from fitmatch.algorithms.efm.polish import (median_map_distance, overlap_points, polish_model, polish_schedule,
                                           polished_proposals)
from fitmatch.algorithms.efm.problem import Problem, State, clean_state, polish_stream, restart_seeds
from fitmatch.algorithms.efm.proposals import check_proposals, random_match_proposals
from fitmatch.algorithms.efm.proposals import residual_proposals as fit_residual_proposals
from fitmatch.algorithms.efm.proposals import split_proposals as fit_split_proposals
from fitmatch.algorithms.efm.result import EFMResult
from fitmatch.algorithms.pearl import pearl
from fitmatch.algorithms.efm.steps import (gap_fixed_labels, h_gap_step, lc_gap_step, ls_gap_step, pearl_step,
                                          ste_refit_step)
from fitmatch.errors import InputError
from fitmatch.features import Features, appearance_ok, match_ratio
from fitmatch.models import get_model
from fitmatch.validation import (check_bool, check_choice, check_keys, check_seed, fraction, optional_callable,
                                 positive_float, positive_int)

VARIANTS = ("efm1", "efm2", "ef", "noinit")
# defaults per model class where they differ from the signature's (homography: T = 2, the "support" β rule)
EFM_DEFAULTS = {"homography": {"threshold": 2.0, "label_cost": None, "residual_proposals": 0, "final_refit": 2.0,
                               "descriptor_rank": 0, "tol": 1e-6, "split_proposals": 0, "screen_per_restart": 1},
                "fundamental": {"threshold": 2.0, "label_cost": 30.0, "residual_proposals": 3, "final_refit": 1.0,
                                "descriptor_rank": 2, "tol": 1e-3, "split_proposals": 0, "screen_per_restart": 4}}
DEFAULT_RESTARTS = {"efm1": 3, "efm2": 3}  # restarts=None; other variants: 1
MIN_FEATURES = 8


def check_features(f, name):
    if not isinstance(f, Features):
        raise InputError(f"{name} must be fitmatch.Features (from fitmatch.detect), got {type(f).__name__}")
    if len(f) < MIN_FEATURES:
        raise InputError(f"{name} has {len(f)} features; at least {MIN_FEATURES} are needed")
    if f.xy.ndim != 2 or f.xy.shape[1] != 2 or len(f.descriptors) != len(f.xy):
        raise InputError(f"{name}: xy must be (n, 2) with one descriptor per point, got {f.xy.shape} "
                         f"and {f.descriptors.shape}")
    if not np.all(np.isfinite(f.xy)) or not np.all(np.isfinite(f.descriptors)):
        raise InputError(f"{name} contains non-finite positions or descriptors")


#: Upper bounds of the work-setting parameters (a larger value is a typo, refused up front).
MAX_PROPOSALS = 100_000
MAX_ITERATIONS = 1000
MAX_RESTARTS = 100

#: The keys ``efm(pearl_kwargs=...)`` accepts: :func:`fitmatch.pearl`'s parameters but the data.
PEARL_KEYWORDS = tuple(p for p in inspect.signature(pearl).parameters if p not in ("src", "dst"))


def check_initial_matches(m, n1: int, n2: int) -> np.ndarray:
    """A user's initial matching as a (k, 2) int64 array sorted by left index (InputError otherwise).

    Examples
    --------
    >>> check_initial_matches(([3, 1], [0, 2]), 5, 4).tolist()
    [[1, 2], [3, 0]]
    """
    if isinstance(m, tuple) and len(m) == 2:
        i, j = (np.asarray(x) for x in m)
        if i.ndim != 1 or j.shape != i.shape:
            raise InputError(f"initial_matches (i, j) must be two 1-D arrays of equal length, got shapes "
                             f"{i.shape} and {j.shape}")
        arr = np.stack([i, j], axis=1) if i.size else np.zeros((0, 2), np.int64)
    else:
        arr = np.asarray(m)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise InputError(f"initial_matches must be a tuple (i, j) or an (m, 2) array, got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if arr.dtype.kind != "f" or not (np.all(np.isfinite(arr)) and np.all(arr == np.round(arr))):
            raise InputError(f"initial_matches must hold integer feature indices, got dtype {arr.dtype}")
    arr = arr.astype(np.int64).reshape(-1, 2)
    if len(arr) and (arr.min() < 0 or arr[:, 0].max() >= n1 or arr[:, 1].max() >= n2):
        raise InputError(f"initial_matches indices must be in [0, {n1}) for f1 and [0, {n2}) for f2")
    left, count = np.unique(arr[:, 0], return_counts=True)
    if np.any(count > 1):  # a right feature may appear twice: M is PEARL's data, re-matched one-to-one later
        raise InputError(f"initial_matches repeats a left feature (of f1), index {int(left[np.argmax(count > 1)])}: "
                         "a matching has each feature of f1 at most once")
    return arr[np.argsort(arr[:, 0], kind="stable")]


def efm(f1: Features, f2: Features, threshold: float | None = None, label_cost: float | str | None = None,
        smoothness: float | None = None, seed: int = 0, variant: str = "efm2", *, model="homography", sbr: float = 0.8, n_proposals: int = 300,
        max_iterations: int = 10, efm2_iterations: int = 1, tol: float | None = None, max_candidates: int = 0,
        polish_proposals: int = 3, polish_radius: float = 2.0, polish_samples: int = 300,
        polish_start: float | None = 8.0, polish_exclusive: bool = False, polish_continuation: bool = True,
        ste_refit: bool = False, restarts: int | None = None, proposals=None, proposal_run_only: bool = False,
        initial_matches=None,
        final_refit: float | None = None, final_fit: str = "ml", residual_proposals: int | None = None,
        descriptor_rank: int | None = None, split_proposals: int | None = None, screen_runs: int | None = None,
        pearl_kwargs: dict | None = None, progress=None) -> EFMResult:
    """Joint fitting & matching of homographies (or fundamental matrices) between two sets of features.

    Parameters
    ----------
    f1, f2 : Features
        Features of image 1 (left) and image 2 (right), e.g. :func:`fitmatch.detect`. Bound the
        work on large images at detection: ``fitmatch.detect(img, max_features=8000)``.
    threshold : float, optional
        ``T`` in pixels: the outlier / dummy cost and so the largest accepted matching cost:
        homographies the symmetric transfer error ``||Hp - q|| + ||H^-1 q - p||`` (default 2.0),
        fundamental matrices the Sampson distance (default ``EFM_DEFAULTS["fundamental"]``).
    label_cost : float or str, optional
        ``β``, the cost of each model used (in the units of D, pixels). A model is kept only if its
        data saving (Σ (T − D) over its matches) exceeds β. Default (``None``): the
        scene-dependent rule ``"support"`` of :func:`fitmatch.algorithms.label_cost.label_cost_rule`,
        ``β = max(10·T, 0.3·S_max)`` where ``S_max`` is the exact one-model saving of the strongest
        of up to 3 distinct polished SBR proposals, computed once from this call's SBR matching and
        ``seed`` (``res.timings["label_cost"]``): a further model must save at least 30 % of what the
        strongest one does. With the default ``polish_*`` settings these proposals are those of
        restart 0's polish stage (below), measured instead of polished a second time. Other strings: ``"n/50"`` (``T · min(|F_l|, |F_r|) / 50``),
        ``"support<F>"`` (fraction F, e.g. ``"support0.45"``). A number is used as β as given;
        low values let E1 split one plane into several near-identical models.
    smoothness : float, optional
        ``λ`` (default ``T / 4``), the Potts weight on the Delaunay graph N(M) of the matched left
        features (E2; ``efm2``, ``ef``).
    seed : int, default 0
        Seeds every random choice; equal seeds give equal results.
    variant : {"efm2", "efm1", "ef", "noinit"}, default "efm2"
        (``noinit`` for homographies only.)
    model : {"homography", "fundamental"} or fitmatch.models.base.Model, default "homography"
        The model class fitted while matching. ``"fundamental"``: fundamental matrices
        (``x2^T F x1 = 0``, rank 2) with the Sampson distance (px) in the matching term;
        candidate pairs are those of the epipolar bands of each model
        (:meth:`fitmatch.models.fundamental.FundamentalModel.candidates`, no test of all pairs)
        with Q = 0; PEARL fits F (7-point proposals from the current matching, which is the SBR
        matching in the first run). Defaults ``EFM_DEFAULTS["fundamental"]`` (T = 2, β = 30,
        descriptor rank 2, final refit at 1·T; how they were chosen: docs/guide/joint-matching.md).
        The polish stage (``polish_*``), ``proposals``, ``ste_refit``, ``final_fit`` other than
        ``"ml"``, label-cost rules (strings) other than the feature-count rules ``"n/<K>"`` and
        ``noinit`` are homography-only (InputError, except the polish stage, which is skipped).
    sbr : float, default 0.8
        Second-best-ratio threshold of the initial SIFT matching (``efm1``, ``efm2``, ``ef``).
    n_proposals : int in 1..100000, default 300
        Random proposals per PEARL run (and for ``noinit``).
    max_iterations : int in 1..1000, default 10
        Outer iterations of EFM1 (and of ``noinit``). An EFM1 iteration is an LS-GAP step then
        a PEARL step; EFM1 stops when an iteration lowers E1 by at most ``tol`` (relative), or
        when its PEARL step does (then the next LS-GAP would start from its own output over the
        same label set; not with ``residual_proposals`` or ``ste_refit``, which change its input).
    efm2_iterations : int in 0..1000, default 1
        Outer iterations of EFM2 after EFM1 (the paper suggests one).
    tol : float, optional
        Relative decrease of the energy over one outer iteration below which that loop stops.
        Default ``EFM_DEFAULTS[model]["tol"]``.
    max_candidates : int, default 0
        At most this many candidate right features per left feature and model (0: all pairs
        with ``D < T``). A candidate limit for very large images.
    polish_proposals : int, default 3
        EFM1's first LS-GAP searches the label set of the models PEARL kept *plus* this many
        proposals polished on all features (:func:`~fitmatch.algorithms.efm.polish.polished_proposals`):
        sampled from the SBR matches (``polish_samples`` of them; inlier DLT at
        ``polish_radius · T`` with ``polish_continuation``), ranked by their support among all
        features within ``polish_radius · T`` (as a cascade with ``polish_exclusive``), and
        re-fitted by alternating one-model assignment over all features and STE refits, at the
        outlier costs of :func:`~fitmatch.algorithms.efm.polish.polish_schedule`. A plane whose
        SBR support is too small to pay β in PEARL can so enter through an LS-GAP add move, which
        is accepted only if it lowers E1. The stage runs once per restart
        (``res.timings["polish"]``); restart 0's random stream is also that of the ``"support"``
        β rule's own stage (:func:`~fitmatch.algorithms.efm.problem.polish_stream`). 0 disables
        the stage.
    polish_radius : float, default 2.0
        The looser radius of that stage, as a multiple of ``T`` (>= 1).
    polish_samples : int in 1..100000, default 300
        Minimal samples of the SBR matches drawn for that stage.
    polish_start : float or None, default 8.0
        Pixels. When above ``polish_radius · T``, the loose re-fitting of that stage is
        graduated: outlier costs ``polish_start``, halved while above ``polish_radius · T``, then
        ``polish_radius · T`` and ``T`` (T = 1: 8, 4, 2, 1 px; T = 2: 8, 4, 2). None: one loose
        stage at ``polish_radius · T``.
    polish_exclusive : bool, default False
        Rank that stage's proposals as a cascade: after each polished model, the SBR matches and
        left features it explains (within ``polish_radius · T``) no longer count in the ranking
        of the next one, so the next polished proposal is on a plane the kept ones do not explain.
    polish_continuation : bool, default True
        Threshold continuation of that stage's proposals: the inlier DLT of its minimal samples
        is fitted at ``polish_radius · T`` instead of ``T``.
    ste_refit : bool, default False
        After every LS-GAP (EFM1) and LC-GAP (EFM2) step, refit each model on its matches by
        minimising their summed symmetric transfer error
        (:func:`fitmatch.geometry.ste_refine.refine_homography_ste`): the exact data term of
        E1 / E2 for fixed matches and labels. Accepted only if the energy does not increase.
    restarts : int in 1..100, optional
        Independent runs of the whole method from the same initial SBR matching (computed once),
        each with its own random stream (restart 0 uses ``seed`` as a single run does, restart
        ``r`` the spawned ``SeedSequence(seed, spawn_key=(r,))``); the run with the lowest final
        energy (E2 for ``efm2`` / ``ef``, E1 otherwise; the first of equal ones) is returned, with
        its own energy trace. All final energies are in ``restart_energies`` (with
        ``screen_runs``, those of the runs continued). Default: 3 for ``efm1`` / ``efm2``, 1 for
        ``ef`` (the paper's EF baseline is one PEARL run) and ``noinit``. The time grows about
        linearly with it.
    proposals : list of ndarray (3, 3) or ViewProposals, optional
        Extra initial homographies (image 1 -> image 2) from another source, e.g.
        :func:`fitmatch.view_proposals` (affine view simulation, which reaches planes at wide
        viewpoints that the SBR matching misses). Each is polished once on all features like the
        polish stage's proposals (``res.timings["polish"]``; one that then maps the left features
        to within ``polish_radius · T`` (median) of an earlier one is dropped as the same plane).
        They are searched in one extra run after the ``restarts`` runs (random stream of restart
        number ``restarts``), where they are added to the label set of EFM1's first LS-GAP (to
        the H-GAP proposals for ``noinit``); the other runs, and β, are exactly those of a call
        without proposals, so the returned energy is never higher than without them
        (``res.restart_energies`` has one more entry, the last). Not accepted with ``ef``.
    proposal_run_only : bool, default False
        With ``proposals``: make only their extra run, not the ``restarts`` runs without them
        (β, the polish stage and that run's random stream are those of the full call). For a
        caller that already has the result of the same call without proposals: of the two, the
        one with the lower energy (the plain one if equal) is what the full call returns, with
        the same models, matches and energy (``fitmatch.algorithms.efm.images.efm_images`` does
        so); ``res.restart_energies`` then has the one entry.
    initial_matches : tuple (i, j) of int arrays, or ndarray (m, 2) int, optional
        The initial matching ``M`` to start from instead of the SBR matching (``efm1``, ``efm2``,
        ``ef``; ``sbr`` is then unused), e.g. another matcher's matches: feature ``i[k]`` of ``f1``
        with feature ``j[k]`` of ``f2``. Every left index at most once. As for the SBR matching,
        pairs whose appearance penalty Q is infinite (descriptor angle ≥ π/4) are dropped (they
        could only go to the outlier model); at least 4 must remain (8 for fundamental matrices). The label cost rule, PEARL's
        first run and the polish stage's samples all use it; ``res.initial_matches`` returns it.
    final_refit : float, optional
        A multiple ``k`` of ``T`` (0: no refit). After the run, every returned model is
        re-estimated from its one-model matching of all features at outlier cost ``k·T``
        (optimal one-to-one assignment over all features, model fixed), by ``final_fit``:
        ``res.refined_models`` (``res.main_model`` is the one with most matches).
        ``res.models``, ``res.matches``, ``res.labels`` and ``res.energy`` stay those of the
        energy minimisation at ``T``. Matches within T of a model are a sample of its error
        truncated at T; the refit uses the wider set. Default ``EFM_DEFAULTS[model]["final_refit"]``:
        2 for homographies (chosen by leave-one-pair-out on the CMP hand-checked points,
        docs/guide/joint-matching.md), 1 for fundamental matrices (refitted by
        :func:`~fitmatch.algorithms.efm.final_refit.final_fundamental`: one-model matching at
        ``k·T`` in Sampson distance, Levenberg–Marquardt on the squared Sampson error, re-matched
        until the matching repeats; chosen with T, β and the descriptor rank by leave-one-pair-out
        on AdelaideRMF-F in the same guide).
    final_fit : {"ml", "lsq", "ml-trim", "sigma"}, default "ml"
        The estimator of that refit (:func:`~fitmatch.algorithms.efm.final_refit.final_homography`):
        ``"ml"`` the Gold Standard (maximum likelihood under Gaussian noise in both images,
        Sampson approximation) fit, re-matched from each new fit until the matching repeats;
        ``"ml-trim"`` the same with the matches beyond 3.03 robust sigmas dropped; ``"sigma"``
        MAGSAC++ sigma-consensus weights; ``"lsq"`` re-matching alternated with summed-STE refits,
        then a least-squares refit (:func:`~fitmatch.algorithms.efm.polish.wide_refit`). Chosen
        by leave-one-pair-out on the CMP hand-checked points. Unused with ``final_refit=0``.
    residual_proposals : int in 0..100, optional
        Before every LS-GAP of EFM1, add up to this many models of the initial (SBR) matches that
        the current models leave unexplained (cost >= T under each) to its label set:
        :func:`~fitmatch.algorithms.efm.proposals.residual_proposals` (a cascade of locally
        sampled minimal fits, each re-estimated on its inliers). LS-GAP keeps one only if it lowers
        E1. Default ``EFM_DEFAULTS[model]["residual_proposals"]``: 0 for homographies, 3 for
        fundamental matrices (chosen with T and β on AdelaideRMF-F; the leave-one-pair-out figure
        is in docs/guide/joint-matching.md).
    descriptor_rank : int in 0..100, optional
        ``k > 0``: a pair ``(p, q)`` may be matched only if ``q`` is among the ``k`` nearest right
        descriptors (L2) of ``p``; every other pair costs ``inf`` (a stricter appearance gate than
        Q's angle test: an epipolar band holds many right features that pass Q by chance). The
        SBR matches are nearest neighbours, so they always pass; ``initial_matches`` that do not
        go to the outlier model. 0: Q alone. Default ``EFM_DEFAULTS[model]["descriptor_rank"]``:
        0 for homographies, 2 for fundamental matrices.
    split_proposals : int in 0..100, optional
        Before every LS-GAP of EFM1, split each of this many current models (those with most
        matches) into up to 2 proposals added to its label set:
        :func:`~fitmatch.algorithms.efm.proposals.split_proposals` (the residual cascade on that
        model's own matches at ``T / 2``). A model that merges two motions can so be replaced by
        two; LS-GAP keeps a proposal only if it lowers E1. Default
        ``EFM_DEFAULTS[model]["split_proposals"]`` (0).
    screen_runs : int in 1..100, optional
        Candidate runs screened after their first PEARL step (``efm1`` / ``efm2``): candidate ``c``
        draws from the random stream of restart ``c``, and only the ``restarts`` candidates of
        lowest E1 after that step (the first of equal ones) continue, each as its own restart.
        Default (``None``): ``EFM_DEFAULTS[model]["screen_per_restart"]`` times ``restarts``:
        homographies 1 (no screening; every run continues), fundamental matrices 4 (12
        candidates, 3 continued at the default ``restarts=3``; chosen on AdelaideRMF-F, measured
        on unseen seeds in docs/guide/joint-matching.md). A value below ``restarts`` is raised to
        it. Costs one PEARL step on the initial matching per extra candidate.
    pearl_kwargs : dict, optional
        Extra keyword arguments for :func:`fitmatch.pearl` (its keyword parameters other than
        ``src`` / ``dst``; an unknown key is an ``InputError``).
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
        ``proposals`` that are not finite invertible 3x3 matrices (or given with ``ef``),
        ``initial_matches`` that are malformed, out of range, repeat a left feature, or are given
        with ``noinit``.

    Examples
    --------
    >>> import fitmatch
    >>> from fitmatch.datasets.synthetic import synthetic_pair
    >>> f1, f2, H, gt = synthetic_pair(seed=0)        # one plane, 190 true matches, outliers
    >>> res = fitmatch.efm(f1, f2, seed=0)
    >>> len(res.models)
    1
    >>> true = set(map(tuple, gt.tolist()))
    >>> sum(tuple(m) in true for m in res.matches.tolist()) >= 0.95 * len(gt)
    True
    """
    t_call = time.perf_counter()
    check_features(f1, "f1")
    check_features(f2, "f2")
    if f1.descriptors.shape[1] != f2.descriptors.shape[1]:
        raise InputError(f"descriptor sizes differ: f1 has {f1.descriptors.shape[1]}, f2 has "
                         f"{f2.descriptors.shape[1]}")
    M = get_model(model, "model")
    homography = M.name == "homography"
    defaults = EFM_DEFAULTS.get(M.name, EFM_DEFAULTS["fundamental"])
    T = positive_float(defaults["threshold"] if threshold is None else threshold, "threshold")
    if not homography:
        if isinstance(label_cost, str) and count_divisor(label_cost) is None:
            raise InputError(f"label_cost rules ({label_cost!r}) other than the feature-count rules 'n/<K>' are "
                             f"for homographies; give a number or 'n/<K>' for model {M.name!r}")
        if proposals is not None:
            raise InputError(f"proposals is for homographies only (model={M.name!r})")
        if final_fit != "ml":
            raise InputError(f"final_fit {final_fit!r} is for homographies; fundamental matrices are re-fitted "
                             f"by 'ml' (Sampson) only")
        if ste_refit:
            raise InputError(f"ste_refit is for homographies only (model={M.name!r})")
        if variant == "noinit":
            raise InputError(f"variant 'noinit' is for homographies only (model={M.name!r})")
        if label_cost is None:
            label_cost = defaults["label_cost"]
    rule = label_cost if isinstance(label_cost, str) else ("support" if label_cost is None else None)
    if rule is not None:  # a named, scene-dependent rule (fitmatch.algorithms.label_cost): set below
        parse_rule(rule)  # InputError for an unknown name, before any work
        beta = 0.0
    else:
        beta = positive_float(label_cost, "label_cost", allow_zero=True)
    lam = 0.25 * T if smoothness is None else positive_float(smoothness, "smoothness", allow_zero=True)
    check_choice(variant, "variant", VARIANTS)
    sbr = fraction(sbr, "sbr")
    tol = positive_float(defaults["tol"] if tol is None else tol, "tol", allow_zero=True)
    progress = optional_callable(progress, "progress")
    pearl_kwargs = check_keys(pearl_kwargs, "pearl_kwargs", PEARL_KEYWORDS)
    ste_refit = check_bool(ste_refit, "ste_refit")
    n_proposals = positive_int(n_proposals, "n_proposals", maximum=MAX_PROPOSALS)
    max_iterations = positive_int(max_iterations, "max_iterations", maximum=MAX_ITERATIONS)
    efm2_iterations = positive_int(efm2_iterations, "efm2_iterations", minimum=0, maximum=MAX_ITERATIONS)
    max_candidates = positive_int(max_candidates, "max_candidates", minimum=0)
    polish_proposals = positive_int(polish_proposals, "polish_proposals", minimum=0)
    polish_samples = positive_int(polish_samples, "polish_samples", maximum=MAX_PROPOSALS)
    polish_radius = positive_float(polish_radius, "polish_radius")
    if polish_radius < 1:
        raise InputError(f"polish_radius must be >= 1 (a multiple of threshold), got {polish_radius!r}")
    polish_start = None if polish_start is None else positive_float(polish_start, "polish_start")
    polish_exclusive = check_bool(polish_exclusive, "polish_exclusive")
    polish_continuation = check_bool(polish_continuation, "polish_continuation")
    if restarts is None:  # the same for both model classes (chosen for F on unseen seeds; measured in the guide)
        restarts = DEFAULT_RESTARTS.get(variant, 1)
    else:
        restarts = positive_int(restarts, "restarts", maximum=MAX_RESTARTS)
    seed = check_seed(seed)
    user_init = None if initial_matches is None else check_initial_matches(initial_matches, len(f1), len(f2))
    if user_init is not None and variant == "noinit":
        raise InputError("initial_matches are not used by variant 'noinit' (no initial matching); use efm1, efm2 or ef")
    final_refit = positive_float(defaults["final_refit"] if final_refit is None else final_refit, "final_refit",
                                 allow_zero=True)
    check_choice(final_fit, "final_fit", FINAL_FITS)
    residual_proposals = positive_int(defaults["residual_proposals"] if residual_proposals is None else
                                      residual_proposals, "residual_proposals", minimum=0, maximum=MAX_RESTARTS)
    descriptor_rank = positive_int(defaults["descriptor_rank"] if descriptor_rank is None else descriptor_rank,
                                   "descriptor_rank", minimum=0, maximum=MAX_RESTARTS)
    split_proposals = positive_int(defaults["split_proposals"] if split_proposals is None else split_proposals,
                                   "split_proposals", minimum=0, maximum=MAX_RESTARTS)
    screen_runs = defaults["screen_per_restart"] * restarts if screen_runs is None else \
        max(restarts, positive_int(screen_runs, "screen_runs", maximum=MAX_RESTARTS))
    if variant not in ("efm1", "efm2"):  # no PEARL step on the SBR matching to screen by
        screen_runs = restarts
    given = check_proposals(proposals)
    proposal_run_only = check_bool(proposal_run_only, "proposal_run_only")
    if proposal_run_only and not given:
        raise InputError("proposal_run_only needs proposals (it skips the runs without them)")
    if given and variant == "ef":
        raise InputError("proposals are not used by variant 'ef' (PEARL on the SBR matching); use efm1, efm2 "
                         "or noinit")

    if not homography:
        polish_proposals = 0  # the polish stage samples and polishes homographies
    P = Problem(f1, f2, T, beta, lam, max_candidates, model=M, descriptor_rank=descriptor_rank)
    timings = {"initial_matching": 0.0, "pearl": 0.0, "polish": 0.0, "candidates": 0.0, "assignment": 0.0,
               "refits": 0.0, "proposals": 0.0, "label_cost": 0.0, "final_refit": 0.0}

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

        def residual_proposals_of(models, rng):
            return fit_residual_proposals(M, P.xy1[init[:, 0]], P.xy2[init[:, 1]], models, T, residual_proposals, rng)

        def split_proposals_of(s, rng):
            good = np.flatnonzero((s.label_left >= 0) & (s.match_left >= 0) & (P.rho(s) < T))
            return fit_split_proposals(M, P.xy1[good], P.xy2[s.match_left[good]], s.label_left[good], T / 2,
                                       split_proposals, rng)

        empty = State(np.full(P.n1, -1, np.int64), np.full(P.n1, -1, np.int64), [])
        # restart 0 draws from SeedSequence(seed) (so restarts=1 is the single run of before), restart
        # r >= 1 from its spawned child SeedSequence(seed, spawn_key=(r,)): reproducible from seed
        seeds = iter(int(x) for x in restart_seeds(seed, restart, 4 * (max_iterations + efm2_iterations + 2)))

        if variant in ("efm1", "efm2", "ef"):
            ml = np.full(P.n1, -1, np.int64)
            ml[init[:, 0]] = init[:, 1]
            cur = State(ml, np.full(P.n1, -1, np.int64), [])
            smooth = variant == "ef"
            cur_e = record("initial matching", cur, smooth)
            with timed("pearl"):
                first_seed = next(seeds)
                new = first_pearl.pop(restart) if restart in first_pearl else \
                    pearl_step(P, cur, smooth, n_proposals, first_seed, pearl_kwargs)
                if not smooth:
                    new = clean_state(new, P)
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
                    if residual_proposals or split_proposals:
                        with timed("proposals"):  # one stream: the split proposals draw after the residual ones
                            rng = np.random.default_rng(next(seeds))
                            if residual_proposals:
                                label_set += residual_proposals_of(cur.models, rng)
                            if split_proposals:
                                label_set += split_proposals_of(cur, rng)
                    if it == 0 and polish_proposals:
                        if restart == 0:  # computed before the restarts from this same stream (β is measured on it)
                            label_set += polished
                        else:
                            with timed("polish"):
                                label_set += polish_stage(np.random.default_rng(polish_seed))
                    cur, cur_e = rematch("ls-gap", cur, cur_e, False, label_set,
                                         lambda pm: ls_gap_step(P, cur, pm, label_set))
                    if ste_refit and cur.models:
                        with timed("refits"):
                            new = clean_state(ste_refit_step(P, cur), P)
                        cur, cur_e = try_step("ste refit", cur, new, cur_e, False)
                    with timed("pearl"):
                        new = clean_state(pearl_step(P, cur, False, n_proposals, next(seeds), pearl_kwargs), P)
                    pearl_e = cur_e
                    cur, cur_e = try_step("pearl", cur, new, cur_e, False)
                    if start_e - cur_e <= tol * max(1.0, abs(start_e)):
                        break
                    # block coordinate descent has converged when PEARL made no progress and the next
                    # LS-GAP would start from the state it returned itself, over the same label set
                    # (no residual proposals, no STE refit in between): that LS-GAP cannot lower E1
                    if (not residual_proposals and not split_proposals and not ste_refit
                            and pearl_e - cur_e <= tol * max(1.0, abs(pearl_e))):
                        break
            if variant == "efm2":
                cur_e = record("E2 of EFM1 result", cur, True)
                for it in range(efm2_iterations):
                    start_e = cur_e
                    with timed("pearl"):
                        new = pearl_step(P, cur, True, n_proposals, next(seeds), pearl_kwargs)
                    cur, cur_e = try_step("pearl+potts", cur, new, cur_e, True)
                    cur, cur_e = rematch("lc-gap", cur, cur_e, True, cur.models, lambda pm: lc_gap_step(P, cur, pm))
                    if ste_refit and cur.models:
                        with timed("refits"):
                            new = ste_refit_step(P, cur)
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
            cur, cur_e = rematch("h-gap", cur, cur_e, False, props, lambda pm: h_gap_step(P, props, pm))
            for it in range(max_iterations):
                start_e = cur_e
                with timed("refits"):
                    new = ste_refit_step(P, cur, max_nfev=200)
                cur, cur_e = try_step("lm refit", cur, new, cur_e, False)
                cur, cur_e = rematch("gap", cur, cur_e, False, cur.models, lambda pm: gap_fixed_labels(P, cur, pm))
                if start_e - cur_e <= tol * max(1.0, abs(start_e)):
                    break

        # the E1 -> E2 switch adds the (non-negative) smoothness term once; within each energy the
        # trace must never increase
        if variant != "ef":
            assert_monotone(trace)
        return trace, cur

    t0 = time.perf_counter()
    init = np.zeros((0, 2), np.int64)
    if variant in ("efm1", "efm2", "ef"):
        with timed("initial_matching"):
            init = match_ratio(f1, f2, sbr) if user_init is None else user_init
            # a pair with Q = inf can only go to the outlier model: not part of M
            init = init[appearance_ok(f1.descriptors[init[:, 0]], f2.descriptors[init[:, 1]])]
        need = max(4, M.min_matches)  # a homography's 4, a fundamental matrix's 8
        if len(init) < need:
            if user_init is not None:
                raise InputError(f"initial_matches has {len(init)} pairs that pass the appearance gate "
                                 f"(of {len(user_init)}); at least {need} are needed for model {M.name!r}")
            raise InputError(f"the SBR matching (sbr={sbr}) found {len(init)} matches; at least {need} are needed "
                             f"for model {M.name!r}" + (" (raise sbr, or use variant='noinit')" if homography else
                                                         " (raise sbr)"))
    given_polished: list = []
    if given:  # polished once (deterministic), shared by every restart
        with timed("polish"):
            radii = polish_schedule(T, polish_radius * T, polish_start)
            for H in given:  # a proposal polished to within polish_radius·T of a kept one is the same plane
                H = polish_model(P, H, radii)
                if not any(median_map_distance(H, G, overlap_points(P, G)) < polish_radius * T
                           for G in given_polished):
                    given_polished.append(H)
    def polish_stage(rng):
        return polished_proposals(P, P.xy1[init[:, 0]], P.xy2[init[:, 1]], polish_samples, polish_proposals,
                                  polish_radius * T, rng, start_radius=polish_start, exclusive=polish_exclusive,
                                  sample_threshold=polish_radius * T if polish_continuation else None)

    # restart 0's polish stage (its random stream polish_stream(seed), as in the run) is also the β
    # rule's stage: with the default polish settings the rule's proposals are these, measured
    # instead of polished twice (each further restart polishes from its own stream)
    polished: list = []
    if variant in ("efm1", "efm2") and polish_proposals:
        with timed("polish"):
            polished = polish_stage(polish_stream(seed))
    if rule is not None:  # from the SBR matching just computed (efm1 / efm2 / ef), once for all restarts
        with timed("label_cost"):
            stage = {"n_samples": polish_samples, "n_keep": polish_proposals, "radius": polish_radius,
                     "start_radius": polish_start}
            if (polished and stage == SUPPORT_STAGE and polish_continuation and not polish_exclusive
                    and not max_candidates and parse_rule(rule) is not None):
                # the rule's models are exactly this call's polish stage: measured, not recomputed
                P.beta = support_label_cost(f1, f2, T, fraction=parse_rule(rule), savings=stage_savings(P, polished))
            else:
                P.beta = label_cost_rule(rule, f1, f2, T, seed=seed, matches=init if len(init) else None)
    # independent restarts from the same initial matching; the lowest final energy is kept (the
    # first of equal ones)
    trace, final, restart_energies = None, None, []
    # the user's proposals get a run of their own (the restart after the last), so the other runs
    # and hence the best of them are those of a call without proposals: the returned energy is
    # never higher than without them
    first_pearl: dict = {}  # restart -> its first PEARL state, computed while screening
    run_ids = list(range(restarts))
    if screen_runs > restarts and not proposal_run_only:
        ml0 = np.full(P.n1, -1, np.int64)
        ml0[init[:, 0]] = init[:, 1]
        start = State(ml0, np.full(P.n1, -1, np.int64), [])
        start_e = P.energy(start, False)["energy"]
        screen_e = []
        for c in range(screen_runs):  # the same first step as run(c) takes (its stream's draw 0)
            with timed("pearl"):
                st = clean_state(pearl_step(P, start, False, n_proposals, int(restart_seeds(seed, c, 1)[0]),
                                            pearl_kwargs), P)
            first_pearl[c] = st
            screen_e.append(min(start_e, P.energy(st, False)["energy"]))  # run(c) keeps the lower one
        run_ids = sorted(np.argsort(np.asarray(screen_e), kind="stable")[:restarts].tolist())
        first_pearl = {c: first_pearl[c] for c in run_ids}
    plain_runs = [] if proposal_run_only else [(r, ()) for r in run_ids]
    for r, extra in plain_runs + ([(max(restarts, screen_runs), given_polished)] if given_polished else []):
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
    models = [np.asarray(final.models[int(u)], float) for u in used]
    refined = [H.copy() for H in models]
    if final_refit > 0:
        with timed("final_refit"):
            refined = [final_homography(P, H, final_refit * T, final_fit) if homography
                       else final_fundamental(P, H, final_refit * T) for H in models]
    return EFMResult(models=models, refined_models=refined, matches=matches, labels=labels,
                     energy=float(trace[-1]["energy"]), energy_trace=trace, variant=variant,
                     initial_matches=init, timings=timings, restart_energies=restart_energies, model=M.name,
                     candidate_stats=dict(P.candidate_stats),
                     parameters={"threshold": T, "label_cost": float(P.beta), "label_cost_rule": rule,
                                 "smoothness": lam, "sbr": sbr, "n_proposals": n_proposals,
                                 "max_candidates": max_candidates, "restarts": restarts, "seed": seed,
                                 "model": M.name, "final_refit": final_refit,
                                 "final_fit": final_fit if final_refit > 0 else None,
                                 "residual_proposals": residual_proposals, "descriptor_rank": descriptor_rank,
                                 "split_proposals": split_proposals, "screen_runs": screen_runs,
                                 "tol": tol},
                     seconds=time.perf_counter() - t_call)


def assert_monotone(trace):
    seg = []
    for s in trace:
        if s["step"] == "E2 of EFM1 result":
            seg = []
        seg.append(s["energy"])
        if len(seg) > 1:
            assert seg[-1] <= seg[-2] + 1e-9 * max(1.0, abs(seg[-2])), \
                f"energy increased at step {s['step']!r}: {seg[-2]} -> {seg[-1]}"
