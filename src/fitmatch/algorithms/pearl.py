"""PEARL (Propose, Expand And Re-estimate Labels; Isack & Boykov IJCV 2012, Delong et al.)
for several homographies, minimising energy (9) of Isack & Boykov (energy (6) when the
smoothness is 0):

.. math::

    E(f, θ) = \\sum_p D_p(θ_{f_p}) + λ \\sum_{(p,q) \\in \\mathcal{N}} [f_p \\ne f_q]
              + β \\sum_h δ_h(f),

with ``D_p(θ_h)`` the symmetric transfer error (eq. 2 without Q, pixels, capped at
``cap_factor * T``), ``D_p(φ) = T`` for the outlier label φ (no label cost), and N the
Delaunay triangulation of the left points.

1. *Propose*: ``n_proposals`` homographies from random minimal samples (4 matches, DLT),
   spatially local by default (a match and 3 of its graph neighbours), degenerate
   samples rejected; plus any ``initial_models``.
2. *Expand*: α-expansion with label costs (:func:`fitmatch.engines.graphcut.alpha_expansion`)
   starting from the current labelling (all outliers at first).
3. *Re-estimate*: each used model by Levenberg–Marquardt on its matches (kept only when its
   data term does not increase); unused labels dropped. ``refit="ste"`` (default) minimises the
   summed symmetric transfer error ``Σ ||Hp − q|| + ||H⁻¹q − p||`` of the members — the data term
   itself (:func:`fitmatch.geometry.ste_refine.refine_homography_ste`); ``refit="squared"`` the
   summed squared errors (:func:`~fitmatch.problems.multi_homography.refit_homography`, the
   former behaviour). Measured in docs/efm.md ("PEARL's refit").
4. Repeat 2–3 on the used models until the energy decrease falls below ``tol``.

The energy is recorded after every step and never increases.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from fitmatch.engines.graphcut import alpha_expansion, energy_parts
from fitmatch.errors import InputError
from fitmatch.geometry.ste_refine import refine_homography_ste
from fitmatch.problems.multi_homography import (delaunay_edges, inlier_dlt_refine, refit_homography,
                                                sample_homographies, transfer_cost_matrix)
from fitmatch.validation import (as_points, check_bool, check_seed, check_work, positive_float, positive_int,
                                 same_length)

# Defaults (pixels), chosen on the AdelaideRMF homography scenes (see docs/pearl.md).
DEFAULT_THRESHOLD = 20.0
DEFAULT_LABEL_COST = 200.0
DEFAULT_SMOOTHNESS = 1.0
DEFAULT_N_PROPOSALS = 500
DEFAULT_REFIT = "ste"
_REFITS = ("ste", "squared")


@dataclass(frozen=True)
class PearlResult:
    """Result of :func:`pearl`.

    Attributes
    ----------
    models : list of ndarray (3, 3)
        Homographies src -> dst, ``H[2, 2] == 1``.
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

def _check_models(initial_models) -> list[np.ndarray]:
    if initial_models is None:
        return []
    out = []
    for k, H in enumerate(initial_models):
        M = np.array(H, dtype=np.float64, copy=True)
        if M.shape != (3, 3) or not np.all(np.isfinite(M)):
            raise InputError(f"initial_models[{k}] must be a finite 3x3 array, got shape {M.shape}")
        if abs(np.linalg.det(M)) <= 1e-12 * np.abs(M).max() ** 3:
            raise InputError(f"initial_models[{k}] is singular")
        out.append(M / M[2, 2] if abs(M[2, 2]) > 1e-12 else M / np.linalg.norm(M))
    return out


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


def pearl(src, dst, threshold: float = DEFAULT_THRESHOLD, label_cost: float = DEFAULT_LABEL_COST,
          smoothness: float = DEFAULT_SMOOTHNESS, n_proposals: int = DEFAULT_N_PROPOSALS, seed=0,
          initial_models=None, max_iterations: int = 10, neighbors=None, *, local_sampling: bool = True,
          hops: int = 3, refine_proposals: int = 2, n_refresh: int = 0, cap_factor: float = 10.0, max_sweeps: int = 10,
          tol: float = 1e-6, refit: str = DEFAULT_REFIT, refit_nfev: int = 50,
          backend: str = "numba") -> PearlResult:
    """Fit several homographies to matches by PEARL on energy (9) (energy (6) if λ = 0).

    Parameters
    ----------
    src, dst : array_like, shape (N, 2)
        Matched points in image 1 and image 2 (pixels), N >= 4, finite.
    threshold : float
        T > 0: data cost of the outlier label, in symmetric-transfer-error pixels
        (``||Hp - q|| + ||H^-1 q - p||``; about twice a one-way error). Default 20 (the
        AdelaideRMF ground-truth planes have inlier symmetric errors up to 10-20 px; its
        outliers are gross mismatches).
    label_cost : float
        β >= 0 paid per model used. Default 200 (a model must save at least β = 10 T
        of outlier cost, i.e. explain 10+ matches well).
    smoothness : float
        λ >= 0, Potts weight per Delaunay edge whose ends get different labels. Default 1.
    n_proposals : int
        Random minimal-sample proposals drawn initially. Default 500.
    seed : int, Generator or None
        Randomness (proposals and expansion order); identical seeds give identical results.
    initial_models : list of (3, 3) arrays, optional
        Added to the first label set (before the proposals).
    max_iterations : int
        Maximum expand/re-estimate rounds. Default 10.
    neighbors : array_like of int, shape (E, 2), optional
        Neighbour graph overriding the Delaunay triangulation of ``src``.
    local_sampling : bool
        Sample each proposal from a match and its graph neighbours within ``hops`` steps
        (default) rather than uniformly.
    hops : int
        Neighbourhood size for local sampling (graph steps). Default 3.
    refine_proposals : int
        Polish each random proposal by this many rounds of DLT on its matches with
        symmetric transfer error below T (:func:`~fitmatch.problems.multi_homography.inlier_dlt_refine`)
        before the first expansion; 0 keeps the raw minimal-sample models. Default 2.
    n_refresh : int
        Fresh proposals (sampled and polished like the initial ones) added to the label set
        at every iteration after the first. Default 0 (plain PEARL: later iterations only
        re-assign matches among the surviving models).
    cap_factor : float
        Model data costs are capped at ``cap_factor * T`` (keeps max-flow capacities bounded).
    max_sweeps : int
        Maximum α-expansion sweeps per expand step.
    tol : float
        Stop when an iteration lowers the energy by less than ``tol * max(1, |E|)``.
    refit : {"ste", "squared"}
        What the re-estimation step minimises over each model's members: ``"ste"`` (default) the
        summed symmetric transfer error, PEARL's data term (Levenberg–Marquardt with the analytic
        Jacobian, :func:`~fitmatch.geometry.ste_refine.refine_homography_ste`); ``"squared"`` the
        summed squared transfer errors of both images
        (:func:`~fitmatch.problems.multi_homography.refit_homography`). Either way a refit is kept
        only when the members' data term does not increase.
    refit_nfev : int
        Iteration budget of each refit (``max_nfev`` of the LM solver). Default 50.
    backend : {"numba", "ortools", "scipy"}
        Max-flow used by the engine.

    Returns
    -------
    PearlResult

    Raises
    ------
    InputError
        Fewer than 4 matches, non-finite values, mismatched shapes, T <= 0, negative costs.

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
    src = as_points(src, "src")
    dst = as_points(dst, "dst")
    same_length(src, dst, "src", "dst")
    N = len(src)
    if N < 4:
        raise InputError(f"src/dst need at least 4 matches, got {N}")
    T = positive_float(threshold, "threshold")
    beta = positive_float(label_cost, "label_cost", allow_zero=True)
    lam = positive_float(smoothness, "smoothness", allow_zero=True)
    n_prop = positive_int(n_proposals, "n_proposals", minimum=0)
    max_it = positive_int(max_iterations, "max_iterations")
    hops = positive_int(hops, "hops")
    if refit not in _REFITS:
        raise InputError(f"refit must be one of {_REFITS}, got {refit!r}")
    nfev = positive_int(refit_nfev, "refit_nfev")
    cap = positive_float(cap_factor, "cap_factor") * T
    if cap < T:
        raise InputError(f"cap_factor must be >= 1, got {cap_factor!r}")
    models0 = _check_models(initial_models)
    if n_prop == 0 and not models0:
        raise InputError("n_proposals is 0 and no initial_models were given")
    tol = positive_float(tol, "tol", allow_zero=True)
    local_sampling = check_bool(local_sampling, "local_sampling")
    max_sweeps = positive_int(max_sweeps, "max_sweeps")
    positive_int(refine_proposals, "refine_proposals", minimum=0)
    positive_int(n_refresh, "n_refresh", minimum=0)
    check_work(float(N) * (n_prop + len(models0) + 1), MAX_COST_ENTRIES,
               "the data-cost matrix size len(src) x (n_proposals + len(initial_models) + 1)",
               "lower n_proposals")
    if isinstance(seed, np.random.Generator):
        rng = seed
    else:
        rng = np.random.default_rng(None if seed is None else check_seed(seed))
    edges = delaunay_edges(src) if neighbors is None else _check_neighbors(neighbors, N)
    w = np.full(len(edges), lam)

    t0 = time.perf_counter()
    proposals = sample_homographies(src, dst, n_prop, rng, edges=edges, local=local_sampling, hops=hops)
    rounds = positive_int(refine_proposals, "refine_proposals", minimum=0)
    if rounds:
        proposals = inlier_dlt_refine(proposals, src, dst, T, iterations=rounds)
    models = models0 + proposals
    n_generated = len(models) - len(models0)
    if not models:
        raise InputError("no non-degenerate minimal sample found in src/dst")

    def costs(ms):
        D = np.empty((N, len(ms) + 1))
        D[:, :-1] = transfer_cost_matrix(ms, src, dst, cap=cap)
        D[:, -1] = T
        h = np.r_[np.full(len(ms), beta), 0.0]
        return D, h

    D, h = costs(models)
    labels = np.full(N, len(models), dtype=np.int64)  # all outliers
    parts = energy_parts(D, h, edges, w, labels)
    trace, steps, times = [parts], ["init"], [time.perf_counter() - t0]
    E = sum(parts)
    it = 0
    n_ref = positive_int(n_refresh, "n_refresh", minimum=0)
    for it in range(1, max_it + 1):
        E_start = E
        if it > 1 and n_ref:
            fresh = sample_homographies(src, dst, n_ref, rng, edges=edges, local=local_sampling, hops=hops)
            if rounds:
                fresh = inlier_dlt_refine(fresh, src, dst, T, iterations=rounds)
            if fresh:
                n_generated += len(fresh)
                outlier_before = labels == len(models)
                models = models + fresh
                labels = np.where(outlier_before, len(models), labels)
                D, h = costs(models)
        order = rng.permutation(len(models) + 1)
        res = alpha_expansion(D, h, edges, w, init_labels=labels, max_sweeps=max_sweeps, backend=backend,
                              label_order=order, check=False)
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
            if refit == "ste":
                H2 = refine_homography_ste(H, src[members], dst[members], max_nfev=nfev)
            else:
                H2 = refit_homography(H, src[members], dst[members], max_nfev=nfev)
            old = D[members, k].sum()
            new = transfer_cost_matrix([H2], src[members], dst[members], cap=cap).sum()
            new_models.append(H2 if new <= old else H)
        remap = np.full(len(models) + 1, -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        remap[len(models)] = len(used)
        labels = remap[labels]
        models = new_models
        D, h = costs(models)
        parts = energy_parts(D, h, edges, w, labels)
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
    return PearlResult(models=[np.array(H) for H in models], labels=out_labels, energy=float(E),
                       energy_trace=tr, steps=steps, times=np.asarray(times), n_iterations=it,
                       n_proposals=n_generated, edges=edges)
