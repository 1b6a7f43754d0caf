"""Figures, one module per area (matplotlib, Agg backend)."""
