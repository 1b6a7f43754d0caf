"""Public face of the assignment engine and the GAP family (Isack & Boykov 2014, sec. 3).

>>> from fitmatch.assignment import SparseAssignment, gap, ls_gap, h_gap, lc_gap

See :mod:`fitmatch.engines.assignment` (exact sparse assignment with outlier model, flow
recycling), :mod:`fitmatch.algorithms.gap` (GAP, LS-GAP, H-GAP, LC-GAP, and the per-model
triplet cost layout) and ``docs/assignment.md``.
"""

from __future__ import annotations

from fitmatch.algorithms.gap import GAPResult, Move, gap, h_gap, lc_gap, ls_gap
from fitmatch.engines.assignment import SparseAssignment

__all__ = ["SparseAssignment", "gap", "ls_gap", "h_gap", "lc_gap", "GAPResult", "Move"]
