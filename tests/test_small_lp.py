"""The compiled min-max LP kernel against scipy's HiGHS, on random, degenerate and unbounded LPs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from fitmatch.engines.small_lp import EMPTY, OPTIMAL, UNBOUNDED, UNCERTIFIED, minmax_lp
from fitmatch.errors import InputError


def _ref(G, c):
    """min z s.t. G x - z <= c by scipy/HiGHS: (status, value); status 0 optimal, 3 unbounded."""
    n = G.shape[1]
    r = linprog(np.r_[np.zeros(n), 1.0], A_ub=np.c_[G, -np.ones(len(G))], b_ub=c,
                bounds=[(None, None)] * (n + 1), method="highs")
    return r.status, r.fun


def _descent_ray(G):
    """Is there a direction d with G d <= -1 (so max(G x - c) falls without bound along it)? A
    second, independent certificate of unboundedness for when HiGHS reports numerical trouble
    (status 4) on the LP in z."""
    r = linprog(np.zeros(G.shape[1]), A_ub=G, b_ub=-np.ones(len(G)), bounds=[(None, None)] * G.shape[1],
                method="highs")
    return r.status == 0


def _check(G, c, ptr, x0=None):
    x, z, status, _ = minmax_lp(G, c, ptr, x0)
    for p in range(len(ptr) - 1):
        lo, hi = ptr[p], ptr[p + 1]
        if hi == lo:
            assert status[p] == EMPTY
            continue
        # the value reported is attained by the point reported
        scale = np.abs(G[lo:hi]).sum(axis=1).max() * max(1.0, np.abs(x[p]).max())
        assert z[p] == pytest.approx(np.max(G[lo:hi] @ x[p] - c[lo:hi]), rel=1e-12, abs=1e-14 * scale)
        rs, rv = _ref(G[lo:hi], c[lo:hi])
        if status[p] == OPTIMAL:
            assert rs == 0
            assert z[p] == pytest.approx(rv, rel=1e-9, abs=1e-9)
        elif status[p] == UNBOUNDED:
            assert rs == 3 or (rs == 4 and _descent_ray(G[lo:hi]))
        else:                            # uncertified: allowed, never wrong (the engine falls back)
            pass
    return status


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 4), P=st.integers(1, 12))
def test_random_lps_match_scipy(seed, n, P):
    rng = np.random.default_rng(seed)
    sizes = rng.integers(0, 30, P)
    ptr = np.r_[0, np.cumsum(sizes)]
    G = rng.normal(size=(ptr[-1], n)) * rng.choice([1.0, 1e3], size=(ptr[-1], 1))
    c = rng.normal(size=ptr[-1]) * 10
    x0 = rng.normal(size=(P, n)) * 5
    status = _check(G, c, ptr, x0)
    assert np.all(status != UNCERTIFIED)     # well-conditioned random rows: always certified


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 3))
def test_degenerate_integer_lps(seed, n):
    """Small integer rows: repeated rows, parallel rows, many rows through one vertex."""
    rng = np.random.default_rng(seed)
    P = 8
    sizes = rng.integers(1, 16, P)
    ptr = np.r_[0, np.cumsum(sizes)]
    G = rng.integers(-2, 3, size=(ptr[-1], n)).astype(float)
    c = rng.integers(-2, 3, size=ptr[-1]).astype(float)
    _check(G, c, ptr, rng.integers(-3, 4, size=(P, n)).astype(float))


def test_many_rows_active_at_the_optimum():
    """A highly degenerate vertex: 40 rows all equal to z* at x*, the rest slack; in the
    pairs +g / -g so x* is the unique optimum."""
    rng = np.random.default_rng(1)
    xs, zs = np.array([1.0, -2.0, 0.5]), 0.25
    g = rng.normal(size=(20, 3))
    Gt = np.r_[g, -g]
    ct = Gt @ xs - zs
    Gs = rng.normal(size=(30, 3))
    cs = Gs @ xs - zs + rng.uniform(0.1, 1.0, 30)
    G, c = np.r_[Gt, Gs, Gt], np.r_[ct, cs, ct]             # the active rows twice
    x, z, status, _ = minmax_lp(G, c, np.array([0, len(G)]), np.array([[10.0, 10.0, 10.0]]))
    assert status[0] == OPTIMAL
    assert z[0] == pytest.approx(zs, abs=1e-12)
    np.testing.assert_allclose(x[0], xs, atol=1e-9)


def test_unbounded_empty_and_line_of_optima():
    G = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]])
    c = np.array([0.0, 0.0, 1.0, 1.0, 2.0, 2.0])
    # problem 0: rows x, x + y decrease along (-1, 0): unbounded; problem 1: empty;
    # problem 2: |y| - 1 and |x| - 2: unique optimum (0, 0), value -1 (a degenerate 2-D vertex)
    ptr = np.array([0, 2, 2, 6])
    x, z, status, _ = minmax_lp(G, c, ptr)
    assert status.tolist() == [UNBOUNDED, EMPTY, OPTIMAL]
    assert z[2] == pytest.approx(-1.0)
    # a variable that no row touches: a line of optima, still certified, left at x0
    x, z, status, _ = minmax_lp(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([1.0, 1.0]), np.array([0, 2]),
                                np.array([[3.0, 7.0]]))
    assert status[0] == OPTIMAL and z[0] == pytest.approx(-1.0) and x[0, 1] == 7.0


def test_bad_input():
    G = np.ones((3, 2))
    with pytest.raises(InputError, match="G must"):
        minmax_lp(np.ones((3, 9)), np.ones(3), np.array([0, 3]))
    with pytest.raises(InputError, match="c must"):
        minmax_lp(G, np.ones(2), np.array([0, 3]))
    with pytest.raises(InputError, match="ptr"):
        minmax_lp(G, np.ones(3), np.array([0, 2, 1, 3]))
    with pytest.raises(InputError, match="finite"):
        minmax_lp(G, np.array([1.0, np.nan, 0.0]), np.array([0, 3]))
    with pytest.raises(InputError, match="x0"):
        minmax_lp(G, np.ones(3), np.array([0, 3]), np.ones((2, 2)))
