"""EFM's state (matching, labels, models) and problem (features, T, β, λ): the energies E1 / E2."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from fitmatch.algorithms.efm_candidates import efm_model_candidates, efm_pair_costs
from fitmatch.features import Features, nearest_descriptors
from fitmatch.geometry.graph import delaunay_edges
from fitmatch.models import get_model


@dataclass
class State:
    match_left: np.ndarray   # (n1,) right index or -1
    label_left: np.ndarray   # (n1,) model index or -1 (φ)
    models: list


class Problem:
    """Features, ``T``, ``β``, ``λ`` and the model class of one EFM call.

    ``descriptor_rank = k > 0`` restricts the pairs a model may match to those whose right
    feature is among the ``k`` nearest right descriptors (L2) of the left one
    (:meth:`rank_ok`); every other pair costs ``inf`` in the energy and is never a candidate.
    0 (default): the appearance gate Q alone.
    """

    def __init__(self, f1: Features, f2: Features, T, beta, lam, max_candidates, model="homography",
                 descriptor_rank: int = 0):
        self.model = get_model(model)
        self.candidate_stats = {"calls": 0, "searched": 0, "kept": 0}
        self.xy1, self.xy2 = f1.xy, f2.xy
        # float64 once: the candidate costs take dot products of descriptor rows many times
        self.d1 = np.asarray(f1.descriptors, np.float64)
        self.d2 = np.asarray(f2.descriptors, np.float64)
        self.n1, self.n2 = len(f1), len(f2)
        self.T, self.beta, self.lam = T, beta, lam
        self.max_candidates = max_candidates
        self.tree2 = cKDTree(self.xy2)
        self._edge_cache: dict = {}
        self.descriptor_rank = int(descriptor_rank)
        self.ranked = None  # (n1, k) the k nearest right descriptors of each left feature
        if self.descriptor_rank > 0:
            self.ranked = nearest_descriptors(f1.descriptors, f2.descriptors, k=self.descriptor_rank)[0]

    def rank_ok(self, left_idx, right_idx) -> np.ndarray:
        """Pairs ``(left_idx[k], right_idx[k])`` allowed by ``descriptor_rank`` (all when it is 0).

        Examples
        --------
        >>> import numpy as np
        >>> from fitmatch.features import Features
        >>> d = np.eye(4)[[0, 1, 2, 3, 0, 1, 2, 3]] + 0.1 * np.arange(8)[:, None]
        >>> d /= np.linalg.norm(d, axis=1, keepdims=True)
        >>> f = Features(np.random.default_rng(0).uniform(0, 100, (8, 2)), d)
        >>> P = Problem(f, f, 2.0, 10.0, 0.0, 0, model="fundamental", descriptor_rank=2)
        >>> P.rank_ok([0, 0, 0], [0, 4, 1]).tolist()      # 0 and 4 are the two nearest of 0
        [True, True, False]
        """
        left_idx, right_idx = np.asarray(left_idx, np.int64), np.asarray(right_idx, np.int64)
        if self.ranked is None:
            return np.ones(len(left_idx), bool)
        return np.any(self.ranked[left_idx] == right_idx[:, None], axis=1)

    def edges(self, s: State) -> np.ndarray:
        """The neighbour graph N(M): Delaunay edges (m, 2) between the left features of M."""
        matched = np.flatnonzero(s.match_left >= 0)
        key = matched.tobytes()
        if key not in self._edge_cache:
            if len(self._edge_cache) > 8:
                self._edge_cache.clear()
            self._edge_cache[key] = matched[delaunay_edges(self.xy1[matched], duplicates="qhull")] if len(matched) else \
                np.zeros((0, 2), np.int64)
        return self._edge_cache[key]

    def rho(self, s: State) -> np.ndarray:
        c = np.full(self.n1, self.T)
        sel = np.flatnonzero((s.label_left >= 0) & (s.match_left >= 0))
        for h in np.unique(s.label_left[sel]):
            idx = sel[s.label_left[sel] == h]
            d = efm_pair_costs(self.model, s.models[h], self.xy1, self.xy2, self.d1, self.d2, idx, s.match_left[idx])
            if self.ranked is not None:
                d[~self.rank_ok(idx, s.match_left[idx])] = np.inf
            c[idx] = np.minimum(d, self.T)
        return c

    def energy(self, s: State, smooth: bool) -> dict:
        data = float(self.rho(s).sum() + self.T * max(0, self.n2 - self.n1))
        lab = float(self.beta * len(np.unique(s.label_left[s.label_left >= 0])))
        sm = 0.0
        if smooth and self.lam > 0:
            e = self.edges(s)
            sm = float(self.lam * np.count_nonzero(s.label_left[e[:, 0]] != s.label_left[e[:, 1]]))
        return {"energy": data + sm + lab, "data": data, "smooth": sm, "label": lab}

    def candidates(self, models):
        self.candidate_stats["calls"] += len(models)
        out = efm_model_candidates(self.model, models, self.xy1, self.xy2, self.d1, self.d2, self.T,
                                   max_per_left=self.max_candidates, tree2=self.tree2, stats=self.candidate_stats)
        if self.ranked is None:
            return out
        kept = []
        for li, ri, c in out:  # sorted order is kept by the mask
            ok = self.rank_ok(li, ri)
            kept.append((li[ok], ri[ok], c[ok]))
        self.candidate_stats["ranked"] = self.candidate_stats.get("ranked", 0) + sum(len(t[0]) for t in kept)
        return kept


def restart_seeds(seed: int, restart: int, n: int) -> np.ndarray:
    """The first ``n`` integer seeds of restart ``restart`` of ``efm(seed=seed)``, in the order
    the run draws them: restart 0 from ``SeedSequence(seed)``, restart ``r`` from its spawned
    child ``SeedSequence(seed, spawn_key=(r,))`` (a prefix does not depend on ``n``). Draw 0 seeds
    the first PEARL run; in EFM1 / EFM2 draw 1 the polish stage (:func:`polish_stream`).

    Examples
    --------
    >>> restart_seeds(3, 0, 4)[:2].tolist() == restart_seeds(3, 0, 2).tolist()
    True
    """
    ss = np.random.SeedSequence(seed) if restart == 0 else np.random.SeedSequence(seed, spawn_key=(restart,))
    return ss.generate_state(n)


def polish_stream(seed: int) -> np.random.Generator:
    """The random stream of the polish stage of restart 0 of ``efm(seed=seed)``, which the
    ``"support"`` β rule's stage also draws from
    (:func:`fitmatch.algorithms.efm.label_cost.strongest_savings`)."""
    return np.random.default_rng(int(restart_seeds(seed, 0, 2)[1]))


def compact(s: State) -> State:
    """Drop models no feature is labelled with; renumber labels."""
    used = np.unique(s.label_left[s.label_left >= 0])
    remap = np.full(len(s.models) + 1, -1, np.int64)
    remap[used] = np.arange(len(used))
    lab = np.where(s.label_left >= 0, remap[np.maximum(s.label_left, 0)], -1)
    return State(s.match_left.copy(), lab, [s.models[u] for u in used])


def clean_state(s: State, P: Problem) -> State:
    """Unmatched features (and matches no cheaper than T) go to φ in E1 (never raises E1)."""
    rho = P.rho(s)
    lab = s.label_left.copy()
    ml = s.match_left.copy()
    bad = (ml < 0) | (rho >= P.T)
    lab[bad] = -1
    return compact(State(ml, lab, s.models))
