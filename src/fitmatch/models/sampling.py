"""Compiled drawing of minimal samples on numpy's random stream.

Each function returns exactly what a loop of ``numpy.random.Generator`` calls returns
(``rng.integers``, ``rng.choice(..., replace=False)``, ``rng.choice(a, n)``) and leaves the
generator in exactly the state that loop leaves it in, so code can switch between the loop and
the compiled version without changing any result. The kernels read 32-bit words from the
generator's bit generator (``next_uint32``, which for PCG64 keeps the unused half of a 64-bit
word in the bit generator's state) and turn them into integers as numpy does:

* a uniform integer in ``0..m`` is Lemire's multiply-and-reject on one 32-bit word (no word is
  read for ``m = 0``);
* ``choice(P, k, replace=False)`` is Floyd's algorithm (step ``j = P-k .. P-1``: draw ``v`` in
  ``0..j``, keep ``v`` unless already taken, else keep ``j``) followed by a Fisher-Yates shuffle
  of the ``k`` kept values, except for ``P > 10000`` and ``k > P // 50``, where it is the last
  ``k`` positions of a Fisher-Yates shuffle of ``0..P-1`` stopped after ``k`` swaps.

Populations must stay below ``2**32 - 1``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

try:  # the bit generator's own 32-bit draw (numba's internal module; fast)
    from numba.np.random.generator_core import next_uint32 as _next_uint32
except ImportError:  # pragma: no cover - another numba: the same words through Generator.integers
    _next_uint32 = None

_MAX_POPULATION = 2**32 - 2

if _next_uint32 is not None:
    @njit(cache=True)
    def _source(rng):  # pragma: no cover - compiled
        return rng.bit_generator

    @njit(cache=True)
    def next_uint32(src):  # pragma: no cover - compiled
        return _next_uint32(src)
else:  # pragma: no cover - exercised by tests/test_sampling_stream.py with the import blocked
    @njit(cache=True)
    def _source(rng):
        return rng

    @njit(cache=True)
    def next_uint32(src):
        # numpy draws a full-range uint32 as one next_uint32 word
        return src.integers(0, 4294967296, dtype=np.uint32)


@njit(cache=True)
def _bounded(bitgen, top):  # pragma: no cover - compiled
    """A uniform integer in 0..top (top < 2**32 - 1), Lemire's method on 32-bit words."""
    if top == 0:
        return 0
    span = np.uint64(top) + np.uint64(1)
    low_mask = np.uint64(0xFFFFFFFF)
    prod = np.uint64(next_uint32(bitgen)) * span
    if (prod & low_mask) < span:
        floor = (low_mask - np.uint64(top)) % span
        while (prod & low_mask) < floor:
            prod = np.uint64(next_uint32(bitgen)) * span
    return np.int64(prod >> np.uint64(32))


@njit(cache=True)
def _taken(out, o, t, v, table, mask):  # pragma: no cover - compiled
    """Whether v is among out[o:o+t]: a scan for short samples, else an open-addressing table
    (``mask + 1`` slots, -1 = empty) that ``v`` is entered into when absent."""
    if mask == 0:
        for q in range(o, o + t):
            if out[q] == v:
                return True
        return False
    h = v & mask
    while table[h] != -1:
        if table[h] == v:
            return True
        h = (h + 1) & mask
    table[h] = v
    return False


@njit(cache=True)
def _choice_into(bitgen, pop, k, out, o):  # pragma: no cover - compiled
    """``out[o:o+k]`` = ``choice(pop, k, replace=False)`` on numpy's stream."""
    if pop > 10000 and k > pop // 50:
        perm = np.arange(pop)
        first = max(pop - k, 1)
        for i in range(pop - 1, first - 1, -1):
            j = _bounded(bitgen, i)
            t = perm[j]
            perm[j] = perm[i]
            perm[i] = t
        for q in range(k):
            out[o + q] = perm[pop - k + q]
        return
    mask = 0
    if k > 32:
        mask = 1
        while mask < 2 * k:
            mask *= 2
        mask -= 1
    table = np.full(mask + 1 if mask else 0, -1, np.int64)
    for t in range(k):
        j = pop - k + t
        v = _bounded(bitgen, j)
        if _taken(out, o, t, v, table, mask):
            v = j
            _taken(out, o, t, v, table, mask)  # j itself was not yet taken: enters the table
        out[o + t] = v
    for i in range(k - 1, 0, -1):
        j = _bounded(bitgen, i)
        t = out[o + j]
        out[o + j] = out[o + i]
        out[o + i] = t


@njit(cache=True)
def _choice_kernel(rng, pop, k):  # pragma: no cover - compiled
    out = np.empty(k, np.int64)
    _choice_into(_source(rng), pop, k, out, 0)
    return out


@njit(cache=True)
def _local_sample(bitgen, i, s, indptr, indices, tmp, row):  # pragma: no cover - compiled
    """``row`` = site ``i`` and ``s - 1`` distinct sites of its list ``indices[indptr[i]:indptr[i+1]]``
    (drawn as ``choice(len(list), s - 1, replace=False)``); False, drawing nothing, when the list
    is shorter than ``s - 1``."""
    lo = indptr[i]
    deg = indptr[i + 1] - lo
    if deg < s - 1:
        return False
    _choice_into(bitgen, deg, s - 1, tmp, 0)
    row[0] = i
    for q in range(s - 1):
        row[q + 1] = indices[lo + tmp[q]]
    return True


@njit(cache=True)
def _rows_kernel(rng, n_rows, s, n, indptr, indices, local):  # pragma: no cover - compiled
    bitgen = _source(rng)
    idx = np.empty((n_rows, s), np.int64)
    flat = idx.reshape(-1)
    tmp = np.empty(s, np.int64)
    for r in range(n_rows):
        if local and _local_sample(bitgen, _bounded(bitgen, n - 1), s, indptr, indices, tmp, idx[r]):
            continue
        _choice_into(bitgen, n, s, flat, r * s)
    return idx


@njit(cache=True)
def _pool_kernel(rng, pool, n_rows, s):  # pragma: no cover - compiled
    bitgen = _source(rng)
    P = pool.shape[0]
    idx = np.empty((n_rows, s), np.int64)
    tmp = np.empty(s, np.int64)
    for r in range(n_rows):
        _choice_into(bitgen, P, s, tmp, 0)
        for q in range(s):
            idx[r, q] = pool[tmp[q]]
    return idx


@njit(cache=True)
def _seeded_kernel(rng, seeds, n_seeds, s, indptr, indices):  # pragma: no cover - compiled
    bitgen = _source(rng)
    P = seeds.shape[0]
    picks = np.empty(n_seeds, np.int64)
    for r in range(n_seeds):
        picks[r] = seeds[_bounded(bitgen, P - 1)]
    idx = np.empty((n_seeds, s), np.int64)
    tmp = np.empty(s, np.int64)
    c = 0
    for r in range(n_seeds):
        if _local_sample(bitgen, picks[r], s, indptr, indices, tmp, idx[c]):
            c += 1
    return idx[:c]


def _check_population(n: int) -> int:
    n = int(n)
    if not 0 < n <= _MAX_POPULATION:
        raise ValueError(f"population must be in 1..{_MAX_POPULATION}, got {n}")
    return n


def lists_to_csr(lists: list) -> tuple[np.ndarray, np.ndarray]:
    """Integer lists as ``(indptr, indices)``: list i is ``indices[indptr[i]:indptr[i + 1]]``,
    in its own order.

    Examples
    --------
    >>> import numpy as np
    >>> ptr, idx = lists_to_csr([np.array([2, 1]), np.array([], int), np.array([0])])
    >>> ptr.tolist(), idx.tolist()
    ([0, 2, 2, 3], [2, 1, 0])
    """
    ptr = np.zeros(len(lists) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(c) for c in lists])
    idx = np.concatenate([np.asarray(c, dtype=np.int64) for c in lists]) if len(lists) else np.zeros(0, np.int64)
    return ptr, idx.astype(np.int64, copy=False)


def choice_without_replacement(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    """``rng.choice(n, k, replace=False)``, compiled: the same indices and the same state after.

    Examples
    --------
    >>> import numpy as np
    >>> a, b = np.random.default_rng(3), np.random.default_rng(3)
    >>> bool(np.array_equal(choice_without_replacement(a, 50, 7), b.choice(50, 7, replace=False)))
    True
    >>> a.random() == b.random()
    True
    """
    n = _check_population(n)
    if not 0 <= int(k) <= n:
        raise ValueError(f"k must be in 0..{n}, got {k}")
    return _choice_kernel(rng, n, int(k))


def draw_minimal_samples(rng: np.random.Generator, n_rows: int, sample_size: int, n: int,
                         indptr: np.ndarray | None = None, indices: np.ndarray | None = None) -> np.ndarray:
    """Minimal samples (n_rows, sample_size) of distinct indices in 0..n-1, compiled.

    Row by row the same indices, and afterwards the same state of ``rng``, as this loop::

        for r in range(n_rows):
            if local:                                   # indptr given
                i = int(rng.integers(n))
                cand = indices[indptr[i]:indptr[i + 1]]
                if len(cand) >= sample_size - 1:         # i and sample_size - 1 of its neighbours
                    row[r] = [i, *rng.choice(cand, sample_size - 1, replace=False)]
                    continue
            row[r] = rng.choice(n, sample_size, replace=False)   # uniform

    Parameters
    ----------
    rng : numpy Generator
    n_rows, sample_size, n : int
        ``n >= sample_size``.
    indptr, indices : ndarray of int, optional
        Each site's neighbours (``indices[indptr[i]:indptr[i + 1]]``); None: uniform samples only.

    Returns
    -------
    ndarray (n_rows, sample_size) of int64

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> idx = draw_minimal_samples(rng, 5, 7, 30)
    >>> ref = np.random.default_rng(0)
    >>> bool(np.array_equal(idx, [ref.choice(30, 7, replace=False) for _ in range(5)]))
    True
    """
    n = _check_population(n)
    s = int(sample_size)
    if not 1 <= s <= n:
        raise ValueError(f"sample_size must be in 1..{n}, got {s}")
    local = indptr is not None
    if local:
        indptr = np.ascontiguousarray(indptr, dtype=np.int64)
        indices = np.ascontiguousarray(indices, dtype=np.int64)
        if indptr.shape != (n + 1,):
            raise ValueError(f"indptr must have n + 1 = {n + 1} entries, got {indptr.shape}")
    else:
        indptr = np.zeros(1, np.int64)
        indices = np.zeros(0, np.int64)
    return _rows_kernel(rng, int(n_rows), s, n, indptr, indices, local)


def draw_pool_samples(rng: np.random.Generator, pool: np.ndarray, n_rows: int, sample_size: int) -> np.ndarray:
    """``np.array([rng.choice(pool, sample_size, replace=False) for _ in range(n_rows)])``,
    compiled (the same rows, the same state of ``rng`` after).

    Examples
    --------
    >>> import numpy as np
    >>> pool = np.arange(100, 140)
    >>> a = draw_pool_samples(np.random.default_rng(1), pool, 3, 4)
    >>> ref = np.random.default_rng(1)
    >>> bool(np.array_equal(a, [ref.choice(pool, 4, replace=False) for _ in range(3)]))
    True
    """
    pool = np.ascontiguousarray(pool, dtype=np.int64)
    P = _check_population(len(pool))
    s = int(sample_size)
    if not 0 <= s <= P:
        raise ValueError(f"sample_size must be in 0..{P}, got {s}")
    return _pool_kernel(rng, pool, int(n_rows), s)


def draw_seeded_samples(rng: np.random.Generator, seeds: np.ndarray, n_seeds: int, sample_size: int,
                        indptr: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Spatially local minimal samples around random seeds, compiled.

    The same rows, and the same state of ``rng`` after, as::

        rows = []
        for i in rng.choice(seeds, n_seeds):             # with replacement
            cand = indices[indptr[i]:indptr[i + 1]]
            if len(cand) >= sample_size - 1:
                rows.append([i, *rng.choice(cand, sample_size - 1, replace=False)])

    Returns
    -------
    ndarray (R, sample_size) of int64, R <= n_seeds (seeds with too few neighbours give no row)

    Examples
    --------
    >>> import numpy as np
    >>> ptr, idx = lists_to_csr([np.array([1, 2]), np.array([0, 2]), np.array([0, 1])])
    >>> draw_seeded_samples(np.random.default_rng(0), np.array([0, 2]), 2, 3, ptr, idx).shape
    (2, 3)
    """
    seeds = np.ascontiguousarray(seeds, dtype=np.int64)
    _check_population(len(seeds))
    indptr = np.ascontiguousarray(indptr, dtype=np.int64)
    indices = np.ascontiguousarray(indices, dtype=np.int64)
    s = int(sample_size)
    if s < 1:
        raise ValueError(f"sample_size must be at least 1, got {s}")
    return _seeded_kernel(rng, seeds, int(n_seeds), s, indptr, indices)
