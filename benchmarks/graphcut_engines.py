"""Max-flow backends inside α-expansion and PEARL: our numba Dinic and Boykov–Kolmogorov, OR-tools, scipy.

1. α-expansion: the first PEARL expansion problem of AdelaideRMF scenes (500 raw
   minimal-sample proposals, not polished, + outlier column, Delaunay Potts edges, label costs,
   PEARL's default T, β, λ; all-outlier start) and random sparse instances. Seconds per full
   α-expansion (best of repeats, numba compiled beforehand), per max-flow call, the ratios
   scipy / OR-tools, OR-tools / Dinic and BK / Dinic, and whether the converged energies agree.
2. Max-flow alone on PEARL's real expansion graphs (every cut of PEARL's default run on the
   AdelaideRMF-H scenes, seed 0, captured): total seconds of Dinic and BK (best of 5 per graph),
   flow values and source sides asserted identical.
3. End to end: PEARL per scene with ``backend="dinic"`` (default) and ``backend="bk"``,
   interleaved per seed; labels asserted identical; ratio of the total times.

Timings are ratios measured in the same run; the load average is recorded beside them.

    PYTHONPATH=src python benchmarks/graphcut_engines.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from fitmatch.algorithms import pearl as pearl_mod
from fitmatch.algorithms.pearl import DEFAULT_LABEL_COST, DEFAULT_SMOOTHNESS, DEFAULT_THRESHOLD
from fitmatch.engines import graphcut, maxflow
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


def capture_graphs(scenes):
    """Every max-flow problem of PEARL's default run (seed 0) on the scenes (recorded by wrapping
    the engine's compiled Dinic)."""
    from fitmatch.datasets.image_pairs import adelaide

    graphs = []
    orig = graphcut._COMPILED_MAXFLOW["dinic"]

    def record(n, tails, heads, caps, s, t):
        graphs.append((n, tails.copy(), heads.copy(), caps.copy(), s, t))
        return orig(n, tails, heads, caps, s, t)

    graphcut._COMPILED_MAXFLOW["dinic"] = record
    try:
        for name in scenes:
            d = adelaide(name)
            pearl_mod.pearl(d.matches[:, :2], d.matches[:, 2:], seed=0, backend="dinic")
    finally:
        graphcut._COMPILED_MAXFLOW["dinic"] = orig
    return graphs


def best_of(fn, k):
    b = np.inf
    for _ in range(k):
        t = time.perf_counter()
        out = fn()
        b = min(b, time.perf_counter() - t)
    return b, out


def real_graphs(scenes, reps):
    graphs = capture_graphs(scenes)
    td = tb = 0.0
    for n, tl, hd, cp, s, t in graphs:
        a, (f1, s1) = best_of(lambda: maxflow.dinic_source_side(n, tl, hd, cp, s, t), reps)
        b, (f2, s2) = best_of(lambda: maxflow.bk_source_side(n, tl, hd, cp, s, t), reps)
        assert f1 == f2 and np.array_equal(s1, s2)
        td += a
        tb += b
    sizes = np.array([g[0] for g in graphs])
    arcs = np.array([len(g[1]) for g in graphs])
    return dict(graphs=len(graphs), mean_nodes=float(sizes.mean()), mean_arcs=float(arcs.mean()),
                dinic_s=td, bk_s=tb, ratio_bk_over_dinic=tb / td, same_cuts=True, load=os.getloadavg()[0])


def pearl_end_to_end(scenes, runs):
    from fitmatch.datasets.image_pairs import adelaide

    rows = []
    for name in scenes:
        d = adelaide(name)
        src, dst = d.matches[:, :2], d.matches[:, 2:]
        t = {"dinic": 0.0, "bk": 0.0}
        for seed in range(runs):
            res = {}
            for b in ("dinic", "bk") if seed % 2 == 0 else ("bk", "dinic"):
                t0 = time.perf_counter()
                res[b] = pearl_mod.pearl(src, dst, seed=seed, backend=b)
                t[b] += time.perf_counter() - t0
            assert np.array_equal(res["dinic"].labels, res["bk"].labels)
        rows.append(dict(scene=name, N=len(src), runs=runs, dinic_s=t["dinic"] / runs, bk_s=t["bk"] / runs,
                         ratio_bk_over_dinic=t["bk"] / t["dinic"], same_labels=True, load=os.getloadavg()[0]))
        print(f"PEARL {name:14s} N={len(src):4d}  dinic {rows[-1]['dinic_s']:.3f} s  bk {rows[-1]['bk_s']:.3f} s"
              f"  bk/dinic {rows[-1]['ratio_bk_over_dinic']:.2f}", flush=True)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--runs", type=int, default=5, help="PEARL seeds per scene (end to end)")
    args = ap.parse_args()
    reps = 1 if args.quick else args.repeats
    insts = [random_instance(300, 30), random_instance(2000, 10, 1)]
    have_data = True
    try:
        scenes = ["nese", "johnssonb"] if args.quick else ["barrsmith", "nese", "johnssonb", "unihouse"]
        insts += [adelaide_instance(s, 100 if args.quick else 500) for s in scenes]
    except Exception as exc:  # data absent
        have_data = False
        print(f"(AdelaideRMF skipped: {exc})")
    rows = []
    alpha_expansion(np.zeros((2, 2)), [0.0, 0.0], [[0, 1]], 1.0, backend="numba")  # compile
    alpha_expansion(np.zeros((2, 2)), [0.0, 0.0], [[0, 1]], 1.0, backend="bk")
    B = ("dinic", "bk", "ortools", "scipy")
    print(f"{'instance':30s} {'prune':>5s} {'cuts':>5s} " + " ".join(f"{'ms/cut ' + b:>14s}" for b in B) +
          f" {'scipy/OR':>8s} {'OR/dinic':>8s} {'bk/dinic':>8s} {'same E':>6s}")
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
                       ratio_ortools_over_dinic=times["ortools"] / times["dinic"],
                       ratio_bk_over_dinic=times["bk"] / times["dinic"], load=os.getloadavg()[0])
            for b in B:
                row[f"{b}_s"] = times[b]
                # the compiled backends bypass min_cut: count the cuts on OR-tools (same moves)
                row[f"ms_per_cut_{b}"] = 1e3 * times[b] / max(1, ncut["ortools"])
                row[f"energy_{b}"] = res[b].energy
            rows.append(row)
            print(f"{name:30s} {str(prune):>5s} {row['cuts']:5d} " +
                  " ".join(f"{row['ms_per_cut_' + b]:14.3f}" for b in B) +
                  f" {row['ratio_scipy_over_ortools']:8.2f} {row['ratio_ortools_over_dinic']:8.2f}"
                  f" {row['ratio_bk_over_dinic']:8.2f} {str(same):>6s}", flush=True)
    out_doc = {"quick": args.quick, "repeats": reps, "rows": rows}
    if have_data:
        from fitmatch.datasets.image_pairs import ADELAIDE_SCENES

        all_scenes = list(ADELAIDE_SCENES)[:3] if args.quick else list(ADELAIDE_SCENES)
        rg = real_graphs(all_scenes, 2 if args.quick else 5)
        print(f"max-flow alone on {rg['graphs']} PEARL expansion graphs (mean {rg['mean_nodes']:.0f} nodes, "
              f"{rg['mean_arcs']:.0f} arcs): dinic {rg['dinic_s']:.3f} s, bk {rg['bk_s']:.3f} s, "
              f"bk/dinic {rg['ratio_bk_over_dinic']:.2f}, identical cuts", flush=True)
        out_doc["real_graphs"] = rg
        e2e = pearl_end_to_end(all_scenes, 1 if args.quick else args.runs)
        tot_d = sum(r["dinic_s"] for r in e2e)
        tot_b = sum(r["bk_s"] for r in e2e)
        print(f"PEARL end to end, {len(e2e)} scenes: dinic {tot_d:.2f} s, bk {tot_b:.2f} s per sweep of "
              f"scenes, bk/dinic {tot_b / tot_d:.2f}, identical labels")
        out_doc["pearl_end_to_end"] = {"rows": e2e, "dinic_s": tot_d, "bk_s": tot_b, "ratio_bk_over_dinic": tot_b / tot_d}
    out_doc["load_after"] = os.getloadavg()
    out = OUT.with_name("graphcut_engines_quick.json") if args.quick else OUT
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(out_doc, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
