"""scipy.sparse.csgraph.maximum_flow vs OR-tools SimpleMaxFlow vs our numba Dinic inside α-expansion.

Same instances for all backends: the first PEARL expansion problem of AdelaideRMF scenes
(500 raw minimal-sample proposals, not polished, + outlier column, Delaunay Potts edges,
label costs, PEARL's default T, β, λ; all-outlier start) and random sparse instances. Reports seconds per full α-expansion (best of repeats, numba compiled beforehand),
per max-flow call, the ratios scipy / OR-tools and OR-tools / numba, and whether the
converged energies agree.

    PYTHONPATH=src python benchmarks/graphcut_engines.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from fitmatch.algorithms.pearl import DEFAULT_LABEL_COST, DEFAULT_SMOOTHNESS, DEFAULT_THRESHOLD
from fitmatch.engines import graphcut
from fitmatch.engines.graphcut import alpha_expansion
from fitmatch.problems.multi_homography import delaunay_edges, sample_homographies, transfer_cost_matrix

OUT = Path(__file__).resolve().parent / "results" / "graphcut_engines.json"


def adelaide_instance(scene, n_prop):
    from fitmatch.datasets.image_pairs import adelaide

    d = adelaide(scene)
    src, dst = d.matches[:, :2], d.matches[:, 2:]
    e = delaunay_edges(src)
    rng = np.random.default_rng(0)
    models = sample_homographies(src, dst, n_prop, rng, edges=e)
    T = DEFAULT_THRESHOLD
    D = np.c_[transfer_cost_matrix(models, src, dst, cap=10 * T), np.full(len(src), T)]
    h = np.r_[np.full(len(models), DEFAULT_LABEL_COST), 0.0]
    return f"{scene} N={len(src)} L={D.shape[1]}", D, h, e, np.full(len(e), DEFAULT_SMOOTHNESS), \
        np.full(len(src), D.shape[1] - 1)


def random_instance(N, L, seed=0):
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 1, (N, 2))
    s = Delaunay(pts).simplices
    e = np.unique(np.sort(np.vstack([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]]]), axis=1), axis=0)
    D = rng.uniform(0, 10, (N, L))
    return f"random N={N} L={L}", D, np.full(L, 20.0), e, np.full(len(e), 1.0), np.zeros(N, dtype=np.int64)


def count_calls(fn):
    calls = {"n": 0}
    orig = graphcut.min_cut

    def wrapped(*a, **k):
        calls["n"] += 1
        return orig(*a, **k)

    graphcut.min_cut = wrapped
    try:
        out = fn()
    finally:
        graphcut.min_cut = orig
    return out, calls["n"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    reps = 1 if args.quick else args.repeats
    insts = [random_instance(300, 30), random_instance(2000, 10, 1)]
    try:
        scenes = ["nese", "johnssonb"] if args.quick else ["barrsmith", "nese", "johnssonb", "unihouse"]
        insts += [adelaide_instance(s, 100 if args.quick else 500) for s in scenes]
    except Exception as exc:  # data absent
        print(f"(AdelaideRMF skipped: {exc})")
    rows = []
    alpha_expansion(np.zeros((2, 2)), [0.0, 0.0], [[0, 1]], 1.0, backend="numba")  # compile
    B = ("numba", "ortools", "scipy")
    print(f"{'instance':30s} {'prune':>5s} {'cuts':>5s} " + " ".join(f"{'ms/cut ' + b:>14s}" for b in B) +
          f" {'scipy/OR':>8s} {'OR/numba':>8s} {'same E':>6s}")
    for name, D, h, e, w, init in insts:
        for prune in (False, True):
            res, times, ncut = {}, {}, {}
            for backend in B:
                best = np.inf
                for _ in range(reps):
                    t = time.perf_counter()
                    r, n = count_calls(lambda: alpha_expansion(D, h, e, w, init_labels=init, backend=backend,
                                                               prune=prune, max_sweeps=10))
                    best = min(best, time.perf_counter() - t)
                res[backend], times[backend], ncut[backend] = r, best, n
            ref = res["scipy"].energy
            same = bool(all(abs(res[b].energy - ref) <= 1e-6 * max(1, abs(ref)) for b in B))
            row = dict(instance=name, prune=prune, cuts=ncut["ortools"], same_energy=same,
                       ratio_scipy_over_ortools=times["scipy"] / times["ortools"],
                       ratio_ortools_over_numba=times["ortools"] / times["numba"])
            for b in B:
                row[f"{b}_s"] = times[b]
                row[f"ms_per_cut_{b}"] = 1e3 * times[b] / max(1, ncut[b])
                row[f"energy_{b}"] = res[b].energy
            rows.append(row)
            print(f"{name:30s} {str(prune):>5s} {row['cuts']:5d} " +
                  " ".join(f"{row['ms_per_cut_' + b]:14.3f}" for b in B) +
                  f" {row['ratio_scipy_over_ortools']:8.2f} {row['ratio_ortools_over_numba']:8.2f} {str(same):>6s}",
                  flush=True)
    out = OUT.with_name("graphcut_engines_quick.json") if args.quick else OUT
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"quick": args.quick, "repeats": reps, "rows": rows}, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
