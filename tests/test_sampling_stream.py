"""The compiled sample drawers of fitmatch.models.sampling against numpy's Generator itself:
the same indices and the same generator state afterwards, for many seeds, populations (both
sides of numpy's 10000 and pop // 50 switches between Floyd's algorithm and a tail shuffle),
sample sizes, and with other draws before and after (a buffered 32-bit half word or not)."""

import numpy as np
import pytest

from fitmatch.geometry.graph import delaunay_edges, neighbour_lists
from fitmatch.models.sampling import (choice_without_replacement, draw_minimal_samples, draw_pool_samples,
                                      draw_seeded_samples, lists_to_csr)


def _pair(seed, prelude):
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    for g in (a, b):
        if prelude % 2:
            g.integers(7)                                 # one 32-bit word: a half word stays buffered
        if prelude % 3 == 0:
            g.random()                                    # a 64-bit draw
        if prelude % 5 == 0:
            g.integers(0, 2**32, dtype=np.uint32, size=3)
    return a, b


def _same_state(a, b):
    assert a.bit_generator.state == b.bit_generator.state
    assert a.integers(1000, size=5).tolist() == b.integers(1000, size=5).tolist()   # and after
    assert a.random() == b.random()


POPS = [1, 2, 7, 8, 50, 51, 101, 1000, 9999, 10000, 10001, 10049, 10050, 10099, 10100, 20000, 2**31]


@pytest.mark.parametrize("pop", POPS)
def test_choice_matches_numpy(pop):
    ks = {0, 1, 2, 3, 4, 7, 8, 33, pop // 50 - 1, pop // 50, pop // 50 + 1, pop - 1, pop}
    for k in sorted(k for k in ks if 0 <= k <= min(pop, 3000)):
        for seed in range(6):
            a, b = _pair(seed, seed + k)
            got = choice_without_replacement(a, pop, k)
            want = b.choice(pop, k, replace=False)
            assert got.dtype == want.dtype and np.array_equal(got, want), (pop, k, seed)
            _same_state(a, b)


def test_choice_is_a_uniform_subset():
    # not only numpy's stream: every 3-subset of 6 about equally often, in every order
    rng = np.random.default_rng(1)
    counts = {}
    for _ in range(12000):
        t = tuple(choice_without_replacement(rng, 6, 3).tolist())
        assert len(set(t)) == 3
        counts[t] = counts.get(t, 0) + 1
    assert len(counts) == 120
    assert 50 < min(counts.values()) and max(counts.values()) < 150     # mean 100, sd 10


def _scene(n, seed):
    xy = np.random.default_rng(100 + seed).uniform(0, 500, (n, 2))
    xy[5] = xy[4]                                         # a repeated point, as in AdelaideRMF
    return neighbour_lists(n, delaunay_edges(xy), 2 if seed % 2 else 3)


@pytest.mark.parametrize("s", [4, 7])
def test_minimal_samples_match_the_loop(s):
    for seed in range(8):
        n = [9, 30, 150, 600][seed % 4]
        nbrs = _scene(n, seed)
        if seed % 4 == 0:                                 # some sites with too few neighbours
            nbrs = [c[:s - 2] if i % 3 == 0 else c for i, c in enumerate(nbrs)]
        ptr, ind = lists_to_csr(nbrs)
        for local in (True, False):
            a, b = _pair(seed, seed + s)
            got = draw_minimal_samples(a, 40, s, n, *((ptr, ind) if local else ()))
            want = np.empty((40, s), np.int64)
            for r in range(40):
                if local:
                    i = int(b.integers(n))
                    cand = nbrs[i]
                    if len(cand) >= s - 1:
                        want[r] = np.r_[i, b.choice(cand, s - 1, replace=False)]
                        continue
                want[r] = b.choice(n, s, replace=False)
            assert np.array_equal(got, want), (seed, local)
            _same_state(a, b)


def test_pool_and_seeded_samples_match_the_loop():
    for seed in range(10):
        n = [12, 80, 400][seed % 3]
        nbrs = _scene(n, seed)
        ptr, ind = lists_to_csr(nbrs)
        s = 4 + 3 * (seed % 2)
        pool = np.flatnonzero(np.random.default_rng(seed).random(n) < 0.5)
        if len(pool) < s:
            continue
        a, b = _pair(seed, seed)
        got = draw_pool_samples(a, pool, 25, s)
        want = np.array([b.choice(pool, s, replace=False) for _ in range(25)])
        assert np.array_equal(got, want)
        n_seeds = [1, 30, 100][seed % 3]
        got = draw_seeded_samples(a, pool, n_seeds, s, ptr, ind)
        want = [np.r_[i, b.choice(nbrs[i], s - 1, replace=False)]
                for i in b.choice(pool, n_seeds) if len(nbrs[i]) >= s - 1]
        assert np.array_equal(got, np.array(want, dtype=np.int64).reshape(-1, s))
        _same_state(a, b)
    a, b = _pair(0, 1)                                    # one seed only: numpy draws no word for it
    got = draw_seeded_samples(a, np.array([3]), 5, 4, ptr, ind)
    want = [np.r_[i, b.choice(nbrs[i], 3, replace=False)] for i in b.choice(np.array([3]), 5)]
    assert np.array_equal(got, np.array(want))
    _same_state(a, b)


def test_bad_arguments():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="k must be"):
        choice_without_replacement(rng, 5, 6)
    with pytest.raises(ValueError, match="population"):
        choice_without_replacement(rng, 0, 0)
    with pytest.raises(ValueError, match="indptr"):
        draw_minimal_samples(rng, 3, 4, 10, np.zeros(3, int), np.zeros(0, int))


def test_the_public_generator_route_gives_the_same_stream(tmp_path):
    # without numba's internal next_uint32 the kernels read the same words through
    # Generator.integers; compiled afresh (own cache directory) with that name gone
    import os
    import subprocess
    import sys

    code = (
        "import numba.np.random.generator_methods, numba.np.random.legacy\n"
        "import numba.np.random.generator_core as core\n"
        "del core.next_uint32\n"
        "import numpy as np\n"
        "from fitmatch.models import sampling\n"
        "assert sampling._next_uint32 is None\n"
        "for seed, pop, k in [(0, 50, 7), (1, 20000, 500), (2, 3, 3), (3, 1000, 1)]:\n"
        "    a, b = np.random.default_rng(seed), np.random.default_rng(seed)\n"
        "    b.integers(9)\n"
        "    a.integers(9)\n"
        "    x = sampling.choice_without_replacement(a, pop, k)\n"
        "    y = b.choice(pop, k, replace=False)\n"
        "    assert np.array_equal(x, y), (seed, pop, k)\n"
        "    assert a.random() == b.random()\n"
        "print('ok')\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
