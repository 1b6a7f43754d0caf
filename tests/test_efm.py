"""EFM1 / EFM2 / EF / noinit on synthetic pairs with a known homography."""

import numpy as np
import pytest

from fitmatch.algorithms.efm import _Problem, _State, _triplets, efm, synthetic_pair
from fitmatch.errors import InputError
from fitmatch.evaluation.ground_truth import ground_truth
from fitmatch.evaluation.roc import gq_per_model, roc_attributes
from fitmatch.features import Features


@pytest.fixture(scope="module")
def easy():
    # repeated texture: 40 inliers share a descriptor, so the ratio test drops them
    return synthetic_pair(n=250, seed=0, repeated=40, noise=0.25)


def _monotone(trace):
    seg = []
    for s in trace:
        if s["step"] == "E2 of EFM1 result":
            seg = []
        seg.append(s["energy"])
    return all(b <= a + 1e-9 * max(1, abs(a)) for a, b in zip(seg, seg[1:]))


@pytest.mark.parametrize("variant", ["efm1", "efm2"])
def test_efm_recovers_ground_truth(easy, variant):
    f1, f2, H, planted = easy
    res = efm(f1, f2, threshold=2.0, label_cost=40.0, seed=0, variant=variant, n_proposals=100)
    gt = ground_truth(f1, f2, [H], threshold=2.0, n_restarts=2)
    roc = roc_attributes(res.matches, gt.matches, len(f1), len(f2))
    assert roc.TPR >= 0.97 and roc.FP <= 3
    assert len(res.models) == 1 and np.all(res.labels == 0)
    assert gq_per_model(res.models, gt.models, f1.xy, f2.xy, gt.matches, gt.labels)[0] < 1.02
    assert _monotone(res.energy_trace)
    # EFM finds the repeated-texture matches the SBR matching misses
    assert len(res.matches) > len(res.initial_matches)


def test_energy_bookkeeping_matches_the_assignment_engine(easy):
    """E1 computed by efm equals energy (7) as the GAP engine reports it for the same models."""
    from fitmatch.assignment import ls_gap

    f1, f2, H, _ = easy
    P = _Problem(f1, f2, 2.0, 40.0, 0.5, 0)
    models = [H, H @ np.array([[1, 0, 3.0], [0, 1, 0], [0, 0, 1]])]
    li, ri, mi, c = _triplets(P.candidates(models))
    r = ls_gap(P.n1, P.n2, li, ri, mi, c, 2.0, 40.0, n_models=2)
    s = _State(np.asarray(r.match_left), np.where(r.match_left >= 0, r.match_model, -1), models)
    assert P.energy(s, smooth=False)["energy"] == pytest.approx(r.energy, rel=1e-9)


def test_ef_and_noinit(easy):
    f1, f2, H, planted = easy
    ef = efm(f1, f2, threshold=2.0, label_cost=40.0, seed=0, variant="ef", n_proposals=100)
    full = efm(f1, f2, threshold=2.0, label_cost=40.0, seed=0, variant="efm2", n_proposals=100)
    assert len(ef.matches) <= len(ef.initial_matches)  # EF only keeps SBR matches
    assert len(full.matches) > len(ef.matches)
    ni = efm(f1, f2, threshold=2.0, label_cost=40.0, seed=0, variant="noinit", n_proposals=150)
    roc = roc_attributes(ni.matches, planted, len(f1), len(f2))
    assert roc.TPR > 0.9 and _monotone(ni.energy_trace)
    assert len(ni.initial_matches) == 0


def test_two_planes_efm2():
    Ha = np.array([[1.0, 0.0, 10.0], [0.0, 1.0, 5.0], [0.0, 0.0, 1.0]])
    Hb = np.array([[0.9, 0.1, 300.0], [0.0, 1.1, -20.0], [0.0, 0.0, 1.0]])
    fa, fb, _, ga = synthetic_pair(n=150, seed=5, H=Ha, size=300, n_outliers_left=10, n_outliers_right=10)
    fc, fd, _, gb = synthetic_pair(n=150, seed=6, H=Hb, size=300, n_outliers_left=10, n_outliers_right=10)
    sh = np.array([[1, 0, 400.0], [0, 1, 0], [0, 0, 1]])
    from fitmatch.geometry.homography import apply_homography

    f1 = Features(np.vstack([fa.xy, apply_homography(sh, fc.xy)]), np.vstack([fa.descriptors, fc.descriptors]))
    f2 = Features(np.vstack([fb.xy, fd.xy]), np.vstack([fb.descriptors, fd.descriptors]))
    planted = np.vstack([ga, gb + [len(fa), len(fb)]])
    res = efm(f1, f2, threshold=2.0, label_cost=40.0, seed=1, variant="efm2", n_proposals=200)
    roc = roc_attributes(res.matches, planted, len(f1), len(f2))
    assert len(res.models) == 2 and roc.TPR >= 0.95 and roc.FP <= 5
    # labels split along the planes
    lab_a = res.labels[res.matches[:, 0] < len(fa)]
    lab_b = res.labels[res.matches[:, 0] >= len(fa)]
    assert len(np.unique(lab_a)) == 1 and len(np.unique(lab_b)) == 1 and lab_a[0] != lab_b[0]


def test_reproducible_and_inputs_untouched(easy):
    f1, f2, _, _ = easy
    xy, d = f1.xy.copy(), f1.descriptors.copy()
    a = efm(f1, f2, label_cost=40.0, seed=3, variant="efm1", n_proposals=60)
    b = efm(f1, f2, label_cost=40.0, seed=3, variant="efm1", n_proposals=60)
    assert np.array_equal(a.matches, b.matches) and a.energy == b.energy
    assert np.array_equal(f1.xy, xy) and np.array_equal(f1.descriptors, d)


def test_bad_input(easy):
    f1, f2, _, _ = easy
    with pytest.raises(InputError, match="threshold"):
        efm(f1, f2, threshold=0.0)
    with pytest.raises(InputError, match="threshold"):
        efm(f1, f2, threshold=-1.0)
    with pytest.raises(InputError, match="descriptor sizes"):
        efm(f1, Features(f2.xy, f2.descriptors[:, :16]))
    with pytest.raises(InputError, match="at least"):
        efm(Features(f1.xy[:3], f1.descriptors[:3]), f2)
    with pytest.raises(InputError, match="variant"):
        efm(f1, f2, variant="efm3")
    with pytest.raises(InputError, match="Features"):
        efm(f1.xy, f2)
    # no usable initial matching: clear error, no fallback
    rng = np.random.default_rng(0)
    d = np.abs(rng.normal(size=(20, 8))).astype(np.float32)
    d1, d2 = d.copy(), d.copy()
    d1[:, 4:] = 0
    d2[:, :4] = 0  # every pair orthogonal: Q = inf for all, no pair can be matched
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    g = Features(rng.uniform(0, 100, (20, 2)), d1)
    h = Features(rng.uniform(0, 100, (20, 2)), d2)
    with pytest.raises(InputError, match="SBR"):
        efm(g, h, variant="efm1")


def test_detect_rejects_unreadable_and_empty(tmp_path):
    from fitmatch.features import detect

    with pytest.raises(InputError):
        detect(tmp_path / "missing.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(InputError):
        detect(bad)
    with pytest.raises(InputError):
        detect(np.zeros((0, 0), np.uint8))


def test_cli_match_smoke(data_dir, tmp_path):
    """Real-data smoke test of ``fitmatch match`` (Graffiti 1 -> 2, 800 features)."""
    import json

    from click.testing import CliRunner

    from fitmatch.cli import main

    d = data_dir / "oxford_graf"
    out, png = tmp_path / "out.json", tmp_path / "out.png"
    r = CliRunner().invoke(main, ["match", str(d / "img1.png"), str(d / "img2.png"), "--max-features", "800",
                                  "--proposals", "100", "--restarts", "2", "--json", str(out), "--plot", str(png)])
    assert r.exit_code == 0, r.output
    j = json.loads(out.read_text())
    assert len(j["matches"]) > 100 and len(j["models"]) >= 1 and png.stat().st_size > 0
    assert len(j["restart_energies"]) == 2 and j["energy"] == min(j["restart_energies"])
    bad = CliRunner().invoke(main, ["match", str(tmp_path / "nope.png"), str(d / "img2.png")])
    assert bad.exit_code != 0 and "does not exist" in bad.output
    bad = CliRunner().invoke(main, ["match", str(d / "img1.png"), str(d / "img2.png"), "--threshold", "0"])
    assert bad.exit_code != 0 and "threshold" in bad.output
    bad = CliRunner().invoke(main, ["match", str(d / "img1.png"), str(d / "img2.png"), "--label-cost", "supportx"])
    assert bad.exit_code != 0 and "label cost rule" in bad.output


def test_polished_proposals_find_a_plane_the_sbr_matches_cannot_pay_for():
    """Repetitive texture: 175 of 200 inliers share one descriptor, so the ratio test keeps only
    ~23 true matches, which cannot pay β = 60 at T = 2 (PEARL keeps no model). Their plane has
    ~190 features within T, so an LS-GAP add move of a proposal polished on all features pays β."""
    f1, f2, H, gt = synthetic_pair(n=200, seed=3, repeated=175, occluded=10)
    gts = set(map(tuple, gt.tolist()))
    kw = dict(threshold=2.0, label_cost=60.0, seed=0, variant="efm1", n_proposals=50)
    old = efm(f1, f2, polish_proposals=0, **kw)
    assert len(old.models) == 0 and len(old.matches) == 0          # the previous failure mode
    new = efm(f1, f2, polish_proposals=3, **kw)
    assert len(new.models) == 1
    correct = sum(tuple(m) in gts for m in new.matches.tolist())
    assert correct >= 0.95 * len(gt) and len(new.matches) - correct <= 2
    e = [s["energy"] for s in new.energy_trace]
    assert all(b <= a + 1e-9 for a, b in zip(e, e[1:])) and e[-1] < old.energy - 60.0
    # E1 of the result, re-evaluated independently: Σ min(D, T) over matches + T per unmatched + β
    from fitmatch.algorithms.efm_candidates import pair_costs
    d = pair_costs(new.models[0], f1.xy, f2.xy, f1.descriptors, f2.descriptors, new.matches[:, 0], new.matches[:, 1])
    e1 = d.sum() + 2.0 * (max(len(f1), len(f2)) - len(new.matches)) + 60.0
    assert abs(e1 - new.energy) < 1e-6
    again = efm(f1, f2, polish_proposals=3, **kw)
    assert np.array_equal(again.matches, new.matches) and np.allclose(again.models[0], new.models[0])
    assert new.timings["polish"] > 0
    with pytest.raises(InputError, match="polish_radius"):
        efm(f1, f2, polish_proposals=3, polish_radius=0.5, **kw)
    with pytest.raises(InputError, match="polish_proposals"):
        efm(f1, f2, polish_proposals=-1, **kw)


def test_polish_skips_proposals_of_an_already_polished_plane(monkeypatch):
    """One plane: every ranked proposal maps the SBR points near the first polished model, so the
    stage polishes it once (two single_model_refine calls: loose radius, then T) and returns one
    model, instead of polishing each of the 30 ranked proposals to the same plane."""
    import fitmatch.algorithms.efm.polish as ep
    from fitmatch.algorithms.efm import _Problem, polished_proposals
    from fitmatch.features import match_ratio

    f1, f2, H, gt = synthetic_pair(n=200, seed=4, n_outliers_left=0, n_outliers_right=0)
    P = _Problem(f1, f2, 2.0, 60.0, 0.0, 0)
    m = match_ratio(f1, f2, 0.8)
    calls = []
    real = ep.single_model_refine
    monkeypatch.setattr(ep, "single_model_refine", lambda *a, **k: calls.append(1) or real(*a, **k))
    out = polished_proposals(P, f1.xy[m[:, 0]], f2.xy[m[:, 1]], 100, 3, 4.0, np.random.default_rng(0))
    assert len(out) == 1 and len(calls) == 2
    # the polished model is the plane: its median transfer error on the true matches is small
    from fitmatch.geometry.homography import transfer_error
    assert np.median(transfer_error(out[0], f1.xy[gt[:, 0]], f2.xy[gt[:, 1]])) < 0.5


def test_ste_refit_steps_keep_the_energy_exact_and_monotone():
    from fitmatch.algorithms.efm_candidates import pair_costs

    f1, f2, H, gt = synthetic_pair(n=150, seed=5)
    res = efm(f1, f2, threshold=2.0, label_cost=40.0, seed=0, variant="efm1", n_proposals=50, ste_refit=True)
    steps = [s["step"] for s in res.energy_trace]
    assert any(s.startswith("ste refit") for s in steps)
    e = [s["energy"] for s in res.energy_trace]
    assert all(b <= a + 1e-9 * max(1.0, abs(a)) for a, b in zip(e, e[1:]))
    d = pair_costs(res.models[0], f1.xy, f2.xy, f1.descriptors, f2.descriptors, res.matches[:, 0], res.matches[:, 1])
    e1 = d.sum() + 2.0 * (max(len(f1), len(f2)) - len(res.matches)) + 40.0 * len(res.models)
    assert len(res.models) == 1 and abs(e1 - res.energy) < 1e-6


def _two_plane_pair():
    Ha = np.array([[1.0, 0.0, 10.0], [0.0, 1.0, 5.0], [0.0, 0.0, 1.0]])
    Hb = np.array([[0.9, 0.1, 300.0], [0.0, 1.1, -20.0], [0.0, 0.0, 1.0]])
    fa, fb, _, _ = synthetic_pair(n=150, seed=5, H=Ha, size=300, n_outliers_left=10, n_outliers_right=10)
    fc, fd, _, _ = synthetic_pair(n=150, seed=6, H=Hb, size=300, n_outliers_left=10, n_outliers_right=10)
    from fitmatch.geometry.homography import apply_homography

    sh = np.array([[1, 0, 400.0], [0, 1, 0], [0, 0, 1]])
    f1 = Features(np.vstack([fa.xy, apply_homography(sh, fc.xy)]), np.vstack([fa.descriptors, fc.descriptors]))
    f2 = Features(np.vstack([fb.xy, fd.xy]), np.vstack([fb.descriptors, fd.descriptors]))
    return f1, f2


def _e1_of_result(res, f1, f2, T, beta):
    """E1 recomputed from the returned models / matches / labels only (independent bookkeeping)."""
    from fitmatch.algorithms.efm_candidates import pair_costs

    d = np.concatenate([pair_costs(H, f1.xy, f2.xy, f1.descriptors.astype(float), f2.descriptors.astype(float),
                                   res.matches[res.labels == h, 0], res.matches[res.labels == h, 1])
                        for h, H in enumerate(res.models)]) if len(res.models) else np.zeros(0)
    return float(d.sum() + T * (max(len(f1), len(f2)) - len(res.matches)) + beta * len(res.models))


def test_restarts_keep_the_lowest_energy_run():
    # few proposals, no polish: the restarts end in different local minima (seed 7: the third is lowest)
    f1, f2 = _two_plane_pair()
    kw = dict(threshold=2.0, label_cost=40.0, variant="efm1", n_proposals=10, polish_proposals=0)
    res = efm(f1, f2, seed=7, restarts=3, **kw)
    e = res.restart_energies
    assert len(e) == 3 and len(set(np.round(e, 9))) > 1          # the restarts differ
    assert res.energy == min(e) and res.energy_trace[-1]["restart"] == int(np.argmin(e))
    assert res.energy == pytest.approx(_e1_of_result(res, f1, f2, 2.0, 40.0), rel=1e-9)
    assert _monotone(res.energy_trace) and {s["restart"] for s in res.energy_trace} == {int(np.argmin(e))}
    # restart 0 is the single run of the same seed
    one = efm(f1, f2, seed=7, restarts=1, **kw)
    assert one.restart_energies == [one.energy] and one.energy == e[0]
    assert one.energy > res.energy
    # same seed -> same result; another seed -> other restarts
    again = efm(f1, f2, seed=7, restarts=3, **kw)
    assert again.restart_energies == e and np.array_equal(again.matches, res.matches)
    assert all(np.array_equal(a, b) for a, b in zip(again.models, res.models))
    assert efm(f1, f2, seed=8, restarts=3, **kw).restart_energies != e
    # the default: 3 restarts for efm1 / efm2 (the same as restarts=3), 1 for EF (the paper's baseline)
    assert efm(f1, f2, seed=7, **kw).restart_energies == e
    ef = efm(f1, f2, seed=7, threshold=2.0, label_cost=40.0, variant="ef", n_proposals=10)
    assert len(ef.restart_energies) == 1


def test_restarts_efm2_and_bad_value(easy):
    f1, f2, _, _ = easy
    res = efm(f1, f2, threshold=2.0, label_cost=40.0, seed=0, variant="efm2", n_proposals=30, restarts=2)
    assert len(res.restart_energies) == 2 and res.energy == min(res.restart_energies)
    assert _monotone(res.energy_trace)
    with pytest.raises(InputError, match="restarts"):
        efm(f1, f2, restarts=0)
