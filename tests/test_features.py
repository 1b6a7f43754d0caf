import numpy as np
import pytest

from fitmatch.errors import InputError
from fitmatch.features import detect, load_gray, match_ratio


def textured(seed=0, shape=(240, 320)):
    import cv2
    rng = np.random.default_rng(seed)
    img = (rng.random((shape[0] // 8, shape[1] // 8)) * 255).astype(np.uint8)
    return cv2.resize(img, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def test_translated_image_matches_recover_shift():
    img = textured()
    shifted = np.roll(img, (7, 11), axis=(0, 1))
    f1, f2 = detect(img), detect(shifted)
    assert len(f1) > 50
    np.testing.assert_allclose(np.linalg.norm(f1.descriptors, axis=1), 1, atol=1e-5)
    m = match_ratio(f1, f2, 0.8)
    d = f2.xy[m[:, 1]] - f1.xy[m[:, 0]]
    inside = (f1.xy[m[:, 0], 0] < 300) & (f1.xy[m[:, 0], 1] < 220)
    good = np.abs(d[inside] - [11, 7]).max(axis=1) < 0.5
    assert good.mean() > 0.9


def test_bad_images(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_gray(tmp_path / "missing.png")
    p = tmp_path / "junk.png"
    p.write_bytes(b"not an image")
    with pytest.raises(InputError, match="could not be read"):
        load_gray(p)
    with pytest.raises(InputError, match="empty"):
        load_gray(np.zeros((0, 0)))


def test_blank_image_has_no_features():
    f = detect(np.zeros((64, 64), np.uint8))
    assert len(f) == 0 and f.descriptors.shape == (0, 128)


# ------------------------------------------------------------------------------------------
# exact 2-NN ratio matching by blocked matrix products
# ------------------------------------------------------------------------------------------
from fitmatch.features import Features, nearest_descriptors  # noqa: E402


def unit_rows(rng, n, d=128):
    x = rng.normal(size=(n, d)).astype(np.float32)
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def brute_force_knn(d1, d2, k):
    """Independent reference: float64 distances, ranked by (distance, index)."""
    a, b = d1.astype(np.float64), d2.astype(np.float64)
    D = np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T, 0.0)
    order = np.argsort(D, axis=1, kind="stable")[:, :k]
    return order, np.sqrt(np.take_along_axis(D, order, axis=1))


@pytest.mark.parametrize("k", [1, 2, 3])
def test_nearest_descriptors_equals_brute_force(k):
    rng = np.random.default_rng(1)
    d1, d2 = unit_rows(rng, 300), unit_rows(rng, 257)
    d1[:20] *= 3.0  # non-unit rows too: the screen ranks by distance, not by angle
    ref_i, ref_d = brute_force_knn(d1, d2, k)
    for block in (1 << 26, 4 * 257 * 7):  # one block, and 43 blocks of 7 rows
        idx, dist = nearest_descriptors(d1, d2, k, block_bytes=block)
        np.testing.assert_array_equal(idx, ref_i)
        np.testing.assert_allclose(dist, ref_d, rtol=1e-12, atol=1e-12)


def test_nearest_descriptors_ties_lower_index_first():
    rng = np.random.default_rng(2)
    base = unit_rows(rng, 40)
    d2 = np.concatenate([base, base, base])  # every reference row three times: exact ties
    d1 = unit_rows(rng, 50)
    idx, dist = nearest_descriptors(d1, d2, k=2)
    ref_i, _ = brute_force_knn(d1, base, 1)
    # the nearest is the first copy, the second nearest its second copy (distance equal)
    np.testing.assert_array_equal(idx[:, 0], ref_i[:, 0])
    np.testing.assert_array_equal(idx[:, 1], ref_i[:, 0] + 40)
    np.testing.assert_array_equal(dist[:, 0], dist[:, 1])
    # a query equal to a reference row: distance 0, not a float32 rounding residue
    idx0, dist0 = nearest_descriptors(base[:5], d2, k=1)
    np.testing.assert_array_equal(idx0[:, 0], np.arange(5))
    assert np.all(dist0 == 0)
    # the ratio test rejects features whose two nearest tie
    f1, f2 = Features(np.zeros((50, 2)), d1), Features(np.zeros((120, 2)), d2)
    assert len(match_ratio(f1, f2, 1.0)) == 0


def test_nearest_descriptors_k_capped_and_bad_input():
    rng = np.random.default_rng(3)
    idx, dist = nearest_descriptors(unit_rows(rng, 4), unit_rows(rng, 2), k=5)
    assert idx.shape == (4, 2) and np.all(np.diff(dist, axis=1) >= 0)
    with pytest.raises(InputError, match="equal d"):
        nearest_descriptors(np.zeros((3, 4)), np.zeros((3, 5)))
    with pytest.raises(InputError, match="empty"):
        nearest_descriptors(np.zeros((3, 4)), np.zeros((0, 4)))
    with pytest.raises(InputError, match="k must be"):
        nearest_descriptors(np.zeros((3, 4)), np.zeros((3, 4)), k=0)


def dyadic_rows(rng, n, d=128, levels=4):
    """Rows with entries in {0, 1/4, ..., 1}: every dot product, norm and distance is exact in
    float32 and float64, so exact distance ties are frequent and unambiguous."""
    return (rng.integers(0, levels + 1, size=(n, d)) / levels).astype(np.float32)


def test_nearest_descriptors_exact_ties_and_duplicates_equal_brute_force():
    """Many exact ties (dyadic entries, 8 of 128 dimensions non-zero) and duplicated rows on
    both sides: the kernel returns exactly the float64 brute force ranked by (distance, index)."""
    rng = np.random.default_rng(6)
    d = 128
    d2 = np.zeros((300, d), np.float32)
    d1 = np.zeros((150, d), np.float32)
    for X in (d1, d2):
        for r in range(len(X)):  # sparse dyadic rows: distances take few distinct values
            cols = rng.choice(d, 8, replace=False)
            X[r, cols] = rng.integers(1, 3, 8) / 2.0
    d2[200:260] = d2[:60]           # duplicated reference rows (exact ties at any distance)
    d1[100:130] = d1[:30]           # duplicated queries
    d1[130:150] = d2[rng.choice(300, 20)]  # queries equal to a reference row (distance 0, tied copies)
    for k in (1, 2, 3, 6):
        ref_i, ref_d = brute_force_knn(d1, d2, k)
        for block in (1 << 26, 4 * 300 * 13):
            idx, dist = nearest_descriptors(d1, d2, k, block_bytes=block)
            np.testing.assert_array_equal(idx, ref_i)
            np.testing.assert_array_equal(dist, ref_d)
        np.testing.assert_array_equal(idx[100:130], idx[:30])
    # the ties are real: many rows have their k-th and (k+1)-th neighbours at equal distance
    _, ref_d = brute_force_knn(d1, d2, 3)
    assert np.sum(ref_d[:, 1] == ref_d[:, 2]) > 20


@pytest.mark.parametrize("n2", [5, 67, 68, 69, 132, 200])
def test_nearest_descriptors_planted_nearest_at_every_column(n2):
    """The nearest neighbour planted at each column in turn (first, chunk edges, tail) is found;
    the screen skips whole chunks, so every position relative to the chunks must be covered."""
    rng = np.random.default_rng(7)
    d2 = dyadic_rows(rng, n2, 16)
    q = dyadic_rows(rng, 1, 16)[0]
    d2[np.all(d2 == q, axis=1)] += 0.25  # no accidental copy of the query
    assert np.all(np.linalg.norm(d2.astype(float) - q, axis=1) > 0.25)  # so the planted row is the nearest
    for j in range(n2):
        D = d2.copy()
        D[j] = q
        D[j, 0] += 0.25 if q[0] < 1 else -0.25  # at distance 1/4: nearer than every other row
        d1 = np.repeat(q[None], 3, axis=0)
        ref_i, ref_d = brute_force_knn(d1, D, 2)
        idx, dist = nearest_descriptors(d1, D, 2)
        assert idx[0, 0] == j
        np.testing.assert_array_equal(idx, ref_i)
        np.testing.assert_array_equal(dist, ref_d)


def test_nearest_descriptors_k_above_n2_float64_input_and_empty_queries():
    rng = np.random.default_rng(8)
    d1 = rng.normal(size=(40, 24))  # float64 rows, not float32-representable
    for n2 in (1, 2, 3, 4, 5):
        d2 = rng.normal(size=(n2, 24))
        for k in (n2, n2 + 1, 7):
            ref_i, ref_d = brute_force_knn(d1, d2, min(k, n2))
            idx, dist = nearest_descriptors(d1, d2, k)
            assert idx.shape == (40, min(k, n2))
            np.testing.assert_array_equal(idx, ref_i)
            # the float64 re-rank reads the caller's float64 values, not their float32 copies
            np.testing.assert_allclose(dist, ref_d, rtol=1e-12, atol=1e-12)
    idx, dist = nearest_descriptors(np.zeros((0, 24)), rng.normal(size=(5, 24)), 2)
    assert idx.shape == (0, 2) and dist.shape == (0, 2)
    d1c = d1.copy()
    nearest_descriptors(d1, d1, 2)
    np.testing.assert_array_equal(d1, d1c)  # inputs untouched


def reference_ratio_matches(d1, d2, ratio, mutual=False):
    idx, dist = brute_force_knn(d1, d2, 2)
    keep = dist[:, 0] < ratio * dist[:, 1]
    out = np.stack([np.flatnonzero(keep), idx[keep, 0]], axis=1)
    if mutual:
        back, _ = brute_force_knn(d2, d1, 1)
        out = out[back[out[:, 1], 0] == out[:, 0]]
    return out


@pytest.mark.parametrize("mutual", [False, True])
def test_match_ratio_exact_equals_brute_force_and_bfmatcher(mutual):
    rng = np.random.default_rng(4)
    d1 = unit_rows(rng, 400)
    # 150 planted pairs (noisy copies) among 350 distractors
    d2 = np.concatenate([d1[:150] + 0.05 * unit_rows(rng, 150), unit_rows(rng, 200)]).astype(np.float32)
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    perm = rng.permutation(len(d2))
    d2 = d2[perm]
    f1, f2 = Features(np.zeros((400, 2)), d1), Features(np.zeros((350, 2)), d2)
    for ratio in (0.8, 0.95):
        ex = match_ratio(f1, f2, ratio, mutual=mutual)
        np.testing.assert_array_equal(ex, reference_ratio_matches(d1, d2, ratio, mutual))
        np.testing.assert_array_equal(ex, match_ratio(f1, f2, ratio, mutual=mutual, method="bf"))
    m = match_ratio(f1, f2, 0.8)
    inv = np.argsort(perm)
    assert set(m[:, 0].tolist()) >= set(range(150))  # all planted pairs pass the ratio test
    np.testing.assert_array_equal(m[m[:, 0] < 150, 1], inv[m[m[:, 0] < 150, 0]])


def test_match_ratio_flann_finds_planted_pairs_and_bad_method():
    rng = np.random.default_rng(5)
    d1 = unit_rows(rng, 300)
    d2 = d1 + 0.02 * unit_rows(rng, 300)
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    f1, f2 = Features(np.zeros((300, 2)), d1), Features(np.zeros((300, 2)), d2)
    fl = match_ratio(f1, f2, 0.8, method="flann")
    assert len(fl) >= 0.95 * 300 and np.all(fl[:, 0] == fl[:, 1])
    with pytest.raises(InputError, match="method"):
        match_ratio(f1, f2, 0.8, method="kd")
    with pytest.raises(InputError, match="ratio"):
        match_ratio(f1, f2, 1.5)
    with pytest.raises(InputError, match="descriptor sizes"):
        match_ratio(f1, Features(np.zeros((3, 2)), np.zeros((3, 64), np.float32)))


def test_match_ratio_exact_equals_bfmatcher_on_real_sift(data_dir):
    """Real SIFT (CMP graf, 1500 strongest per image): identical to OpenCV's BFMatcher except
    where the ratio test is decided within float32 rounding (none expected, at most 0.2 %)."""
    from fitmatch.datasets.image_pairs import cmp_homogr

    pair = cmp_homogr("graf")
    f1, f2 = detect(pair.image_a, 1500), detect(pair.image_b, 1500)
    ex = match_ratio(f1, f2, 0.8)
    bf = match_ratio(f1, f2, 0.8, method="bf")
    diff = set(map(tuple, ex.tolist())) ^ set(map(tuple, bf.tolist()))
    _, dist = nearest_descriptors(f1.descriptors, f2.descriptors, 2)
    near_boundary = np.abs(dist[:, 0] / dist[:, 1] - 0.8) < 1e-5
    assert all(near_boundary[i] for i, _ in diff), diff
    assert len(diff) <= 0.002 * len(f1)
    assert len(ex) > 100
    np.testing.assert_array_equal(ex, reference_ratio_matches(f1.descriptors, f2.descriptors, 0.8))


def test_load_gray_float_colour_scaled_before_conversion():
    rng = np.random.default_rng(0)
    u8 = rng.integers(0, 256, (6, 7, 3), dtype=np.uint8)
    grey = load_gray(u8 / 255.0)   # a float colour image in [0, 1] (matplotlib's imread)
    assert grey.dtype == np.uint8 and grey.max() > 100
    assert np.abs(grey.astype(int) - load_gray(u8)).max() <= 1
