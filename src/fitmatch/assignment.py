"""Public face of the assignment engine and the GAP family (Isack & Boykov 2014, sec. 3).

>>> from fitmatch.assignment import SparseAssignment

See :mod:`fitmatch.engines.assignment` (exact sparse assignment with outlier model, flow
recycling) and :mod:`fitmatch.algorithms.gap` (GAP, LS-GAP, H-GAP, LC-GAP) and
``docs/assignment.md`` for the per-model cost layout.
"""

from __future__ import annotations

from fitmatch.engines.assignment import SparseAssignment

__all__ = ["SparseAssignment"]
