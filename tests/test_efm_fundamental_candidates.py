import numpy as np
import pytest

from fitmatch.algorithms.efm_candidates import efm_model_candidates
from fitmatch.models import get_model
from fitmatch.models.fundamental import sampson_distance


def sampson_pair_distance(F, a, b):
    return sampson_distance([F], a, b)[:, 0]


def _rank2(rng):
    U, _, Vt = np.linalg.svd(rng.normal(size=(3, 3)))
    return U @ np.diag([1.0, rng.uniform(0.1, 1.0), 0.0]) @ Vt


def _fundamental(kind, rng):
    if kind == "random":
        return _rank2(rng)
    if kind == "parallel":            # pure translation along x: epipoles at infinity
        t = np.array([1.0, 0.0, 0.0])
        return np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    # a camera pair with the epipole inside the image (forward motion)
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    t = np.array([0.05, 0.02, 1.0])
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    a = 0.05
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    Ki = np.linalg.inv(K)
    return Ki.T @ tx @ R @ Ki


def _brute(F, xy1, xy2, d1, d2, T):
    n1, n2 = len(xy1), len(xy2)
    li, ri = np.divmod(np.arange(n1 * n2), n2)
    c = sampson_pair_distance(F, xy1[li], xy2[ri])
    ok = (c < T) & (np.einsum("ij,ij->i", d1[li], d2[ri]) > np.cos(np.pi / 4))
    return li[ok], ri[ok], c[ok]


@pytest.mark.parametrize("kind", ["random", "parallel", "forward"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_epipolar_band_index_equals_brute_force(kind, seed):
    rng = np.random.default_rng(seed)
    F = _fundamental(kind, rng)
    F = F / np.abs(F).max() * rng.uniform(0.1, 10)           # the scale of F must not matter
    xy1 = rng.uniform(0, [640, 480], (300, 2))
    xy2 = rng.uniform(0, [640, 480], (280, 2))
    if kind == "forward":
        e = np.linalg.svd(F.T)[2][-1]
        xy2[:3] = e[:2] / e[2] + rng.normal(0, 0.5, (3, 2))  # points at the epipole
    d1 = np.abs(rng.normal(size=(300, 8)))
    d2 = np.abs(rng.normal(size=(280, 8)))
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    stats = {}
    (l, r, c), = efm_model_candidates(get_model("fundamental"), [F], xy1, xy2, d1, d2, 2.0, stats=stats)
    bl, br, bc = _brute(F, xy1, xy2, d1, d2, 2.0)
    assert len(bl) > 0
    np.testing.assert_array_equal(l, bl)
    np.testing.assert_array_equal(r, br)
    np.testing.assert_allclose(c, bc)
    assert stats["searched"] < 0.5 * len(xy1) * len(xy2)   # an index, not all pairs


def test_sampson_is_harmonic_combination_of_line_distances():
    rng = np.random.default_rng(4)
    F = _rank2(rng)
    x1, x2 = rng.uniform(0, 500, (50, 2)), rng.uniform(0, 500, (50, 2))
    h1, h2 = np.c_[x1, np.ones(50)], np.c_[x2, np.ones(50)]
    r = np.einsum("ij,ij->i", h2, h1 @ F.T)
    l2, l1 = h1 @ F.T, h2 @ F
    d2 = np.abs(r) / np.hypot(l2[:, 0], l2[:, 1])
    d1 = np.abs(r) / np.hypot(l1[:, 0], l1[:, 1])
    np.testing.assert_allclose(sampson_pair_distance(F, x1, x2) ** -2, d1 ** -2 + d2 ** -2, rtol=1e-9)
