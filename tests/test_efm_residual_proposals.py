"""EFM-F's residual proposals: models of the SBR matches the current models leave unexplained."""

import numpy as np
import pytest

from fitmatch import InputError, efm
from fitmatch.algorithms.efm.proposals import residual_proposals
from fitmatch.datasets.synthetic import planted_motions
from fitmatch.models import get_model
from fitmatch.models.fundamental import sampson_distance

M = get_model("fundamental")


def motion_medians(F, src, dst, lab):
    return [float(np.median(sampson_distance([F], src[lab == k], dst[lab == k])[:, 0])) for k in (1, 2, 3)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_residual_proposals_find_the_motions_the_current_models_miss(seed):
    src, dst, lab, Fs = planted_motions(seed=seed, n_motions=3, per_motion=60, n_outliers=60, noise=0.3)
    props = residual_proposals(M, src, dst, [Fs[0]], 1.0, 3, np.random.default_rng(seed))
    assert 2 <= len(props) <= 3
    med = np.array([motion_medians(F, src, dst, lab) for F in props])      # (proposals, motions)
    # motions 2 and 3 (not explained by the current model) each get a proposal within the noise
    assert med[:, 1].min() < 0.5 and med[:, 2].min() < 0.5
    # the pool leaves out motion 1's matches: no proposal is fitted to them
    assert np.all(med[:, 0] > 1.0)
    for F in props:
        assert np.linalg.matrix_rank(F, tol=1e-9 * np.abs(F).max()) == 2


def test_residual_proposals_stop_when_the_rest_is_outliers():
    src, dst, lab, Fs = planted_motions(seed=3, n_motions=3, per_motion=60, n_outliers=60, noise=0.3)
    # every motion explained: the pool is the 60 uniform outliers, no 15-match model among them
    assert residual_proposals(M, src, dst, Fs, 1.0, 3, np.random.default_rng(0)) == []
    # a smaller bound on the support, or on the number of models, is honoured
    assert len(residual_proposals(M, src, dst, [], 1.0, 1, np.random.default_rng(0))) == 1
    assert residual_proposals(M, src[:20], dst[:20], [], 1.0, 3, np.random.default_rng(0), min_support=21) == []


def test_efm_residual_proposals_option():
    from test_efm_fundamental import KW, motion_features

    from fitmatch.algorithms.efm.driver import EFM_DEFAULTS

    f1, f2, gt, lab, Fs = motion_features(seed=1)
    a = efm(f1, f2, seed=0, residual_proposals=2, **KW)
    b = efm(f1, f2, seed=0, residual_proposals=2, **KW)
    assert a.energy == b.energy and np.array_equal(a.matches, b.matches)
    assert a.parameters["residual_proposals"] == 2
    assert efm(f1, f2, seed=0, **KW).parameters["residual_proposals"] == EFM_DEFAULTS["fundamental"]["residual_proposals"]
    e = [s["energy"] for s in a.energy_trace if s["step"] != "E2 of EFM1 result"]
    assert len(e) > 2
    with pytest.raises(InputError, match="residual_proposals"):
        efm(f1, f2, residual_proposals=-1, **KW)
