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

Modules: :mod:`~fitmatch.algorithms.efm.result` (:class:`EFMResult`),
:mod:`~fitmatch.algorithms.efm.problem` (state, problem, energies),
:mod:`~fitmatch.algorithms.efm.steps` (PEARL / GAP-family / refit steps),
:mod:`~fitmatch.algorithms.efm.polish` (EFM1's polished proposals),
:mod:`~fitmatch.algorithms.efm.proposals` (initial homographies),
:mod:`~fitmatch.algorithms.efm.label_cost` (scene-dependent β),
:mod:`~fitmatch.algorithms.efm.final_refit` (the final refit of the returned homographies, ``res.refined_models``),
:mod:`~fitmatch.algorithms.efm.driver` (:func:`efm`).
"""

from __future__ import annotations

from fitmatch.algorithms.efm.driver import DEFAULT_RESTARTS, MIN_FEATURES, VARIANTS, efm
from fitmatch.algorithms.efm.polish import polish_model, polish_schedule, polished_proposals
from fitmatch.algorithms.efm.problem import Problem, State
from fitmatch.algorithms.efm.proposals import random_match_proposals
from fitmatch.algorithms.efm.result import EFMResult
from fitmatch.algorithms.efm.steps import triplets
from fitmatch.datasets.synthetic import synthetic_pair
from fitmatch.geometry.graph import delaunay_edges

# the names of the single-module EFM, kept importable
_Problem, _State, _triplets = Problem, State, triplets

__all__ = ["efm", "EFMResult", "VARIANTS", "DEFAULT_RESTARTS", "MIN_FEATURES", "Problem", "State", "delaunay_edges",
           "polish_model", "polish_schedule", "polished_proposals", "random_match_proposals", "triplets",
           "synthetic_pair"]
