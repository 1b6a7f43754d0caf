"""Sparse assignment engine: cold solve vs scipy, recycled updates vs cold, memory per edge.

    PYTHONPATH=src python benchmarks/assignment_engine.py [--quick]

Instances (n features a side):
* ``geometric``: left points uniform in a square of side 1000 px * sqrt(n / 5000) (the density
  of 5000 SIFT points in a 1000 x 1000 image), 70% have a right partner at N(0, 2 px), the
  other right points are uniform; candidates = the 20 nearest right points of each left point
  (geometric gating), D = distance in px, T = 15 px.
* ``random``: 20 uniformly random candidates per left feature, D ~ U(0, 1), T = 0.3 (an
  expander-like graph, the hard case for recycling).
* ``dense``: all n^2 pairs, D ~ U(0, 1), T = 0.5 (n = 500, 1000).
* ``random10`` / ``random20`` / ``random50``: k = 10 / 20 / 50 uniformly random candidates per
  left feature, D ~ U(0, 1), T = 1 (every candidate below T; n = 5000).

scipy is given the *equivalent* problems: ``min_weight_full_bipartite_matching`` (LAPJVsp) on
the sparse 2n x 2n mirror construction (rows L + R', columns R + L'; p-q at D, p-p' and
q'-q at T/2, q'-p' mirror at 0, all shifted by +1 so that zero costs stay explicit) and
``linear_sum_assignment`` on the dense square matrix with dummies and T entries.
Recycled: after replacing the candidate lists of m left features (geometric: the left point
moves by N(0, 2 px), new distances to the same 20 gated points; random: K new random
candidates), time of the ``update_left`` (m = 1) or ``update_left_many`` call + ``solve()``,
median over repetitions; the ratio is median cold time / median recycled time in the same
run (with the fraction of recycled runs that fell back to a cold solve); ``*_same_graphs``: the
same ratio against cold solves of the updated graphs themselves (a twin instance gets the same
updates and a cold solve after each, timed after the recycled sequence).  Wall time, and the
calling thread's CPU time beside it (``*_cpu_s``; on a loaded machine wall time of short calls
mostly measures preemption).  Cold solves: ours, the base commit's and scipy interleaved in
every repetition; medians, their ranges and the range of the per-repetition ratio ours /
scipy are recorded.  ``base ms`` / ``base rec1``: the engine of the commit ``--base`` (its
``engines/assignment.py`` loaded from git under another module name), same instances and the
same update sequences, same run.  All costs agree to 1e-6 (asserted).  The load average is
recorded beside the timings (the machine may be shared).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import min_weight_full_bipartite_matching
from scipy.spatial import cKDTree

from fitmatch.engines.assignment import SparseAssignment

K = 20


def geometric(n, rng):
    side = 1000.0 * np.sqrt(n / 5000.0)          # SIFT-like density: 5000 points per 1000^2 px
    xl = rng.uniform(0, side, (n, 2))
    xr = xl + rng.normal(0, 2.0, (n, 2))
    out = rng.random(n) < 0.3
    xr[out] = rng.uniform(0, side, (int(out.sum()), 2))
    tree = cKDTree(xr)
    d, j = tree.query(xl, K)
    return dict(li=np.repeat(np.arange(n), K), ri=j.ravel(), c=d.ravel(), T=15.0, xl=xl, xr=xr, gate=j)


def random_graph(n, rng):
    li = np.repeat(np.arange(n), K)
    ri = rng.integers(0, n, n * K)
    key = np.unique(li * n + ri)
    li, ri = key // n, key % n
    return dict(li=li, ri=ri, c=rng.uniform(0, 1, li.size), T=0.3)


def dense(n, rng):
    li, ri = np.divmod(np.arange(n * n), n)
    return dict(li=li, ri=ri, c=rng.uniform(0, 1, n * n), T=0.5)


def random_below(n, rng, k):
    """k random candidates per left feature, all below T = 1."""
    li = np.repeat(np.arange(n), k)
    ri = rng.integers(0, n, n * k)
    key = np.unique(li * n + ri)
    li, ri = key // n, key % n
    return dict(li=li, ri=ri, c=rng.uniform(0, 1, li.size), T=1.0, k=k)


FAMILIES = {"geometric": geometric, "random": random_graph, "dense": dense,
            "random10": lambda n, rng: random_below(n, rng, 10),
            "random20": lambda n, rng: random_below(n, rng, 20),
            "random50": lambda n, rng: random_below(n, rng, 50)}


def timeit(fn, reps):
    best = []
    out = None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        best.append(time.perf_counter() - t0)
    return float(np.median(best)), out


def timeit2(fn):
    """((wall s, thread CPU s), result) of one call."""
    t0 = time.perf_counter()
    c0 = time.thread_time()
    out = fn()
    return (time.perf_counter() - t0, time.thread_time() - c0), out


def scipy_sparse(n, li, ri, c, T):
    keep = c < T
    l2, r2, c2 = li[keep], ri[keep], c[keep]
    ar = np.arange(n)
    rows = np.concatenate([l2, n + r2, ar, n + ar])
    cols = np.concatenate([r2, n + l2, n + ar, ar])
    vals = np.concatenate([c2 + 1.0, np.ones(l2.size), np.full(2 * n, T / 2 + 1.0)])
    A = csr_matrix((vals, (rows, cols)), shape=(2 * n, 2 * n))

    def run():
        r, cc = min_weight_full_bipartite_matching(A)
        return float(np.asarray(A[r, cc]).sum()) - 2 * n - T * n + T * n
    return run


def scipy_dense(n, li, ri, c, T):
    M = np.full((n, n), T)
    M[li, ri] = np.minimum(c, T)

    def run():
        r, cc = linear_sum_assignment(M)
        return float(M[r, cc].sum())
    return run


def load_base(rev):
    """SparseAssignment of commit ``rev`` (its engines/assignment.py, loaded from git as a
    separate module whose numba cache lives in a temporary folder)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    src = subprocess.run(["git", "-C", root, "show", f"{rev}:src/fitmatch/engines/assignment.py"],
                         capture_output=True, text=True, check=True).stdout
    folder = os.path.join(tempfile.gettempdir(), f"fitmatch_assignment_base_{rev}")
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, "assignment_base.py")
    if not os.path.exists(path) or open(path).read() != src:
        with open(path, "w") as fh:
            fh.write(src)
    spec = importlib.util.spec_from_file_location(f"assignment_base_{rev}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod        # numba's cache re-imports the module by name
    spec.loader.exec_module(mod)
    return mod.SparseAssignment


def update_sequence(n, inst, m, rng, reps, kind, side="left"):
    """``reps`` updates of m features: (rows, ptr, cols, costs); ``side="right"``: m right
    features get K new random candidates each."""
    k = inst.get("k", K)
    out = []
    for _ in range(reps):
        rows = rng.choice(n, m, replace=False)
        if side == "right":
            new = [(rng.choice(n, K, replace=False), rng.uniform(0, 1, K)) for _ in rows]
        elif kind == "geometric":
            new = []
            for p in rows:
                xp = inst["xl"][p] + rng.normal(0, 2.0, 2)
                q = inst["gate"][p]
                new.append((q, np.linalg.norm(inst["xr"][q] - xp, axis=1)))
        else:
            new = [(rng.choice(n, k, replace=False), rng.uniform(0, 1, k)) for _ in rows]
        ptr = np.concatenate([[0], np.cumsum([len(q) for q, _ in new])])
        cols = np.concatenate([q for q, _ in new])
        costs = np.concatenate([cq for _, cq in new])
        out.append((rows, ptr, cols, costs))
    return out


def _apply(a, rows, ptr, cols, cc, side):
    if rows.shape[0] == 1:
        (a.update_left if side == "left" else a.update_right)(int(rows[0]), cols, cc)
    else:
        (a.update_left_many if side == "left" else a.update_right_many)(rows, ptr, cols, cc)


def recycled(a, updates, side="left", twin=None):
    """Median wall and thread-CPU time of update + solve over ``updates`` (see
    ``update_sequence``), the fraction that fell back to a cold solve, and the costs.  With
    ``twin`` (a copy of the instance), afterwards, the twin gets the same updates, untimed,
    and a timed ``solve(cold=True)`` after each: the medians of those cold solves of the
    updated graphs are returned too (else None).  Not interleaved with the recycled calls: a
    cold solve between two of them would evict their working set from the caches."""
    times, cpu, cold, costs, twin_t, twin_u = [], [], [], [], [], []
    for rows, ptr, cols, cc in updates:
        t0 = time.perf_counter()
        c0 = time.thread_time()
        _apply(a, rows, ptr, cols, cc, side)
        costs.append(a.solve())
        cpu.append(time.thread_time() - c0)
        times.append(time.perf_counter() - t0)
        cold.append(bool(a.last_stats["cold"]))
    for k, (rows, ptr, cols, cc) in enumerate(updates if twin is not None else ()):
        _apply(twin, rows, ptr, cols, cc, side)
        (t, u), c_twin = timeit2(lambda: twin.solve(cold=True))
        twin_t.append(t)
        twin_u.append(u)
        assert abs(c_twin - costs[k]) < 1e-9 * max(1, c_twin)
    tw = (float(np.median(twin_t)), float(np.median(twin_u))) if twin is not None else (None, None)
    return float(np.median(times)), float(np.median(cpu)), float(np.mean(cold)), costs, tw


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n = 500, 1000 only; fewer repetitions")
    ap.add_argument("--families", default=None,
                    help="comma-separated subset of " + ",".join(FAMILIES) + " (default: all)")
    ap.add_argument("--repeats", type=int, default=None, help="repetitions per instance (default 5, quick 3)")
    ap.add_argument("--out", default=None, help="JSON path (default results/assignment_engine[_quick].json)")
    ap.add_argument("--base", default="e9aee68",
                    help="git commit whose engine is timed beside ours (default e9aee68; 'none': skip)")
    args = ap.parse_args(argv)
    if args.out is None:
        args.out = os.path.join(os.path.dirname(__file__), "results",
                                "assignment_engine_quick.json" if args.quick else "assignment_engine.json")
    rng = np.random.default_rng(0)
    sizes = [500, 1000] if args.quick else [500, 1000, 2000, 5000]
    dense_sizes = [500] if args.quick else [500, 1000]
    reps = args.repeats or (3 if args.quick else 5)
    t0 = time.perf_counter()
    SparseAssignment(2, 2, [0, 1], [1, 0], [0.1, 0.2], outlier_cost=1.0).solve()
    compile_s = time.perf_counter() - t0
    rows = []
    big = 1000 if args.quick else 5000
    plan = [("geometric", n) for n in sizes] + [("random", n) for n in sizes] + \
           [("dense", n) for n in dense_sizes] + [(f"random{k}", big) for k in (10, 20, 50)]
    if args.families:
        keep = args.families.split(",")
        plan = [(kind, n) for kind, n in plan if kind in keep]
    Base = load_base(args.base) if args.base != "none" else None
    if Base is not None:
        Base(2, 2, [0, 1], [1, 0], [0.1, 0.2], outlier_cost=1.0).solve()
    for kind, n in plan:
        inst = FAMILIES[kind](n, rng)
        li, ri, c, T = inst["li"], inst["ri"], inst["c"], inst["T"]
        t_build, a = timeit(lambda: SparseAssignment(n, n, li, ri, c, outlier_cost=T), 1)
        a.solve()
        b = None
        if Base is not None:
            b = Base(n, n, li, ri, c, outlier_cost=T)
            b.solve()
        # ours, the base commit's and scipy interleaved in every repetition (load is shared)
        run_sp = scipy_sparse(n, li, ri, c, T)
        path = a._cold_path()
        t_cold, t_base, t_sp, u_cold, u_base, u_sp = [], [], [], [], [], []
        for _ in range(max(3, reps // 2) if kind == "dense" and n > 500 else reps):
            (t, u), cost = timeit2(lambda: a.solve(cold=True))
            t_cold.append(t)
            u_cold.append(u)
            if b is not None:
                (t, u), c_base = timeit2(lambda: b.solve(cold=True))
                t_base.append(t)
                u_base.append(u)
                assert abs(c_base - cost) < 1e-9 * max(1, cost)
            (t, u), c_sp = timeit2(run_sp)
            t_sp.append(t)
            u_sp.append(u)
            assert abs(c_sp - cost) < 1e-6 * max(1, cost), (kind, n, c_sp, cost)
        a.solve(cold=True)
        t_cold, t_sp = np.array(t_cold), np.array(t_sp)
        paired = t_cold / t_sp
        row = dict(instance=kind, n=n, edges=int(a.n_edges), build_s=t_build,
                   cold_s=float(np.median(t_cold)), cold_range_s=[float(t_cold.min()), float(t_cold.max())],
                   cold_cpu_s=float(np.median(u_cold)),
                   cost=cost, bytes_per_edge=a.nbytes / max(a.n_edges, 1),
                   edge_bytes_per_edge=(a._r_col.nbytes + a._r_cost.nbytes + a._c_row.nbytes)
                   / max(a.n_edges, 1), cold_path=path,
                   repeats=int(t_cold.size), load=os.getloadavg()[0])
        row.update(scipy_sparse_s=float(np.median(t_sp)), scipy_sparse_range_s=[float(t_sp.min()), float(t_sp.max())],
                   scipy_sparse_cpu_s=float(np.median(u_sp)),
                   ratio_vs_scipy_sparse=float(np.median(t_cold) / np.median(t_sp)),
                   ratio_vs_scipy_sparse_cpu=float(np.median(u_cold) / np.median(u_sp)),
                   ratio_vs_scipy_sparse_paired_range=[float(paired.min()), float(paired.max())])
        if b is not None:
            row.update(cold_base_s=float(np.median(t_base)), cold_base_cpu_s=float(np.median(u_base)),
                       ratio_base_vs_scipy_sparse=float(np.median(t_base) / np.median(t_sp)))
        t_cold = float(np.median(t_cold))
        u_cold = float(np.median(u_cold))
        if n <= 2000:
            t_lsa, c_lsa = timeit(scipy_dense(n, li, ri, c, T), 1)
            assert abs(c_lsa - cost) < 1e-6 * max(1, cost)
            row.update(scipy_lsa_s=t_lsa, ratio_vs_lsa=t_cold / t_lsa)
        if kind != "dense":
            for m in (1, 10, 100):
                ups = update_sequence(n, inst, m, rng, 20 if m == 1 else reps * 2, kind)
                cl, cr, cc = a.candidates()
                twin = SparseAssignment(n, n, cl, cr, cc, outlier_cost=T)
                twin.solve()
                t_rec, u_rec, fell_back, costs, (t_tw, u_tw) = recycled(a, ups, twin=twin)
                row[f"cold_after_{m}_s"] = t_tw
                row[f"cold_after_{m}_cpu_s"] = u_tw
                row[f"speedup_{m}_same_graphs"] = t_tw / t_rec
                row[f"speedup_{m}_same_graphs_cpu"] = u_tw / u_rec
                row[f"recycled_{m}_s"] = t_rec
                row[f"recycled_{m}_cpu_s"] = u_rec
                row[f"recycled_{m}_cold_fraction"] = fell_back
                row[f"speedup_{m}"] = t_cold / t_rec
                row[f"speedup_{m}_cpu"] = u_cold / u_rec
                if b is not None and m == 1:
                    t_rb, u_rb, fb_b, costs_b, _ = recycled(b, ups)
                    assert np.allclose(costs, costs_b, rtol=1e-9, atol=1e-9)
                    row.update(recycled_1_base_s=t_rb, recycled_1_base_cpu_s=u_rb,
                               recycled_1_base_cold_fraction=fb_b,
                               speedup_1_base=float(np.median(t_base)) / t_rb,
                               speedup_1_base_cpu=float(np.median(u_base)) / u_rb)
            final = a.solve()
            cl, cr, cc = a.candidates()
            check = SparseAssignment(n, n, cl, cr, cc, outlier_cost=T).solve()
            assert abs(final - check) < 1e-6 * max(1, check)
        rows.append(row)
        print(json.dumps({k: (round(v, 6) if isinstance(v, float) else v) for k, v in row.items()}),
              file=sys.stderr)

    hdr = (f"{'instance':9} {'n':>5} {'edges':>8} {'base ms':>8} {'cold ms':>8} {'scipy sp':>9} {'x sp':>5} "
           f"{'x sp cpu':>8} {'LSA ms':>8} {'x LSA':>6} {'base x1':>7} {'rec1 ms':>8} {'x1':>6} {'x1 cpu':>6} "
           f"{'x1 sg':>6} {'rec10':>7} {'x10':>6} {'x10 sg':>6} {'rec100':>7} {'x100':>6} {'x100 sg':>7} {'B/edge':>6}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        def f(k, scale=1e3, w=8, d=2):
            return f"{r[k] * scale:{w}.{d}f}" if k in r else " " * (w - 1) + "-"
        print(f"{r['instance']:9} {r['n']:5d} {r['edges']:8d} {f('cold_base_s')} {f('cold_s')} {f('scipy_sparse_s', w=9)} "
              f"{f('ratio_vs_scipy_sparse', 1, 5)} {f('ratio_vs_scipy_sparse_cpu', 1, 8)} {f('scipy_lsa_s')} "
              f"{f('ratio_vs_lsa', 1, 6)} {f('speedup_1_base', 1, 7, 1)} "
              f"{f('recycled_1_s', 1e3, 8, 3)} {f('speedup_1', 1, 6, 0)} {f('speedup_1_cpu', 1, 6, 0)} "
              f"{f('speedup_1_same_graphs_cpu', 1, 6, 2)} "
              f"{f('recycled_10_s', 1e3, 7)} {f('speedup_10', 1, 6, 1)} {f('speedup_10_same_graphs_cpu', 1, 6, 2)} "
              f"{f('recycled_100_s', 1e3, 7)} {f('speedup_100', 1, 6, 1)} "
              f"{f('speedup_100_same_graphs_cpu', 1, 7, 2)} {r['bytes_per_edge']:6.1f}")
    print(f"(base ms / base x1: the engine of commit {args.base}; cold ms: current; x sp / x LSA: our cold "
          f"time / scipy's, lower is better (cpu: thread CPU time); x1..x100: cold / recycled; "
          f"sg: CPU time of cold solves of the same updated graphs (a twin) / recycled; "
          f"first call incl. numba compile/cache load {compile_s:.2f} s)")
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(dict(quick=args.quick, base=args.base, first_call_s=compile_s,
                       load_after=os.getloadavg(), rows=rows), fh, indent=1)


if __name__ == "__main__":
    main()
