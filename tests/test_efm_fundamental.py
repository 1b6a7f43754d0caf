import numpy as np
import pytest

from scipy.optimize import linear_sum_assignment

from fitmatch import Features, InputError, efm
from fitmatch.features import appearance_ok
from fitmatch.datasets.synthetic import planted_motions
from fitmatch.models.fundamental import sampson_distance

# one run (no screening of further candidate runs); T, β, residual proposals: the F defaults
KW = dict(model="fundamental", restarts=1, screen_runs=1, n_proposals=200)
# the core alternation alone (no residual proposals, the appearance gate Q alone: 12 copies of one
# descriptor exceed any small descriptor rank) at T = 2, β = 30
CORE = dict(KW, threshold=2.0, label_cost=30.0, residual_proposals=0, descriptor_rank=0)


def motion_features(seed=0, n_motions=2, per_motion=70, repeated=12, dim=32):
    """Features of a planted multi-motion scene: true pairs share a descriptor (jittered); ``repeated``
    pairs of each motion share one descriptor with each other (repetitive texture: the ratio test
    rejects them; on one epipolar band two of them can swap, which F cannot tell apart); the outlier positions get random descriptors on both sides."""
    src, dst, lab, Fs = planted_motions(seed=seed, n_motions=n_motions, per_motion=per_motion, n_outliers=40,
                                        noise=0.3)
    rng = np.random.default_rng(seed + 100)
    n = len(src)
    base = np.abs(rng.normal(size=(n, dim)))
    for k in range(1, n_motions + 1):
        idx = np.flatnonzero(lab == k)[:repeated]
        base[idx] = base[idx[0]]
    base /= np.linalg.norm(base, axis=1, keepdims=True)

    def jitter(b):
        x = np.abs(b + rng.normal(0, 0.04, b.shape))
        return x / np.linalg.norm(x, axis=1, keepdims=True)

    d1, d2 = jitter(base), jitter(base)
    d2[lab == 0] = jitter(np.abs(rng.normal(size=((lab == 0).sum(), dim))))
    perm = rng.permutation(n)
    f1 = Features(src, d1.astype(np.float32), (480, 640))
    f2 = Features(dst[perm], d2[perm].astype(np.float32), (480, 640))
    inv = np.argsort(perm)
    gt = np.stack([np.flatnonzero(lab > 0), inv[np.flatnonzero(lab > 0)]], axis=1)
    return f1, f2, gt, lab, Fs


def planted_matching(f1, f2, Fs, T):
    """The best one-to-one matching under the planted motions (a brute-force oracle): a pair costs
    its Sampson distance under the nearest planted F if that is below T and the appearance gate
    passes (Q = 0), a left feature left unmatched costs T; the least total cost by linear assignment.
    Its wrong pairs are the scene's ambiguity by construction: an outlier's position within T of a
    planted epipolar line of an appearance-compatible right feature, or a decoy nearer to that line
    than the true partner, is preferred by any matcher that knows the true motions."""
    I, J = np.meshgrid(np.arange(len(f1)), np.arange(len(f2)), indexing="ij")
    I, J = I.ravel(), J.ravel()
    d = np.min([sampson_distance([F], f1.xy[I], f2.xy[J])[:, 0] for F in Fs], axis=0)
    ok = appearance_ok(f1.descriptors[I], f2.descriptors[J]) & (d < T)
    C = np.full((len(f1), len(f2) + len(f1)), 1e9)
    C[I[ok], J[ok]] = d[ok]
    C[np.arange(len(f1)), len(f2) + np.arange(len(f1))] = T      # unmatched
    r, c = linear_sum_assignment(C)
    return {(a, b) for a, b in zip(r.tolist(), c.tolist()) if b < len(f2)}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_efm_fundamental_finds_every_motion_and_rematches_the_repeated_texture(seed):
    f1, f2, gt, lab, Fs = motion_features()
    res = efm(f1, f2, seed=seed, **CORE)
    assert res.model == "fundamental"
    for F in res.models:
        assert np.linalg.matrix_rank(F, tol=1e-9 * np.abs(F).max()) == 2
    for k in (1, 2):
        sel = gt[lab[gt[:, 0]] == k]
        med = [np.median(sampson_distance([F], f1.xy[sel[:, 0]], f2.xy[sel[:, 1]])[:, 0]) for F in res.models]
        assert min(med) < 0.6
    found = {tuple(x) for x in res.matches.tolist()}
    tp = sum(tuple(x) in found for x in gt.tolist())
    sbr = {tuple(x) for x in res.initial_matches.tolist()}
    tp_sbr = sum(tuple(x) in sbr for x in gt.tolist())
    assert tp >= 0.9 * len(gt) and tp > tp_sbr + 10
    # as precise as the best matching under the planted motions (17 wrong pairs of 146 on this
    # scene, by construction), up to |gt|/20 = 7 band-edge pairs that the fitted (not planted)
    # models can admit or drop
    oracle = planted_matching(f1, f2, Fs, CORE["threshold"])
    wrong_oracle = len(oracle - {tuple(x) for x in gt.tolist()})
    assert len(res.matches) - tp <= wrong_oracle + len(gt) / 20
    # every returned match is within T of its model (Sampson) and passes the appearance gate
    for h, F in enumerate(res.models):
        m = res.matches[res.labels == h]
        assert np.all(sampson_distance([F], f1.xy[m[:, 0]], f2.xy[m[:, 1]])[:, 0] < res.parameters["threshold"])
    e = [s["energy"] for s in res.energy_trace if s["step"] != "E2 of EFM1 result"]
    assert res.candidate_stats["searched"] < 0.5 * len(f1) * len(f2) * res.candidate_stats["calls"]
    assert len(e) > 2


def test_efm_fundamental_defaults_find_every_motion():
    """The default call (residual proposals and the descriptor rank on): every motion within the noise,
    ≥ 90 % of the true pairs the descriptor rank admits, every match within T. (Repeated-texture pairs on one epipolar band can swap at equal cost, so the
    number of swapped pairs depends on the path and is not bounded here.)"""
    f1, f2, gt, lab, Fs = motion_features()
    res = efm(f1, f2, seed=0, **KW)
    assert res.parameters["residual_proposals"] > 0
    for k in (1, 2):
        sel = gt[lab[gt[:, 0]] == k]
        assert min(np.median(sampson_distance([F], f1.xy[sel[:, 0]], f2.xy[sel[:, 1]])[:, 0]) for F in res.models) < 0.6
    # the default descriptor rank k admits a true pair only if its right descriptor is among the k
    # nearest of the left one (brute force here): the 12 copies of a repeated descriptor exceed it
    k = res.parameters["descriptor_rank"]
    dist = np.linalg.norm(f1.descriptors[gt[:, 0], None, :] - f2.descriptors[None, :, :], axis=2)
    ranked = (dist < dist[np.arange(len(gt)), gt[:, 1]][:, None]).sum(axis=1) < k if k else np.ones(len(gt), bool)
    assert ranked.sum() >= 0.8 * len(gt)
    found = {tuple(x) for x in res.matches.tolist()}
    assert sum(tuple(x) in found for x in gt[ranked].tolist()) >= 0.9 * ranked.sum()
    for h, F in enumerate(res.models):
        m = res.matches[res.labels == h]
        assert np.all(sampson_distance([F], f1.xy[m[:, 0]], f2.xy[m[:, 1]])[:, 0] < res.parameters["threshold"])


def test_efm_fundamental_is_deterministic_per_seed():
    f1, f2, gt, lab, Fs = motion_features(seed=1, n_motions=1, per_motion=60)
    a = efm(f1, f2, seed=3, variant="efm1", **KW)
    b = efm(f1, f2, seed=3, variant="efm1", **KW)
    np.testing.assert_array_equal(a.matches, b.matches)
    assert a.energy == b.energy


def test_efm_fundamental_feature_count_rule():
    """label_cost="n/K" for F is β = T·min(|F_l|, |F_r|)/K: the same run as that number given."""
    f1, f2, gt, lab, Fs = motion_features(seed=1, n_motions=2, per_motion=50)
    kw = dict(CORE, n_proposals=60, max_iterations=2)
    kw.pop("label_cost")
    a = efm(f1, f2, label_cost="n/8", **kw)
    beta = kw["threshold"] * min(len(f1), len(f2)) / 8
    b = efm(f1, f2, label_cost=beta, **kw)
    assert a.parameters["label_cost"] == pytest.approx(beta) and a.parameters["label_cost_rule"] == "n/8"
    assert a.energy == b.energy and np.array_equal(a.matches, b.matches)
    assert a.energy_trace[-1]["label"] == pytest.approx(beta * len(a.models))
    with pytest.raises(InputError, match="label_cost"):
        efm(f1, f2, model="fundamental", label_cost="n/0")


def test_efm_fundamental_bad_input():
    f1, f2, gt, lab, Fs = motion_features(seed=2, n_motions=1, per_motion=30)
    with pytest.raises(InputError, match="model"):
        efm(f1, f2, model="affine")
    with pytest.raises(InputError, match="label_cost rules"):
        efm(f1, f2, model="fundamental", label_cost="support")
    with pytest.raises(InputError, match="proposals"):
        efm(f1, f2, model="fundamental", proposals=[np.eye(3)])
    with pytest.raises(InputError, match="noinit"):
        efm(f1, f2, model="fundamental", variant="noinit")
    with pytest.raises(InputError, match="final_fit"):
        efm(f1, f2, model="fundamental", final_refit=2.0, final_fit="lsq")


def test_efm_screen_runs_continue_the_runs_of_lowest_first_pearl_energy():
    """screen_runs=K with restarts=R: the R runs continued are those of the K candidate streams whose
    first PEARL step (the one that run takes, on the SBR matching) reaches the lowest E1, and each
    continues exactly as that run of a call with restarts=K (same final energy)."""
    f1, f2, gt, lab, Fs = motion_features(seed=2, n_motions=2, per_motion=50)
    kw = {k: v for k, v in KW.items() if k not in ("restarts", "screen_runs")}
    kw.update(variant="efm1", residual_proposals=0)
    first = {}

    def note(e):  # E1 after each run's first PEARL step (rejected or not: the lower one is kept)
        if e["step"].startswith("pearl") and e["restart"] not in first:
            first[e["restart"]] = e["energy"]

    full = efm(f1, f2, seed=4, restarts=4, screen_runs=4, progress=note, **kw)
    assert sorted(first) == [0, 1, 2, 3]
    keep = sorted(np.argsort([first[c] for c in range(4)], kind="stable")[:2].tolist())
    screened = efm(f1, f2, seed=4, restarts=2, screen_runs=4, **kw)
    assert screened.restart_energies == [full.restart_energies[c] for c in keep]
    assert screened.energy == min(full.restart_energies[c] for c in keep) >= full.energy
    assert screened.energy_trace[-1]["restart"] in keep
    # screen_runs at (or below) restarts is the plain call, bit for bit
    plain = efm(f1, f2, seed=4, restarts=2, screen_runs=2, **kw)
    same = efm(f1, f2, seed=4, restarts=2, screen_runs=1, **kw)
    assert plain.restart_energies == same.restart_energies == full.restart_energies[:2]
    np.testing.assert_array_equal(plain.matches, same.matches)
    # the default screens EFM_DEFAULTS[model]["screen_per_restart"] candidates per kept run (F: > 1)
    from fitmatch.algorithms.efm.driver import EFM_DEFAULTS

    k = EFM_DEFAULTS["fundamental"]["screen_per_restart"]
    default = efm(f1, f2, seed=4, restarts=1, **kw)
    assert k > 1 and default.parameters["screen_runs"] == k and len(default.restart_energies) == 1
    if k <= 4:  # the candidate of lowest first-step E1 among the first k of the 4 above continues
        best = int(np.argmin([first[c] for c in range(k)]))
        assert default.restart_energies == [full.restart_energies[best]]
    # EF has no PEARL step on a fixed matching to screen by: one run, as asked
    ef = efm(f1, f2, seed=4, restarts=1, screen_runs=4, **dict(kw, variant="ef"))
    assert ef.parameters["screen_runs"] == 1 and len(ef.restart_energies) == 1


def test_efm_homography_default_screens_no_further_runs():
    from fitmatch.datasets.synthetic import synthetic_pair

    f1, f2, H, gt = synthetic_pair(n=80, seed=1)
    res = efm(f1, f2, seed=0, restarts=2, n_proposals=30, polish_proposals=0)
    assert res.parameters["screen_runs"] == 2 and len(res.restart_energies) == 2
