import numpy as np
import pytest

from fitmatch import InputError, efm
from fitmatch.datasets.synthetic import synthetic_pair
from fitmatch.features import appearance_ok, match_ratio

KW = dict(threshold=2.0, label_cost=40.0, seed=0, variant="efm1", n_proposals=50, restarts=1, polish_proposals=0)


def test_sbr_matching_passed_explicitly_gives_the_default_run():
    f1, f2, H, gt = synthetic_pair(n=120, seed=0)
    a = efm(f1, f2, **KW)
    m = match_ratio(f1, f2, 0.8)
    b = efm(f1, f2, initial_matches=(m[:, 0], m[:, 1]), **KW)
    np.testing.assert_array_equal(a.matches, b.matches)
    np.testing.assert_array_equal(a.initial_matches, b.initial_matches)
    assert a.energy == b.energy


def test_start_from_another_matchers_matches():
    # repeated texture: the ratio test keeps few of the true matches; a user's matcher gives 25 true
    # and 25 wrong ones, and EFM re-matches all features from there
    f1, f2, H, gt = synthetic_pair(n=150, seed=3, repeated=60)
    rng = np.random.default_rng(0)
    good = gt[rng.choice(len(gt), 25, replace=False)]
    left_free = np.setdiff1d(np.arange(len(f1)), good[:, 0])
    bad = np.stack([rng.choice(left_free, 25, replace=False), rng.integers(0, len(f2), 25)], axis=1)
    user = np.vstack([good, bad])
    res = efm(f1, f2, initial_matches=user, **{**KW, "label_cost": 20.0})
    kept = user[appearance_ok(f1.descriptors[user[:, 0]], f2.descriptors[user[:, 1]])]
    np.testing.assert_array_equal(res.initial_matches, kept[np.argsort(kept[:, 0])])
    found = {tuple(x) for x in res.matches.tolist()}
    tp = sum(tuple(x) in found for x in gt.tolist())
    assert tp >= 0.9 * len(gt) and len(res.matches) - tp <= 0.05 * len(gt)


def test_bad_initial_matches():
    f1, f2, H, gt = synthetic_pair(n=60, seed=1)
    with pytest.raises(InputError, match="must be in"):
        efm(f1, f2, initial_matches=([0, 1, 2, 3], [0, 1, 2, len(f2)]), **KW)
    with pytest.raises(InputError, match="repeats a left"):
        efm(f1, f2, initial_matches=np.array([[0, 0], [0, 1], [2, 2], [3, 3]]), **KW)
    with pytest.raises(InputError, match="equal length"):
        efm(f1, f2, initial_matches=([0, 1], [0]), **KW)
    with pytest.raises(InputError, match="integer"):
        efm(f1, f2, initial_matches=np.array([[0.5, 1.0]] * 4), **KW)
    with pytest.raises(InputError, match="noinit"):
        efm(f1, f2, initial_matches=gt, **{**KW, "variant": "noinit"})
    with pytest.raises(InputError, match="at least 4"):
        efm(f1, f2, initial_matches=gt[:3], **KW)
