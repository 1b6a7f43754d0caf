"""Shared multi-view maths: point normalisation, DLT, transfer errors."""
