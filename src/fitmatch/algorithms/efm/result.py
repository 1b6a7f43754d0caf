"""The result of :func:`fitmatch.efm`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from fitmatch.errors import InputError
from fitmatch.results import Result
from fitmatch.validation import as_points


@dataclass(frozen=True)
class EFMResult(Result):
    """Result of :func:`efm`.

    Attributes
    ----------
    models : list of ndarray (3, 3)
        The models of the energy minimisation (``energy`` is theirs): homographies image 1 ->
        image 2, or fundamental matrices (``x2^T F x1 = 0``), only models with at least one match.
    refined_models : list of ndarray (3, 3)
        The final refit of each of ``models`` (same order; ``efm(final_refit=k, final_fit=...)``,
        by default the Gold Standard fit on each homography's one-model matching of all
        features at ``2·T``); copies of ``models`` without a refit (``final_refit=0``,
        fundamental matrices). The more accurate estimate of each plane (measured in
        docs/guide/joint-matching.md); ``matches`` and ``labels`` are those of ``models``.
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
        The initial matching the run started from: the SBR matching or the caller's
        ``initial_matches`` (after the appearance gate; empty for ``noinit``).
    timings : dict
        Seconds spent in ``initial_matching``, ``pearl`` (its proposals, expansions and
        refits), ``polish`` (EFM1's polished LS-GAP proposals), ``candidates``, ``assignment`` (GAP family), ``refits`` (LM, ``noinit``),
        ``proposals`` (``noinit``), summed over all restarts; ``label_cost`` (a named β rule, once);
        ``final_refit``.
    restart_energies : list of float
        Final energy of every restart continued (``restarts`` entries, in restart order; with
        ``screen_runs`` the screened-out candidates have none); ``energy`` is their minimum.
    model : str
        The model class (``"homography"``, ``"fundamental"``).
    candidate_stats : dict
        Candidate searches over all restarts: ``calls`` (models searched), ``searched`` (pairs
        the model class's index returned, fundamental matrices), ``kept`` (candidates with
        ``D < T`` and Q = 0).
    parameters : dict
        The values used: ``threshold``, ``label_cost`` (β, also when a rule chose it),
        ``label_cost_rule`` (the rule's name or None), ``smoothness`` (λ), ``sbr``,
        ``n_proposals``, ``max_candidates``, ``restarts``, ``seed``, ``model``, ``final_refit``,
        ``final_fit`` (None without a refit).
    seconds : float
        Wall-clock seconds of the call (as ``KSlackResult.seconds`` and ``PearlResult.seconds``;
        ``timings`` splits the time by stage).

    Examples
    --------
    >>> import numpy as np, fitmatch
    >>> from fitmatch.datasets.synthetic import synthetic_pair
    >>> f1, f2, H, gt = synthetic_pair(seed=0)
    >>> res = fitmatch.efm(f1, f2, seed=0)
    >>> len(res.models) == len(res.refined_models), res.main_model is res.refined_models[0]
    (True, True)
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
    refined_models: list = field(default_factory=list)
    model: str = "homography"
    candidate_stats: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def main_model(self):
        """The refined model (of ``refined_models``) with most matches, the first of equal ones; None without models.

        The estimate to use when one plane is wanted. With several planes in view it is the
        one with the largest matched support, which need not be the plane of interest: the
        others are in ``refined_models``.
        """
        if not self.refined_models:
            return None
        counts = np.bincount(np.asarray(self.labels, np.int64), minlength=len(self.refined_models))
        return self.refined_models[int(np.argmax(counts))]

    @property
    def model_matches(self) -> np.ndarray:
        """Number of matches of each model (``int64``, same order as ``models``): the ranking
        behind :attr:`main_model`."""
        return np.bincount(np.asarray(self.labels, np.int64), minlength=len(self.models)).astype(np.int64)

    def model_index_for(self, points, features1) -> int | None:
        """The model that explains the matches nearest some points of image 1 (None without models).

        Each point votes for the model of the matched feature of image 1 nearest to it
        (Euclidean distance in pixels); the model with most votes wins, ties going to the model
        with more matches, then to the lower index. Use it when several planes (or motions) are in
        view and the one of interest is known by where it is in image 1, for example a region's
        corners or a few points on it: ``res.refined_models[res.model_index_for(pts, f1)]``.

        Parameters
        ----------
        points : array_like (m, 2), m >= 1
            Pixels of image 1 (the points need not be features).
        features1 : Features or array_like (n1, 2)
            The image-1 features the result's ``matches`` index (``f1`` of the call), or their
            coordinates.

        Returns
        -------
        int or None
            Index into ``models`` / ``refined_models``.

        Examples
        --------
        >>> import numpy as np, fitmatch
        >>> from fitmatch.datasets.synthetic import planted_plane_features
        >>> from fitmatch.geometry.homography import apply_homography
        >>> f1, f2, m, lab, Hs = planted_plane_features(seed=0)     # plane k fills strip k of image 1
        >>> res = fitmatch.efm(f1, f2, seed=0)
        >>> k = res.model_index_for([[700.0, 300.0]], f1)            # a point in the right-hand strip
        >>> H = res.refined_models[k]
        >>> err = apply_homography(H, f1.xy[m[lab == 1, 0]]) - f2.xy[m[lab == 1, 1]]
        >>> bool(np.median(np.linalg.norm(err, axis=1)) < 1.0)
        True
        """
        pts = as_points(points, "points")
        if len(pts) == 0:
            raise InputError("points must hold at least one point of image 1")
        xy1 = as_points(getattr(features1, "xy", features1), "features1")
        if not self.models:
            return None
        left = np.asarray(self.matches, np.int64)[:, 0]
        if left.max() >= len(xy1):
            raise InputError(f"features1 has {len(xy1)} points but the matches index feature {int(left.max())}: "
                             "pass the f1 of the call")
        _, nearest = cKDTree(xy1[left]).query(pts)
        votes = np.bincount(np.asarray(self.labels, np.int64)[nearest], minlength=len(self.models))
        counts = self.model_matches
        return int(max(range(len(self.models)), key=lambda k: (votes[k], counts[k], -k)))
