"""Exceptions raised by fitmatch.

Every check on user input raises :class:`InputError` (a :class:`ValueError`) whose message
names the argument and the offending value; a solver that reports failure raises
:class:`SolverError`.
"""

from __future__ import annotations


class FitmatchError(Exception):
    """Base class of fitmatch's own exceptions."""


class InputError(FitmatchError, ValueError):
    """An argument is malformed: wrong shape, type, range, or not finite."""


class SolverError(FitmatchError, RuntimeError):
    """A numerical engine reported infeasible, unbounded, or failed."""


class DataNotFoundError(FitmatchError, FileNotFoundError):
    """A third-party data set is not where FITMATCH_DATA (or ../shared/data) says."""
