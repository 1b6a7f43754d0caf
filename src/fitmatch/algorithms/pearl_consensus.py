"""Several independent PEARL runs, the result chosen by consensus (``pearl(..., consensus_runs=R)``).

The runs differ only in their random streams (children of the caller's seed). The medoid run,
the one whose labelling agrees most with the other runs' labellings
(:func:`fitmatch.engines.consensus.medoid`; agreement = fraction of matches with corresponding
labels under the best one-to-one label matching, outliers a class like the others; ties to the
lower energy), names the classes; each match then takes the class most runs give it
(:func:`fitmatch.engines.consensus.vote`) and each class's model is re-estimated on its matches.
The runs' energies are not compared otherwise: a lower energy is no sign of a better labelling
when the energy's minimum is not the true segmentation, while a labelling that independent
searches reach again and again is.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from fitmatch.engines.consensus import medoid, vote
from fitmatch.validation import check_seed


def run_seeds(seed, runs: int) -> list[np.random.Generator]:
    """``runs`` independent generators from ``seed`` (an int, a Generator or None): children of
    ``np.random.SeedSequence(seed)`` (or of the Generator); the first k are the same for every
    ``runs >= k``.

    Examples
    --------
    >>> a = [int(g.integers(1000)) for g in run_seeds(3, 2)]
    >>> b = [int(g.integers(1000)) for g in run_seeds(3, 4)]
    >>> a == b[:2], a[0] != a[1]
    (True, True)
    """
    if isinstance(seed, np.random.Generator):
        return seed.spawn(runs)
    ss = np.random.SeedSequence(None if seed is None else check_seed(seed))
    return [np.random.default_rng(s) for s in ss.spawn(runs)]


def refit_labelling(M, src, dst, models, labels, cap: float, max_nfev: int):
    """Models for a given labelling: each label's model (``models[label]``) re-estimated on the
    matches with that label (:meth:`~fitmatch.models.base.Model.refine`), kept when their summed
    cost (:meth:`~fitmatch.models.base.Model.costs`, capped at ``cap``) does not increase;
    labels without matches dropped and the rest renumbered 0..K-1 in their order (-1 outliers
    stay). Returns ``(models, labels)``."""
    labels = np.asarray(labels, dtype=np.int64)
    used = np.unique(labels[labels >= 0])
    out_models = []
    new = np.full(len(labels), -1, dtype=np.int64)
    for i, k in enumerate(used):
        members = labels == k
        H = models[k]
        H2 = M.refine(H, src[members], dst[members], max_nfev=max_nfev)
        old = M.costs([H], src[members], dst[members], cap=cap).sum()
        out_models.append(H2 if M.costs([H2], src[members], dst[members], cap=cap).sum() <= old else H)
        new[members] = i
    return out_models, new


def consensus_fit(fit, seed, runs: int, settle):
    """``fit(g)`` (one run from the random stream ``g``) for each of ``runs`` generators from
    ``seed`` (:func:`run_seeds`); the medoid run (:func:`~fitmatch.engines.consensus.medoid`, ties
    to the lower energy) names the classes, every match takes the class most runs give it
    (:func:`~fitmatch.engines.consensus.vote`), and ``settle(models, labels)`` (the medoid's
    models, the voted labels) returns the final ``(models, labels, energy parts)``.

    The result is the medoid run's with those models, labels and energy: its trace gains one
    ``"consensus"`` row (which may lie above the run's last energy), ``n_iterations`` and
    ``n_proposals`` count all runs, ``seconds`` is the time of all runs.

    Examples
    --------
    ``pearl(..., consensus_runs=R)`` calls this with its own single run and ``settle``:

    >>> from fitmatch import pearl
    >>> from fitmatch.datasets.synthetic import planted_motions
    >>> src, dst, truth, _ = planted_motions(seed=0, n_motions=2, per_motion=40, n_outliers=10)
    >>> res = pearl(src, dst, model="fundamental", n_proposals=60, consensus_runs=3, seed=0)
    >>> len(res.models), res.steps[-1]
    (2, 'consensus')
    """
    t0 = time.perf_counter()
    results = [fit(g) for g in run_seeds(seed, runs)]
    k = medoid([r.labels for r in results], [r.energy for r in results])
    lab = vote([r.labels for r in results], k)
    ref = results[k]
    models, lab, parts = settle(ref.models, lab)
    trace = np.vstack([ref.energy_trace, np.asarray(parts, dtype=np.float64)])
    return replace(ref, models=models, labels=lab, energy=float(sum(parts)), energy_trace=trace,
                   steps=list(ref.steps) + ["consensus"],
                   times=np.r_[ref.times, time.perf_counter() - t0],
                   n_iterations=sum(r.n_iterations for r in results),
                   n_proposals=sum(r.n_proposals for r in results), seconds=time.perf_counter() - t0)
