"""The model protocol that multi-model fitting (PEARL, EFM) sees a model class through.

A model class is a subclass of :class:`Model`: the size of its minimal sample, a batched minimal
solver, a batched cost matrix in pixels, a refinement from inliers, a batched inlier polish of
proposals, a check of user-given models and the neighbour graph used for local sampling. The
algorithms call nothing else, so a new model class is one module under ``fitmatch.models`` and
one entry in :data:`fitmatch.models.MODELS`.

Every model is a 3x3 array that maps (homography) or relates (fundamental matrix) points of
image 1 (``src``) and image 2 (``dst``), in pixels, OpenCV's convention.

EFM hooks. EFM (:func:`fitmatch.efm`) additionally needs, per model, the candidate pairs
``(i, j)`` of left and right features whose cost is below a threshold, and the cost of given
pairs (appearance penalty added by EFM). They belong here as two further methods,
``candidates(models, xy1, xy2, threshold)`` and ``pair_costs(model, xy1, xy2, i, j)``; the
homography versions are :func:`fitmatch.algorithms.efm_candidates.model_candidates` and
:func:`~fitmatch.algorithms.efm_candidates.pair_costs` today.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numba import njit

from fitmatch.geometry.graph import delaunay_edges, neighbour_csr, neighbour_lists
from fitmatch.models.sampling import draw_minimal_samples, draw_pool_samples, draw_seeded_samples, lists_to_csr


class Model(ABC):
    """A geometric model class for multi-model fitting.

    Attributes (class level)
    ------------------------
    name : str
        The name :func:`fitmatch.pearl` accepts for it (``model="homography"``).
    sample_size : int
        Matches per minimal sample.
    min_matches : int
        Fewest matches a fit needs (the entry points raise ``InputError`` below it).
    threshold, label_cost, smoothness : float
        PEARL's defaults for this class: the outlier cost T (in the units of :meth:`costs`,
        pixels), the cost β of each model used, the Potts weight λ per neighbour edge.
    n_proposals : int
        PEARL's default number of minimal-sample proposals.
    hops : int
        PEARL's default neighbourhood (graph steps) of local sampling.
    polish_radius : float
        PEARL's default inlier threshold of the proposal polish, as a multiple of T.
    restarts : int
        PEARL's default number of restarts from proposals drawn from the labelling found
        (:func:`label_proposals`).
    split_proposals : int
        PEARL's default number of split samples per model in each restart's proposals
        (:func:`label_proposals`'s ``n_split``).
    refit_nfev : int
        PEARL's default iteration budget of each re-estimation (:meth:`refine`'s ``max_nfev``).
    outlier_smoothness : float
        PEARL's default factor in [0.5, 1] on λ for an edge between a model's match and an outlier.
    consensus_runs : int
        PEARL's default number of independent runs whose medoid labelling is returned.
    compiled_sampling : bool
        The class solves samples given by index (:meth:`solve_samples`) in one compiled pass;
        :func:`sample_models` then draws every sample's indices from one block of uniform
        numbers (a different random stream from the per-sample draws used otherwise).
    """

    name: str = ""
    sample_size: int = 0
    min_matches: int = 0
    threshold: float = 1.0
    label_cost: float = 0.0
    smoothness: float = 0.0
    n_proposals: int = 500
    hops: int = 3
    polish_radius: float = 1.0
    restarts: int = 0
    split_proposals: int = 0
    refit_nfev: int = 50
    outlier_smoothness: float = 1.0
    consensus_runs: int = 1
    compiled_sampling: bool = False

    @abstractmethod
    def solve_minimal(self, src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Models of K minimal samples at once.

        Parameters
        ----------
        src, dst : ndarray (K, sample_size, 2)

        Returns
        -------
        models : ndarray (M, 3, 3)
            Every valid model of every sample (none for a degenerate sample, several when the
            solver has several solutions), grouped by sample in sample order.
        sample : ndarray (M,) int
            The sample each model comes from (non-decreasing).
        """

    def solve_samples(self, src: np.ndarray, dst: np.ndarray, idx: np.ndarray, n_max: int) -> list:
        """The models of the samples ``src[idx]``, ``dst[idx]`` (idx (K, sample_size)) in sample
        order, at most ``n_max`` (the first ones found)."""
        models, _ = self.solve_minimal(src[idx], dst[idx])
        return list(models[:n_max])

    @abstractmethod
    def costs(self, models, src: np.ndarray, dst: np.ndarray, cap: float = np.inf) -> np.ndarray:
        """Cost (pixels) of every match under every model, ``min(cost, cap)``, shape (N, L).
        Non-finite costs become ``cap``."""

    @abstractmethod
    def refine(self, model: np.ndarray, src: np.ndarray, dst: np.ndarray, max_nfev: int = 50) -> np.ndarray:
        """The model re-estimated from its inliers ``src -> dst`` (a local optimiser started at
        ``model``); ``model`` itself when there are too few matches or the optimiser fails. The
        caller decides whether to keep it."""

    @abstractmethod
    def polish(self, models, src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int = 2) -> list:
        """Every model re-fitted (linear least squares) on the matches whose cost is below
        ``threshold``, ``iterations`` times; a refit with fewer inliers is not taken (LO-RANSAC's
        inner step for proposals)."""

    @abstractmethod
    def check(self, model, name: str) -> np.ndarray:
        """A user-given model as a normalised 3x3 float array; ``InputError`` naming ``name`` if
        it is not a valid model of this class."""

    def translated(self, model: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
        """``model`` expressed in the coordinates ``src - t1``, ``dst - t2`` (the same relation
        between the same points), normalised as this class returns models. PEARL fits in
        coordinates centred this way, so that a translation of the input changes nothing; a class
        without it is fitted in the caller's coordinates."""
        raise NotImplementedError(f"model class {self.name!r} has no translation of its models")

    def candidates(self, model: np.ndarray, xy1: np.ndarray, xy2: np.ndarray, threshold: float
                   ) -> tuple[np.ndarray, np.ndarray]:
        """EFM hook: index pairs ``(i, j)`` of points ``xy1[i]``, ``xy2[j]`` that include every pair
        whose cost under ``model`` is below ``threshold`` (a superset; the caller computes the
        exact cost), found without testing all pairs."""
        raise NotImplementedError(f"model class {self.name!r} has no candidate search for EFM")

    def neighbourhood(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """The neighbour graph (E, 2) of the matches (Potts term, local sampling): the Delaunay
        triangulation of ``src``."""
        return delaunay_edges(src)


def sample_models(model: Model, src: np.ndarray, dst: np.ndarray, n: int, rng: np.random.Generator,
                  edges: np.ndarray | None = None, local: bool = True, hops: int = 3,
                  max_tries_factor: int = 20, neighbours: tuple | None = None) -> list[np.ndarray]:
    """Up to ``n`` proposals of ``model`` from random minimal samples of the matches.

    Parameters
    ----------
    model : Model
    src, dst : ndarray (N, 2)
    n : int
        Number of proposals wanted.
    rng : numpy Generator
    edges : ndarray (E, 2), optional
        Neighbour graph for local sampling.
    local : bool
        True: a random match plus ``sample_size - 1`` distinct matches within ``hops`` graph
        steps of it (a NAPSAC-like spatially local sample); sites with too few such neighbours
        fall back to uniform sampling. False: distinct matches uniformly at random. For a class
        with ``compiled_sampling`` (homographies) every sample's indices come from one row of
        uniform numbers (:func:`draw_samples`) and the samples are solved in one compiled pass
        (:meth:`Model.solve_samples`); otherwise the samples are those of a loop of
        ``rng.integers`` and ``rng.choice(..., replace=False)`` calls
        (:func:`fitmatch.models.sampling.draw_minimal_samples`, compiled).
    hops : int
    max_tries_factor : int
        At most ``n * max_tries_factor`` samples are drawn (degenerate ones give no model), so
        fewer than ``n`` proposals may come back on degenerate data.
    neighbours : tuple of ndarray, optional
        ``sampling_neighbours(model, N, edges, hops)`` computed beforehand (callers that sample
        the same graph many times build it once); by default built here.

    Returns
    -------
    list of (3, 3) ndarrays, in the order the samples were drawn
    """
    N = len(src)
    s = model.sample_size
    out: list[np.ndarray] = []
    if N < s or n <= 0:
        return out
    use_nbrs = local and edges is not None and len(edges)
    if use_nbrs and neighbours is None:
        neighbours = sampling_neighbours(model, N, edges, hops)
    if model.compiled_sampling:
        ptr, nb = neighbours if use_nbrs else (np.zeros(N + 1, np.int64), np.zeros(0, np.int64))
        tries = 0
        while len(out) < n and tries < n * max_tries_factor:
            K = min(max(2 * (n - len(out)), 16), n * max_tries_factor - tries)
            tries += K
            idx = draw_samples(rng.random((K, s)), N, ptr, nb, bool(use_nbrs))
            out.extend(model.solve_samples(src, dst, idx, n - len(out)))
        return out
    csr = neighbours if use_nbrs else (None, None)
    tries = 0
    while len(out) < n and tries < n * max_tries_factor:
        K = min(max(2 * (n - len(out)), 16), n * max_tries_factor - tries)
        tries += K
        idx = draw_minimal_samples(rng, K, s, N, *csr)
        # solve in chunks, in sample order, only until n models are found (the samples are drawn
        # all the same, so the random stream does not depend on how many were solved)
        start = 0
        while start < K and len(out) < n:
            stop = min(K, start + max(n - len(out), 16))
            models, _ = model.solve_minimal(src[idx[start:stop]], dst[idx[start:stop]])
            out.extend(models[:n - len(out)])
            start = stop
    return out


def sampling_neighbours(model: Model, n: int, edges: np.ndarray, hops: int) -> tuple[np.ndarray, np.ndarray]:
    """The neighbour lists :func:`sample_models` draws local samples from, as ``(indptr, indices)``:
    the sites within ``hops`` steps of each of the ``n`` sites in the graph ``edges``
    (:func:`fitmatch.geometry.graph.neighbour_csr`, each list ascending, for a class with
    ``compiled_sampling``; :func:`fitmatch.geometry.graph.neighbour_lists` in its order otherwise).

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.models import get_model
    >>> ptr, idx = sampling_neighbours(get_model("fundamental"), 3, np.array([[0, 1], [1, 2]]), 1)
    >>> [idx[ptr[i]:ptr[i + 1]].tolist() for i in range(3)]
    [[1], [0, 2], [1]]
    """
    if model.compiled_sampling:
        return neighbour_csr(n, edges, hops)
    return lists_to_csr(neighbour_lists(n, edges, hops))


def draw_samples(u: np.ndarray, n: int, indptr: np.ndarray, indices: np.ndarray, local: bool) -> np.ndarray:
    """Minimal samples (K, s) of distinct indices in 0..n-1 from uniform numbers ``u`` (K, s) in [0, 1).

    Row k: the site ``i = floor(u[k, 0] n)``, then ``s - 1`` distinct further sites, each chosen
    uniformly among those not yet taken by ``u[k, j]``: from i's neighbours
    ``indices[indptr[i]:indptr[i + 1]]`` when ``local`` and i has at least ``s - 1`` of them, else
    from all sites other than i. Every sample is thus uniform over its pool (a NAPSAC-like local
    sample, or a uniform one).

    Examples
    --------
    >>> import numpy as np
    >>> idx = draw_samples(np.random.default_rng(0).random((100, 4)), 10, np.zeros(11, np.int64),
    ...                    np.zeros(0, np.int64), False)
    >>> idx.shape, bool(all(len(set(r)) == 4 for r in idx.tolist())), int(idx.max()) <= 9
    ((100, 4), True, True)
    """
    return _draw_kernel(np.ascontiguousarray(u, dtype=np.float64), int(n),
                        np.ascontiguousarray(indptr, dtype=np.int64),
                        np.ascontiguousarray(indices, dtype=np.int64), bool(local))


@njit(cache=True)
def _draw_kernel(u, n, indptr, indices, local):  # pragma: no cover - compiled
    K, s = u.shape
    idx = np.empty((K, s), np.int64)
    taken = np.empty(s, np.int64)  # positions already chosen in the pool, ascending
    for k in range(K):
        i = min(int(u[k, 0] * n), n - 1)
        idx[k, 0] = i
        lo = indptr[i]
        m = indptr[i + 1] - lo
        nb = local and m >= s - 1
        if nb:
            c = 0  # the pool: i's neighbours (i is not among them)
        else:
            m = n  # the pool: every site, i already taken
            taken[0] = i
            c = 1
        for j in range(1, s):
            pos = min(int(u[k, j] * (m - c)), m - c - 1)
            # the pos-th position not yet taken
            t = 0
            while t < c and taken[t] <= pos:
                pos += 1
                t += 1
            for q in range(c, t, -1):  # insert, keeping taken ascending
                taken[q] = taken[q - 1]
            taken[t] = pos
            c += 1
            idx[k, j] = indices[lo + pos] if nb else pos
    return idx


def label_proposals(model: Model, src: np.ndarray, dst: np.ndarray, labels: np.ndarray, models: list,
                    rng: np.random.Generator, threshold: float, polish_threshold: float,
                    neighbours: list | None = None, n_member: int = 20, n_union: int = 20,
                    n_outlier: int = 100, iterations: int = 2, n_split: int = 0) -> list[np.ndarray]:
    """Proposals drawn from a labelling (PEARL's restarts).

    Five kinds, all sampled ones polished (``model.polish`` at ``polish_threshold``, ``iterations``
    rounds):

    * ``n_member`` minimal samples drawn uniformly from the matches of each model (spread over
      the whole model, better conditioned than spatially local samples);
    * ``n_union`` minimal samples from the union of the matches of each pair of models (a
      model that explains both: a merge);
    * for each ordered pair ``(i, j)``, model i re-fitted (``model.polish``) on the matches of
      i and j whose cost under model i is below ``threshold`` (a merge by re-estimation);
    * ``n_outlier`` spatially local minimal samples seeded at outliers (a match labelled -1 and
      ``sample_size - 1`` of its ``neighbours``): structures the labelling has not explained;
    * ``n_split`` spatially local minimal samples inside each model's matches (a match of the
      model and ``sample_size - 1`` of its ``neighbours`` with the same label): a second motion
      that one model has absorbed (a split).

    Parameters
    ----------
    model : Model
    src, dst : ndarray (N, 2)
    labels : ndarray (N,) int
        Index into ``models``, -1 for outliers.
    models : list of (3, 3) arrays
    rng : numpy Generator
    threshold : float
        Inlier threshold of the merge by re-estimation (the outlier cost T).
    polish_threshold : float
    neighbours : list of int arrays, optional
        Each match's neighbours for the outlier-seeded samples (no such samples when None).
    n_member, n_union, n_outlier : int
    iterations : int
    n_split : int
        Split samples per model (0: none; needs ``neighbours``).

    Returns
    -------
    list of (3, 3) ndarrays

    Examples
    --------
    >>> import numpy as np
    >>> from fitmatch.models import get_model
    >>> rng = np.random.default_rng(0)
    >>> src = rng.uniform(0, 100, (40, 2))
    >>> labels = np.r_[np.zeros(20, int), np.ones(20, int)]
    >>> H = get_model("homography")
    >>> props = label_proposals(H, src, src + 5.0, labels, [np.eye(3), np.eye(3)], rng, 4.0, 4.0,
    ...                         n_member=3, n_union=2, n_outlier=0)
    >>> len(props) >= 2
    True
    """
    s = model.sample_size
    labels = np.asarray(labels)
    members = [np.flatnonzero(labels == k) for k in range(len(models))]
    # each block: the rows of a loop of rng.choice calls, drawn compiled on the same stream
    idx = []
    for m in members:
        if len(m) > s:
            idx.extend(draw_pool_samples(rng, m, n_member, s))
    for i in range(len(models)):
        for j in range(i + 1, len(models)):
            u = np.r_[members[i], members[j]]
            if len(u) > s:
                idx.extend(draw_pool_samples(rng, u, n_union, s))
    outliers = np.flatnonzero(labels < 0)
    if neighbours is not None and len(outliers):
        idx.extend(draw_seeded_samples(rng, outliers, n_outlier, s, *lists_to_csr(neighbours)))
    if neighbours is not None and n_split:
        for k, m in enumerate(members):
            if len(m) < s:
                continue
            for i in rng.choice(m, n_split):
                cand = neighbours[i][labels[neighbours[i]] == k]
                if len(cand) >= s - 1:
                    idx.append(np.r_[i, rng.choice(cand, s - 1, replace=False)])
    out: list[np.ndarray] = []
    if idx:
        idx = np.asarray(idx, dtype=np.int64)
        sampled, _ = model.solve_minimal(src[idx], dst[idx])
        out = list(sampled)
        if out and iterations:
            out = model.polish(out, src, dst, polish_threshold, iterations=iterations)
    for i in range(len(models)):
        for j in range(len(models)):
            if i == j:
                continue
            u = np.r_[members[i], members[j]]
            out += model.polish([models[i]], src[u], dst[u], threshold, iterations=max(iterations, 1))
    return out
