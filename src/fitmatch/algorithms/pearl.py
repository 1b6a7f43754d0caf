"""PEARL (Propose, Expand And Re-estimate Labels; Isack & Boykov IJCV 2012, Delong et al.)
for several models of one class (:mod:`fitmatch.models`: homographies, fundamental matrices),
minimising energy (9) of Isack & Boykov (energy (6) when the smoothness is 0):

.. math::

    E(f, θ) = \\sum_p D_p(θ_{f_p}) + λ \\sum_{(p,q) \\in \\mathcal{N}} c(f_p, f_q) [f_p \\ne f_q]
              + β \\sum_h δ_h(f),

with ``D_p(θ_h)`` the model class's cost in pixels (homography: symmetric transfer error, eq. 2
without Q; fundamental matrix: Sampson distance), capped at ``cap_factor * T``, ``D_p(φ) = T``
for the outlier label φ (no label cost), N the Delaunay triangulation of the left points, and
``c = 1`` between two models, ``c = outlier_smoothness`` (in [0.5, 1]) between a model and φ.

1. *Propose*: ``n_proposals`` models from random minimal samples (the model's minimal solver:
   4-point DLT, 7-point F), spatially local by default (a match and its graph neighbours),
   degenerate samples rejected, each polished by inlier least squares; plus any
   ``initial_models``.
2. *Expand*: α-expansion with label costs (:func:`fitmatch.engines.graphcut.alpha_expansion`)
   starting from the current labelling (all outliers at first).
3. *Re-estimate*: each used model by the model's refinement on its matches (Levenberg–Marquardt
   on the summed data term; kept only when its data term does not increase); unused labels
   dropped.
4. Repeat 2–3 on the used models until the energy decrease falls below ``tol``.
5. *Restart* (``restarts`` times; none by default): steps 2–4 again from all
   outliers, on the models found plus proposals drawn from their labelling
   (:func:`fitmatch.models.base.label_proposals`: samples from each model's matches, from the
   union of two models' matches, merges by re-estimation, local samples seeded at outliers);
   the result is kept when its energy is lower. A restart escapes minima that one expansion
   cannot leave (two models of one motion whose merge also needs some matches to become
   outliers).
6. *Consensus* (``consensus_runs`` R > 1; fundamental matrices by default, R = 5): steps 1–5 R
   times with independent random streams, then the labelling the runs agree on
   (:mod:`fitmatch.algorithms.pearl_consensus`): the medoid run names the classes, each match
   takes the class most runs give it, each model is re-estimated on its class.

The energy is recorded after every step and never increases within a run (the consensus row of
step 6 is the energy of the voted labelling, which may lie above the runs' energies). For model classes that can translate
their models (homographies, fundamental matrices: :meth:`fitmatch.models.base.Model.translated`)
everything runs in coordinates centred on each image's centroid rounded to whole pixels (models
are returned in the caller's coordinates), so a translation of the input changes nothing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from fitmatch.algorithms.pearl_consensus import consensus_fit, refit_labelling
from fitmatch.engines.graphcut import alpha_expansion, energy_parts
from fitmatch.errors import InputError
from fitmatch.models import get_model
from fitmatch.geometry.graph import neighbour_lists
from fitmatch.models.base import Model, label_proposals, sample_models, sampling_neighbours
from fitmatch.models.homography import REFITS, HomographyModel
from fitmatch.results import Result
from fitmatch.validation import (as_points, check_bool, check_seed, check_work, positive_float, positive_int,
                                 same_length)

# the homography defaults (pixels of symmetric transfer error), see HomographyModel
DEFAULT_THRESHOLD = HomographyModel.threshold
DEFAULT_LABEL_COST = HomographyModel.label_cost
DEFAULT_SMOOTHNESS = HomographyModel.smoothness
DEFAULT_N_PROPOSALS = HomographyModel.n_proposals
DEFAULT_REFIT = "ste"


@dataclass(frozen=True)
class PearlResult(Result):
    """Result of :func:`pearl`.

    Attributes
    ----------
    models : list of ndarray (3, 3)
        Homographies src -> dst (``H[2, 2] == 1``), or fundamental matrices with
        ``dst^T F src = 0`` (rank 2, unit Frobenius norm).
    labels : ndarray of int64, shape (N,)
        Index into ``models`` for each match, -1 for the outlier label.
    energy : float
        Final energy ``data + smooth + label``.
    energy_trace : ndarray, shape (S, 3)
        (data, smooth, label) parts after every step (``steps`` names them).
    steps : list of str
        ``"init"``, then ``"expand"`` / ``"refit"`` alternately.
    times : ndarray, shape (S,)
        Seconds since the start at each step.
    n_iterations : int
        Expand/re-estimate rounds performed.
    n_proposals : int
        Proposals actually generated (degenerate samples excluded).
    edges : ndarray (E, 2)
        The neighbour graph used.
    model : str
        Name of the model class fitted.
    seconds : float
        Wall-clock seconds of the call (as ``KSlackResult.seconds`` and ``EFMResult.seconds``).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.datasets.synthetic import planted_motions
    >>> src, dst, truth, Fs = planted_motions(seed=0, n_motions=2, per_motion=40, n_outliers=10)
    >>> res = pearl(src, dst, model="fundamental", n_proposals=100, seed=0)
    >>> len(res.models), res.labels.dtype.name, res.labels.shape, res.model
    (2, 'int64', (90,), 'fundamental')
    >>> [int(np.linalg.matrix_rank(F, tol=1e-9)) for F in res.models]
    [2, 2]
    >>> res.energy == res.data + res.smooth + res.label, res.seconds > 0
    (True, True)
    """

    models: list
    labels: np.ndarray
    energy: float
    energy_trace: np.ndarray = field(repr=False)
    steps: list = field(repr=False)
    times: np.ndarray = field(repr=False)
    n_iterations: int = 0
    n_proposals: int = 0
    edges: np.ndarray = field(default=None, repr=False)
    model: str = "homography"
    seconds: float = 0.0

    @property
    def data(self) -> float:
        return float(self.energy_trace[-1, 0])

    @property
    def smooth(self) -> float:
        return float(self.energy_trace[-1, 1])

    @property
    def label(self) -> float:
        return float(self.energy_trace[-1, 2])


#: Largest data-cost matrix (entries, float64) :func:`pearl` builds: 0.8 GB.
MAX_COST_ENTRIES = 1e8


def _check_models(model, initial_models) -> list[np.ndarray]:
    if initial_models is None:
        return []
    if isinstance(initial_models, np.ndarray) and initial_models.ndim != 3:
        raise InputError(f"initial_models must be a list of (3, 3) arrays (or a (k, 3, 3) array), got an array of "
                         f"shape {initial_models.shape}")
    return [model.check(H, f"initial_models[{k}]") for k, H in enumerate(initial_models)]


def _centre(points: np.ndarray) -> np.ndarray:
    """The centroid of ``points`` rounded to whole pixels."""
    return np.floor(points.mean(axis=0) + 0.5)


def _check_neighbors(neighbors, n: int) -> np.ndarray:
    e = np.array(neighbors, copy=True)
    if e.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if e.ndim != 2 or e.shape[1] != 2 or not np.issubdtype(e.dtype, np.integer):
        raise InputError(f"neighbors must be an integer (E, 2) array, got shape {e.shape} dtype {e.dtype}")
    if e.min() < 0 or e.max() >= n:
        raise InputError(f"neighbors must index matches 0..{n - 1}, got range {e.min()}..{e.max()}")
    e = np.sort(e.astype(np.int64), axis=1)
    e = np.unique(e, axis=0)
    return e[e[:, 0] != e[:, 1]]


def _accepted(M, model) -> bool:
    try:
        M.check(model, "model")
    except InputError:
        return False
    return True


def pearl(src, dst, threshold: float | None = None, label_cost: float | None = None,
          smoothness: float | None = None, n_proposals: int | None = None, seed=0,
          initial_models=None, max_iterations: int = 10, neighbors=None, *, model="homography",
          local_sampling: bool = True, hops: int | None = None, refine_proposals: int = 2, polish_radius: float | None = None,
          n_refresh: int = 0,
          cap_factor: float = 10.0, max_sweeps: int = 10, tol: float = 1e-6, refit: str | None = None,
          refit_nfev: int | None = None, backend: str = "bk", restarts: int | None = None,
          split_proposals: int | None = None, outlier_smoothness: float | None = None,
          consensus_runs: int | None = None) -> PearlResult:
    """Fit several models (homographies or fundamental matrices) to matches by PEARL on energy (9)
    (energy (6) if λ = 0).

    Parameters
    ----------
    src, dst : array_like, shape (N, 2)
        Matched points in image 1 and image 2 (pixels), finite; N >= 4 for homographies,
        N >= 8 for fundamental matrices.
    threshold : float, optional
        T > 0: the data cost of the outlier label, in the model's cost unit (pixels). Default
        per model class: homography 20 px of symmetric transfer error
        ``||Hp - q|| + ||H^-1 q - p||`` (about twice a one-way error); fundamental 5 px of
        Sampson distance.
    label_cost : float, optional
        β >= 0 paid per model used. Default: homography 200 (10·T), fundamental 40 (8·T).
    smoothness : float, optional
        λ >= 0, Potts weight per Delaunay edge whose ends get different labels (two models; see
        ``outlier_smoothness`` for a model and the outlier label). Default 1 for both.
    n_proposals : int, optional
        Random minimal-sample proposals drawn initially (per run). Default per model class:
        homography 300, fundamental 200.
        T, β and λ defaults were chosen by leave-one-scene-out cross-validation on the shipped
        AdelaideRMF-H and -F scenes (docs/guide/multi-model.md).
    seed : int, Generator or None
        Randomness (proposals and expansion order); identical seeds give identical results.
    initial_models : list of (3, 3) arrays, optional
        Added to the first label set (before the proposals); checked by the model class
        (invertible homographies; rank >= 2 matrices, projected to rank 2, for F).
    max_iterations : int
        Maximum expand/re-estimate rounds. Default 10.
    neighbors : array_like of int, shape (E, 2), optional
        Neighbour graph overriding the Delaunay triangulation of ``src``.
    model : {"homography", "fundamental"} or fitmatch.models.base.Model
        The model class (:mod:`fitmatch.models`). Default ``"homography"``.
    local_sampling : bool
        Sample each proposal from a match and its graph neighbours within ``hops`` steps
        (default) rather than uniformly.
    hops : int, optional
        Neighbourhood size for local sampling (graph steps). Default per model class: 3.
    refine_proposals : int
        Polish each random proposal by this many rounds of linear least squares on its matches
        with cost below ``polish_radius * T`` (the model's ``polish``: inlier DLT for H, inlier
        8-point for F) before the first expansion; 0 keeps the raw minimal-sample models. Default 2.
    polish_radius : float, optional
        The inlier threshold of that polish as a multiple of T. Default per model class: 1.
    n_refresh : int
        Fresh proposals (sampled and polished like the initial ones) added to the label set
        at every iteration after the first. Default 0.
    cap_factor : float
        Model data costs are capped at ``cap_factor * T`` (keeps max-flow capacities bounded).
    max_sweeps : int
        Maximum α-expansion sweeps per expand step.
    tol : float
        Stop when an iteration lowers the energy by less than ``tol * max(1, |E|)``.
    refit : {"ste", "squared"}, optional
        Homographies only: what the re-estimation minimises over each model's members,
        ``"ste"`` (default) the summed symmetric transfer error (the data term), ``"squared"``
        the summed squared transfer errors (:class:`~fitmatch.models.homography.HomographyModel`).
        Fundamental matrices are re-estimated on the summed Sampson distance. A refit is kept
        only when the members' data term does not increase.
    refit_nfev : int, optional
        Iteration budget of each refit (at most ``2 · refit_nfev`` evaluations). Default per model
        class: homography 5 (chosen by leave-one-scene-out cross-validation on AdelaideRMF-H),
        fundamental 50.
    backend : {"bk", "numba", "dinic", "ortools", "scipy"}
        Max-flow used by the engine (:func:`fitmatch.engines.graphcut.alpha_expansion`). Default
        ``"bk"`` (Boykov–Kolmogorov); every backend computes a minimum cut.
    restarts : int, optional
        Restarts from the labelling's proposals (step 5 above); each appends one ``"restart"``
        step to the trace with the energy kept. Default per model class: 0 for both.
    split_proposals : int, optional
        Split samples per model added to each restart's proposals: minimal samples seeded at a
        match of the model, the other matches among its graph neighbours (``hops``) with the
        same label, so a second motion absorbed by one model can be proposed on its own.
        Default per model class: homography 0 (it does not restart), fundamental 10 (chosen by
        leave-one-scene-out cross-validation on AdelaideRMF-F, docs/guide/multi-model.md).
    outlier_smoothness : float, optional
        Factor in [0.5, 1] on the Potts weight of an edge between a model's match and an
        outlier (an edge between two models costs λ, between a model and the outlier label
        ``outlier_smoothness · λ``; the bounds keep the term a metric). Default 1 (plain Potts)
        for both classes; measured on AdelaideRMF-F in docs/guide/multi-model.md.
    consensus_runs : int, optional
        R >= 1: R independent runs (random streams from ``seed``,
        :func:`fitmatch.algorithms.pearl_consensus.run_seeds`); the medoid run, whose labelling
        agrees most with the other runs' (:func:`fitmatch.engines.consensus.medoid`), names the
        classes, each match takes the class most runs give it
        (:func:`fitmatch.engines.consensus.vote`) and each class's model is re-estimated on its
        matches; the energy of that labelling is the result's, after a last ``"consensus"`` trace
        row (which may lie above the runs' energies). R times the work of one run. Default per
        model class: homography 1, fundamental 5 (with ``n_proposals`` 200 and no restarts,
        chosen by leave-one-scene-out cross-validation on AdelaideRMF-F,
        docs/guide/multi-model.md).
    Returns
    -------
    PearlResult

    Raises
    ------
    InputError
        Too few matches for the model class, non-finite values, mismatched shapes, T <= 0,
        negative costs, an unknown model name.

    Examples
    --------
    Two planes (translations) and a few gross outliers:

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> a, b = rng.uniform(0, 100, (30, 2)), rng.uniform(200, 300, (30, 2))
    >>> src = np.vstack([a, b, rng.uniform(0, 300, (8, 2))])
    >>> dst = np.vstack([a + 10, b - 20, rng.uniform(0, 300, (8, 2))])
    >>> res = pearl(src, dst, threshold=4.0, label_cost=20.0, smoothness=1.0, n_proposals=30, seed=1)
    >>> len(res.models)
    2
    >>> bool(np.all(np.diff(res.energy_trace.sum(axis=1)) <= 1e-9))
    True
    """
    t_call = time.perf_counter()
    src = as_points(src, "src")
    dst = as_points(dst, "dst")
    same_length(src, dst, "src", "dst")
    M = get_model(model)
    n_runs = positive_int(M.consensus_runs if consensus_runs is None else consensus_runs, "consensus_runs")
    if refit is not None:
        if refit not in REFITS:
            raise InputError(f"refit must be one of {REFITS}, got {refit!r}")
        if not isinstance(M, HomographyModel):
            raise InputError(f"refit applies to model='homography' only, got model {M.name!r}")
        if refit != M.refit:
            M = HomographyModel(refit=refit, min_area=M.min_area)
    N = len(src)
    if N < M.min_matches:
        raise InputError(f"src/dst need at least {M.min_matches} matches for model {M.name!r}, got {N}")
    T = positive_float(M.threshold if threshold is None else threshold, "threshold")
    beta = positive_float(M.label_cost if label_cost is None else label_cost, "label_cost", allow_zero=True)
    lam = positive_float(M.smoothness if smoothness is None else smoothness, "smoothness", allow_zero=True)
    n_prop = positive_int(M.n_proposals if n_proposals is None else n_proposals, "n_proposals", minimum=0)
    max_it = positive_int(max_iterations, "max_iterations")
    hops = positive_int(M.hops if hops is None else hops, "hops")
    polish_T = positive_float(M.polish_radius if polish_radius is None else polish_radius, "polish_radius") * T
    nfev = positive_int(M.refit_nfev if refit_nfev is None else refit_nfev, "refit_nfev")
    out_smooth = positive_float(M.outlier_smoothness if outlier_smoothness is None else outlier_smoothness,
                                "outlier_smoothness")
    if not 0.5 <= out_smooth <= 1.0:
        raise InputError(f"outlier_smoothness must lie in [0.5, 1], got {outlier_smoothness!r}")
    cap = positive_float(cap_factor, "cap_factor") * T
    if cap < T:
        raise InputError(f"cap_factor must be >= 1, got {cap_factor!r}")
    models0 = _check_models(M, initial_models)
    # fit in coordinates centred on whole pixels: a translation of the input changes nothing
    # (bit for bit when the translated coordinates are exact), whatever the offset
    c1 = c2 = None
    if type(M).translated is not Model.translated:
        c1, c2 = _centre(src), _centre(dst)
        src, dst = src - c1, dst - c2
        models0 = [M.translated(H, c1, c2) for H in models0]
    tol = positive_float(tol, "tol", allow_zero=True)
    local_sampling = check_bool(local_sampling, "local_sampling")
    max_sweeps = positive_int(max_sweeps, "max_sweeps")
    positive_int(refine_proposals, "refine_proposals", minimum=0)
    positive_int(n_refresh, "n_refresh", minimum=0)
    n_restarts = positive_int(M.restarts if restarts is None else restarts, "restarts", minimum=0)
    n_split = positive_int(M.split_proposals if split_proposals is None else split_proposals, "split_proposals",
                           minimum=0)
    if n_prop == 0 and not models0:
        raise InputError("n_proposals is 0 and no initial_models were given")
    check_work(float(N) * (n_prop + len(models0) + 1), MAX_COST_ENTRIES,
               "the data-cost matrix size len(src) x (n_proposals + len(initial_models) + 1)",
               "lower n_proposals")
    if isinstance(seed, np.random.Generator):
        rng = seed
    else:
        rng = np.random.default_rng(None if seed is None else check_seed(seed))
    edges = M.neighbourhood(src, dst) if neighbors is None else _check_neighbors(neighbors, N)
    w = np.full(len(edges), lam)

    def costs(ms):
        D = np.empty((N, len(ms) + 1))
        D[:, :-1] = M.costs(ms, src, dst, cap=cap)
        D[:, -1] = T
        h = np.r_[np.full(len(ms), beta), 0.0]
        return D, h

    def potts_factors(L):   # per label (models, then the outlier label); None: plain Potts
        return None if out_smooth == 1.0 else np.r_[np.ones(L), out_smooth]

    # the local-sampling neighbour lists and the restarts' neighbour lists depend on the graph
    # only: built once and shared by the consensus runs
    sampling_nbrs = (sampling_neighbours(M, N, edges, hops) if local_sampling and len(edges) and (n_prop or n_refresh)
                     else None)
    nbrs = neighbour_lists(N, edges, hops) if n_restarts else None

    def run(rng, models0):
        """Steps 1-5 from the random stream ``rng`` in the centred coordinates."""
        t0 = time.perf_counter()
        rounds = positive_int(refine_proposals, "refine_proposals", minimum=0)

        def propose(n):
            props = sample_models(M, src, dst, n, rng, edges=edges, local=local_sampling, hops=hops,
                                  neighbours=sampling_nbrs)
            return M.polish(props, src, dst, polish_T, iterations=rounds) if (rounds and props) else props

        models = models0 + propose(n_prop)
        n_generated = len(models) - len(models0)
        if not models:
            raise InputError("no non-degenerate minimal sample found in src/dst")

        D, h = costs(models)
        labels = np.full(N, len(models), dtype=np.int64)  # all outliers
        parts = energy_parts(D, h, edges, w, labels, potts_factors(len(models)))
        trace, steps, times = [parts], ["init"], [time.perf_counter() - t0]
        E = sum(parts)
        it = 0
        n_ref = positive_int(n_refresh, "n_refresh", minimum=0)
        unchanged = set()  # (model, members) whose refit returned the model itself
        for it in range(1, max_it + 1):
            E_start = E
            if it > 1 and n_ref:
                fresh = propose(n_ref)
                if fresh:
                    n_generated += len(fresh)
                    outlier_before = labels == len(models)
                    models = models + fresh
                    labels = np.where(outlier_before, len(models), labels)
                    D, h = costs(models)
            order = rng.permutation(len(models) + 1)
            res = alpha_expansion(D, h, edges, w, init_labels=labels, max_sweeps=max_sweeps, backend=backend,
                                  label_order=order, check=False, label_weights=potts_factors(len(models)))
            labels = res.labels
            parts = (res.data, res.smooth, res.label)
            if res.energy > E + 1e-9 * max(1.0, abs(E)):  # pragma: no cover - the engine guarantees this
                raise AssertionError(f"PEARL expansion raised the energy from {E} to {res.energy}")
            E = res.energy
            trace.append(parts), steps.append("expand"), times.append(time.perf_counter() - t0)
            # keep used models, re-estimate them
            used = np.unique(labels[labels < len(models)])
            new_models = []
            for k in used:
                members = labels == k
                H = models[k]
                # a refit is a function of the model and its members: one that left the model
                # unchanged leaves it unchanged again while the members stay the same
                key = (H.tobytes(), members.tobytes())
                if key in unchanged:
                    new_models.append(H)
                    continue
                H2 = M.refine(H, src[members], dst[members], max_nfev=nfev)
                old = D[members, k].sum()
                new = M.costs([H2], src[members], dst[members], cap=cap).sum()
                keep = H2 if new <= old else H
                if keep is H or np.array_equal(keep, H):
                    unchanged.add(key)
                new_models.append(keep)
            remap = np.full(len(models) + 1, -1, dtype=np.int64)
            remap[used] = np.arange(len(used))
            remap[len(models)] = len(used)
            labels = remap[labels]
            models = new_models
            D, h = costs(models)
            parts = energy_parts(D, h, edges, w, labels, potts_factors(len(models)))
            E_new = sum(parts)
            if E_new > E + 1e-9 * max(1.0, abs(E)):  # pragma: no cover - refits are kept only if not worse
                raise AssertionError(f"PEARL re-estimation raised the energy from {E} to {E_new}")
            E = E_new
            trace.append(parts), steps.append("refit"), times.append(time.perf_counter() - t0)
            if E_start - E <= tol * max(1.0, abs(E)):
                break
        out_labels = labels.copy()
        out_labels[out_labels == len(models)] = -1
        tr = np.asarray(trace, dtype=np.float64)
        if np.any(np.diff(tr.sum(axis=1)) > 1e-9 * max(1.0, abs(tr[0].sum()))):  # pragma: no cover
            raise AssertionError("PEARL energy trace is not monotone")
        result = PearlResult(models=[np.array(H) for H in models], labels=out_labels, energy=float(E),
                             energy_trace=tr, steps=steps, times=np.asarray(times), n_iterations=it,
                             n_proposals=n_generated, edges=edges, model=M.name)
        if n_restarts:
            trace, steps, times = list(tr), list(steps), list(times)
            n_it = it
            for _ in range(n_restarts):
                fresh = label_proposals(M, src, dst, result.labels, result.models, rng, T, polish_T, nbrs,
                                        iterations=rounds, n_split=n_split)
                # the restart's label set: models the class accepts as initial models (far from the
                # origin an uncentred class's models can be numerically rank-deficient: left out)
                start = [m for m in result.models + fresh if _accepted(M, m)]
                if not start:
                    break
                n_generated += len(fresh)
                r = pearl(src, dst, T, beta, lam, 0, rng, start, max_it, edges, model=M,
                          local_sampling=local_sampling, hops=hops, refine_proposals=rounds, polish_radius=polish_T / T,
                          n_refresh=n_ref, cap_factor=cap / T, max_sweeps=max_sweeps, tol=tol, refit_nfev=nfev,
                          backend=backend, restarts=0, outlier_smoothness=out_smooth, consensus_runs=1)
                n_it += r.n_iterations
                if r.energy < result.energy:
                    result = r
                trace.append(result.energy_trace[-1]), steps.append("restart"), times.append(time.perf_counter() - t0)
            result = PearlResult(models=result.models, labels=result.labels, energy=result.energy,
                                 energy_trace=np.asarray(trace), steps=steps, times=np.asarray(times), n_iterations=n_it,
                                 n_proposals=n_generated, edges=edges, model=M.name)
        return result

    if n_runs > 1:   # independent runs, their consensus labelling (algorithms/pearl_consensus.py)
        def settle(ms, lab):
            ms, lab = refit_labelling(M, src, dst, ms, lab, cap, nfev)
            D, h = costs(ms)
            parts = energy_parts(D, h, edges, w, np.where(lab < 0, len(ms), lab), potts_factors(len(ms)))
            return (ms if c1 is None else [np.array(M.translated(H, -c1, -c2)) for H in ms]), lab, parts

        def fit(g):
            # each run fits the centred coordinates with the graph and the neighbour lists built
            # once; like a fit called on those coordinates it takes the initial models through
            # the class's check and the (zero) translation to their centre, and its models
            # through the translation back
            m0 = _check_models(M, models0)
            if c1 is None:
                return run(g, m0)
            z1, z2 = _centre(src), _centre(dst)
            r = run(g, [M.translated(H, z1, z2) for H in m0])
            return replace(r, models=[np.array(M.translated(H, -z1, -z2)) for H in r.models])

        return consensus_fit(fit, seed, n_runs, settle)

    result = run(rng, models0)
    if c1 is not None:   # back to the caller's coordinates (restarts ran in the centred ones)
        result = replace(result, models=[np.array(M.translated(H, -c1, -c2)) for H in result.models])
    return replace(result, seconds=time.perf_counter() - t_call)
