"""Seeded PEARL and EFM runs whose energy traces are regression fixtures (tests/data/refactor_traces.npz).

The fixture is written by ``python tests/refactor_trace_cases.py --write`` from a reference commit
(it was first written by the code before the model-interface refactor and re-written from that same
behaviour when the machine changed); tests/test_refactor_traces.py re-runs every case and asserts the
traces, labels and models are unchanged. Seeded floating-point runs are only reproducible on the same
CPU features and library versions, so the fixture stores ``machine_fingerprint()`` and the tests say
so (skip with the two fingerprints) where it differs: re-write it there from the reference commit.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

FIXTURE = Path(__file__).resolve().parent / "data" / "refactor_traces.npz"


def machine_fingerprint() -> str:
    """What the seeded floating-point traces depend on besides our code: the CPU features numpy
    dispatches on (summation order of its SIMD kernels), the numerical libraries' versions.

    Seeded runs diverge between machines (a 1e-16 difference in a sum flips a label some
    iterations later), so the fixture is only comparable where this string matches.
    """
    import platform

    import cv2
    import llvmlite
    import numba
    import scipy
    from numpy._core._multiarray_umath import __cpu_features__

    simd = ",".join(sorted(k for k, v in __cpu_features__.items() if v))
    libs = f"numpy {np.__version__}, scipy {scipy.__version__}, numba {numba.__version__}, llvmlite {llvmlite.__version__}, opencv {cv2.__version__}"
    return f"{platform.machine()} [{simd}] {libs}"


def pearl_cases():
    from fitmatch.datasets.synthetic import planted_planes

    for seed in (0, 1, 2):
        src, dst, _, _ = planted_planes(seed=seed, n_planes=3, per_plane=50, n_outliers=40)
        yield f"pearl_syn{seed}", src, dst, dict(threshold=4.0, label_cost=40.0, smoothness=1.0, n_proposals=80,
                                                 seed=seed)
    src, dst, _, _ = planted_planes(seed=3, n_planes=2, per_plane=40, n_outliers=20)
    yield "pearl_syn_squared", src, dst, dict(threshold=4.0, label_cost=40.0, n_proposals=60, seed=3, refit="squared",
                                              n_refresh=20)
    yield "pearl_syn_uniform", src, dst, dict(threshold=4.0, label_cost=40.0, n_proposals=60, seed=4,
                                              local_sampling=False, refine_proposals=0)


def pearl_real_cases():
    from fitmatch.datasets.image_pairs import adelaide

    pair = adelaide("johnssona")
    for seed in (0, 1):
        yield f"pearl_johnssona{seed}", pair.matches[:, :2], pair.matches[:, 2:], dict(seed=seed)


def efm_cases():
    from fitmatch.algorithms.efm import synthetic_pair

    f1, f2, _, _ = synthetic_pair(n=120, seed=0, repeated=20)
    kw = dict(threshold=2.0, n_proposals=60, polish_samples=60, max_iterations=3)
    yield "efm_syn_efm2", f1, f2, dict(kw, variant="efm2", seed=0, label_cost=30.0, restarts=2)
    yield "efm_syn_efm1_rule", f1, f2, dict(kw, variant="efm1", seed=1, restarts=1)
    yield "efm_syn_ef", f1, f2, dict(kw, variant="ef", seed=2, label_cost=30.0)
    yield "efm_syn_noinit", f1, f2, dict(kw, variant="noinit", seed=3, label_cost=30.0)
    yield "efm_syn_ste", f1, f2, dict(kw, variant="efm2", seed=4, label_cost=30.0, restarts=1, ste_refit=True,
                                      polish_exclusive=True)


def efm_real_cases():
    import cv2

    from fitmatch.datasets.image_pairs import adelaide
    from fitmatch.features import detect

    pair = adelaide("oldclassicswing")
    # the images as recorded: decoded to grey by cv2.imread(IMREAD_GRAYSCALE) (libpng's weights;
    # detect(path) now reads as cv2.imread(path) and converts with cvtColor, as for arrays)
    grey = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in (pair.image_a, pair.image_b)]
    f1, f2 = detect(grey[0], max_features=700), detect(grey[1], max_features=700)
    yield "efm_oldclassicswing", f1, f2, dict(threshold=2.0, seed=0, variant="efm2", restarts=1, n_proposals=100,
                                             polish_samples=100, max_iterations=3)


def run_pearl(src, dst, kw):
    from fitmatch.algorithms.pearl import pearl

    r = pearl(src, dst, **kw)
    return {"trace": r.energy_trace, "labels": r.labels, "models": np.asarray(r.models).reshape(-1, 3, 3)}


def run_efm(f1, f2, kw):
    from fitmatch.algorithms.efm import efm

    r = efm(f1, f2, **kw)
    tr = np.array([[s["energy"], s["data"], s["smooth"], s["label"], s["n_matches"], s["n_models"]]
                   for s in r.energy_trace])
    return {"trace": tr, "labels": r.labels, "matches": r.matches, "models": np.asarray(r.models).reshape(-1, 3, 3),
            "restarts": np.asarray(r.restart_energies)}


def all_runs(real: bool = True):
    for name, src, dst, kw in pearl_cases():
        yield name, run_pearl(src, dst, kw)
    for name, f1, f2, kw in efm_cases():
        yield name, run_efm(f1, f2, kw)
    if real:
        for name, src, dst, kw in pearl_real_cases():
            yield name, run_pearl(src, dst, kw)
        for name, f1, f2, kw in efm_real_cases():
            yield name, run_efm(f1, f2, kw)


if __name__ == "__main__" and "--write" in sys.argv:
    out = {}
    for name, res in all_runs():
        print(name, len(res["trace"]), res["trace"][-1])
        for k, v in res.items():
            out[f"{name}/{k}"] = v
    out["machine"] = np.array(machine_fingerprint())
    FIXTURE.parent.mkdir(exist_ok=True)
    np.savez_compressed(FIXTURE, **out)
    print("wrote", FIXTURE)
