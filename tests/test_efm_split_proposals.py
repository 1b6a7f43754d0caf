"""EFM-F's split proposals: a model that merges two motions, split in two on its own matches."""

import numpy as np
import pytest

from fitmatch import InputError, efm
from fitmatch.algorithms.efm.proposals import split_proposals
from fitmatch.datasets.synthetic import planted_motions
from fitmatch.models import get_model
from fitmatch.models.fundamental import eight_point, refine_fundamental, sampson_distance

M = get_model("fundamental")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_split_proposals_separate_two_motions_under_one_label(seed):
    src, dst, lab, Fs = planted_motions(seed=seed, n_motions=2, per_motion=60, n_outliers=0, noise=0.2)
    # one merged model (the 8-point + LM fit of both motions together) explains neither motion
    merged = refine_fundamental(eight_point(src, dst), src, dst)
    assert min(np.median(sampson_distance([merged], src[lab == k], dst[lab == k])) for k in (1, 2)) > 1.0
    props = split_proposals(M, src, dst, np.zeros(len(src), int), 0.5, 1, np.random.default_rng(seed))
    assert 1 <= len(props) <= 2
    med = np.array([[np.median(sampson_distance([F], src[lab == k], dst[lab == k])) for k in (1, 2)]
                    for F in props])
    # each motion gets a proposal within the noise
    assert med[:, 0].min() < 0.4 and med[:, 1].min() < 0.4


def test_split_proposals_only_the_largest_labels_and_only_when_large_enough():
    src, dst, lab, Fs = planted_motions(seed=4, n_motions=3, per_motion=60, n_outliers=0, noise=0.2)
    labels = lab - 1                              # each motion its own label
    one = split_proposals(M, src, dst, labels, 0.5, 1, np.random.default_rng(0))
    # a label that is one motion yields that motion (first cascade step) and nothing else of 15 inliers
    assert len(one) == 1
    assert split_proposals(M, src, dst, labels, 0.5, 0, np.random.default_rng(0)) == []
    # fewer than 2 · min_support matches under a label: not split
    assert split_proposals(M, src[:25], dst[:25], np.zeros(25, int), 0.5, 1, np.random.default_rng(0)) == []


def test_efm_split_proposals_option():
    from test_efm_fundamental import KW, motion_features

    from fitmatch.algorithms.efm.driver import EFM_DEFAULTS

    f1, f2, gt, lab, Fs = motion_features(seed=1)
    base = efm(f1, f2, seed=0, **KW)
    assert base.parameters["split_proposals"] == EFM_DEFAULTS["fundamental"]["split_proposals"]
    off = efm(f1, f2, seed=0, split_proposals=0, **KW)
    assert off.energy == base.energy and np.array_equal(off.matches, base.matches)
    a = efm(f1, f2, seed=0, split_proposals=2, **KW)
    b = efm(f1, f2, seed=0, split_proposals=2, **KW)
    assert a.energy == b.energy and np.array_equal(a.matches, b.matches)
    assert a.parameters["split_proposals"] == 2
    assert len(a.models) >= 2                     # both planted motions
    with pytest.raises(InputError, match="split_proposals"):
        efm(f1, f2, split_proposals=-1, **KW)
