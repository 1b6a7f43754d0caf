"""Public face of the assignment engine and the GAP family (Isack & Boykov 2014, sec. 3).

See :mod:`fitmatch.engines.assignment` (exact sparse assignment with outlier model, flow
recycling), :mod:`fitmatch.algorithms.gap` (GAP, LS-GAP, H-GAP, LC-GAP, and the per-model
triplet cost layout).

Examples
--------
>>> a = SparseAssignment(2, 2, [0, 0, 1], [0, 1, 1], [1.0, 3.0, 1.0], outlier_cost=5.0)
>>> a.solve(), a.match_left.tolist()
(2.0, [0, 1])
"""

from __future__ import annotations

from fitmatch.algorithms.gap import GAPResult, Move, gap, h_gap, lc_gap, ls_gap
from fitmatch.engines.assignment import SparseAssignment

__all__ = ["SparseAssignment", "gap", "ls_gap", "h_gap", "lc_gap", "GAPResult", "Move"]
