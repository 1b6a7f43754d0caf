"""Argument checks shared by every public entry point.

Each helper returns a fresh value (inputs are never modified in place) and raises
:class:`fitmatch.errors.InputError` naming the argument and the value. One check per kind
of argument (arrays, reals in a range, integers, seeds, choices, option dicts, callables,
predicted work), so that every entry point accepts and refuses the same things
(docs/guide/input-contracts.md).

Examples
--------
>>> from fitmatch.validation import check_seed, real_in_range
>>> check_seed(7), real_in_range(0.5, "ratio", low=0, high=1, low_open=True)
(7, 0.5)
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
    kind = getattr(getattr(value, "dtype", None), "kind", None)
    if kind is None:
        try:
            kind = np.asarray(value).dtype.kind
        except (TypeError, ValueError) as exc:
            raise InputError(f"{name} must be numeric, got {_describe(value)}") from exc
    if kind in "cUSV" or (kind == "O" and _has_complex(value)):
        what = "text" if kind in "USV" else "complex"
        raise InputError(f"{name} must be numeric (real numbers), got {what} values: {_describe(value)}")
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


def _has_complex(value) -> bool:
    try:
        return any(isinstance(v, complex) for v in np.asarray(value, dtype=object).ravel())
    except (TypeError, ValueError):
        return False


def as_points(value, name: str, dim: int = 2) -> np.ndarray:
    """(N, dim) float array of finite points."""
    return as_float_array(value, name, shape=(None, dim))


def real_in_range(value, name: str, *, low: float | None = None, high: float | None = None,
                  low_open: bool = False, high_open: bool = False) -> float:
    """A finite real number (Python or numpy scalar, not bool) in the interval from ``low`` to
    ``high`` (closed ends unless ``low_open`` / ``high_open``; ``None``: unbounded)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} must be a real number, got {_describe(value)}")
    v = float(value)
    below = low is not None and (v <= low if low_open else v < low)
    above = high is not None and (v >= high if high_open else v > high)
    if not np.isfinite(v) or below or above:
        lo = "" if low is None else ("(" if low_open else "[") + f"{low:g}"
        hi = "" if high is None else f"{high:g}" + (")" if high_open else "]")
        interval = f"{lo or '(-inf'}, {hi or 'inf)'}"
        raise InputError(f"{name} must be finite and in {interval}, got {_describe(value)}")
    return v


def positive_float(value, name: str, *, allow_zero: bool = False) -> float:
    """A finite float > 0 (or >= 0 with ``allow_zero``)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} must be a real number, got {_describe(value)}")
    v = float(value)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{name} must be finite and {bound}, got {_describe(value)}")
    return v


def fraction(value, name: str, *, allow_zero: bool = False) -> float:
    """A real number in (0, 1] (in [0, 1] with ``allow_zero``)."""
    return real_in_range(value, name, low=0.0, high=1.0, low_open=not allow_zero)


def positive_int(value, name: str, *, minimum: int = 1, maximum: int | None = None) -> int:
    """An int (Python or numpy, not bool) in ``minimum .. maximum``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise InputError(f"{name} must be an integer, got {_describe(value)}")
    if int(value) < minimum or (maximum is not None and int(value) > maximum):
        rng = f">= {minimum}" if maximum is None else f"in {minimum}..{maximum}"
        raise InputError(f"{name} must be an integer {rng}, got {value!r}")
    return int(value)


#: Largest accepted seed (numpy's and OpenCV's generators take any value below it).
MAX_SEED = 2 ** 63 - 1


def check_seed(value, name: str = "seed") -> int:
    """A seed: an integer in ``0 .. 2**63 - 1`` (not bool, not a float, not None)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise InputError(f"{name} must be a non-negative integer, got {_describe(value)}")
    return positive_int(value, name, minimum=0, maximum=MAX_SEED)


#: Upper bound on ``threads`` (a solver thread count; more than this is a typo).
MAX_THREADS = 1024


def check_threads(value, name: str = "threads") -> int:
    """A thread count in ``1 .. MAX_THREADS``."""
    return positive_int(value, name, minimum=1, maximum=MAX_THREADS)


def check_bool(value, name: str) -> bool:
    """A Python or numpy bool (not an int or a string)."""
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} must be True or False, got {_describe(value)}")
    return bool(value)


def check_choice(value, name: str, allowed) -> str:
    """One of ``allowed`` (compared with ``==``; unhashable values are refused, not raised on)."""
    allowed = tuple(allowed)
    if not isinstance(value, str) or value not in allowed:
        raise InputError(f"{name} must be one of {allowed}, got {_describe(value)}")
    return value


def optional_callable(value, name: str):
    """None or a callable."""
    if value is not None and not callable(value):
        raise InputError(f"{name} must be a callable or None, got {_describe(value)}")
    return value


def check_keys(options, name: str, allowed) -> dict:
    """A copy of the dict ``options`` (None: empty) whose keys are strings among ``allowed``."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise InputError(f"{name} must be a dict or None, got {_describe(options)}")
    allowed = set(allowed)
    for key in options:
        if not isinstance(key, str) or key not in allowed:
            listed = ", ".join(sorted(allowed)[:12]) + (", ..." if len(allowed) > 12 else "")
            raise InputError(f"{name} has an unknown key {key!r} (known: {listed})")
    return dict(options)


def check_work(predicted: float, limit: float, what: str, advice: str) -> None:
    """Refuse up front a call whose predicted amount of work exceeds ``limit``.

    ``what`` names the quantity and the arguments that set it; ``advice`` says what to change.
    """
    if not predicted <= limit:
        raise InputError(f"{what} would be {predicted:.4g}, above the limit {limit:.4g}: {advice}")

def same_length(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> None:
    """Raise unless len(a) == len(b)."""
    if len(a) != len(b):
        raise InputError(f"{name_a} and {name_b} must have the same length, got {len(a)} and {len(b)}")


def labelling_pair(a, b, name_a: str, name_b: str) -> tuple[np.ndarray, np.ndarray]:
    """Two labellings of the same points: 1-D integer arrays of equal, non-zero length.

    Examples
    --------
    >>> [x.tolist() for x in labelling_pair([0, 1], [1, 1], "predicted", "truth")]
    [[0, 1], [1, 1]]
    """
    a, b = np.asarray(a), np.asarray(b)
    if a.ndim != 1 or b.shape != a.shape:
        raise InputError(f"{name_a} and {name_b} must be 1-D of equal length, got shapes {a.shape} and {b.shape}")
    if len(a) == 0:
        raise InputError(f"{name_a} and {name_b} are empty")
    if not (np.issubdtype(a.dtype, np.integer) and np.issubdtype(b.dtype, np.integer)):
        raise InputError(f"{name_a} and {name_b} must hold integers, got dtypes {a.dtype} and {b.dtype}")
    return a, b
