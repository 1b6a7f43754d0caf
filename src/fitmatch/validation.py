"""Argument checks shared by every public entry point.

Each helper returns a fresh array (inputs are never modified in place) and raises
:class:`fitmatch.errors.InputError` naming the argument and the value.
"""

from __future__ import annotations

import numbers

import numpy as np

from fitmatch.errors import InputError


def _describe(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def as_float_array(value, name: str, *, ndim: int | tuple[int, ...] | None = None,
                   shape: tuple[int | None, ...] | None = None, finite: bool = True) -> np.ndarray:
    """Copy ``value`` to a float64 array and check its dimensions, shape and finiteness.

    ``shape`` entries of ``None`` match any length.
    """
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {_describe(value)}") from exc
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else ndim
        if arr.ndim not in allowed:
            raise InputError(f"{name} must have {' or '.join(map(str, allowed))} dimensions, "
                             f"got shape {arr.shape}")
    if shape is not None:
        if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InputError(f"{name} contains a non-finite value {float(arr[tuple(bad)])} at index {tuple(int(b) for b in bad)}")
    return arr


def as_points(value, name: str, dim: int = 2) -> np.ndarray:
    """(N, dim) float array of finite points."""
    return as_float_array(value, name, shape=(None, dim))


def positive_float(value, name: str, *, allow_zero: bool = False) -> float:
    """A finite float > 0 (or >= 0 with ``allow_zero``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} must be a real number, got {_describe(value)}")
    v = float(value)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{name} must be finite and {bound}, got {value!r}")
    return v


def positive_int(value, name: str, *, minimum: int = 1) -> int:
    """An int (not bool) >= minimum."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{name} must be an integer, got {_describe(value)}")
    if int(value) < minimum:
        raise InputError(f"{name} must be >= {minimum}, got {value!r}")
    return int(value)


def same_length(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> None:
    """Raise unless len(a) == len(b)."""
    if len(a) != len(b):
        raise InputError(f"{name_a} and {name_b} must have the same length, got {len(a)} and {len(b)}")
