"""Exact SBR matching at scale: the former ``nearest_descriptors`` against the current one, same run.

Both compute the exact k = 2 nearest neighbours (L2) of every left descriptor among the right ones
by blocked float32 matrix products, a float32 top-(k+2) screen per row and a float64 re-rank:

* **old** (commit 642607f and earlier, reproduced verbatim below as ``old_nearest_descriptors``):
  ``a @ b.T`` per 16 MiB block (a fresh array each time), a compiled insertion scan of every
  entry, the float64 re-rank in numpy (a (rows, 4, d) float64 temporary, two stable argsorts);
* **new** (:func:`fitmatch.features.nearest_descriptors`): sgemm into one preallocated 64 MiB
  buffer (500+ rows per block), one compiled kernel per block doing the screen (a chunk of 64
  columns is skipped after one vectorised test for an entry above the row's m-th best) and
  the float64 re-rank.

For every size the two results are compared: identical neighbour indices (and the SBR 0.8
matches) are asserted, up to exact float64 distance ties (reported). Data: synthetic unit
Gaussian descriptors (128-D, seeded), and real SIFT of the CMP pair Boston (contrast 0.005, the
only shipped pair reaching 35k features: 35 000 / 28 089 at cap 35 000; smaller sizes are the
first n of these). The stage split (GEMM / screen / re-rank) is measured at the largest size.

Usage::

    PYTHONPATH=src python benchmarks/sbr_speed.py            # 1k ... 35k, synthetic and Boston
    PYTHONPATH=src python benchmarks/sbr_speed.py --quick    # 1k, 5k; synthetic only

Times are wall-clock and process CPU seconds on a shared 2-core machine: read the ratios.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))


# ------------------------------------------------------------------------------------------------
# the former implementation (fitmatch/features.py at commit 642607f), kept here for the comparison
# ------------------------------------------------------------------------------------------------
# the sorted insert is unchanged: shared with the library
from fitmatch.features import _insert_sorted as _old_insert_sorted  # noqa: E402


@njit(cache=True)
def _old_top_m_rows(S, shift, m):  # pragma: no cover - compiled
    n, k = S.shape
    idx = np.empty((n, m), np.int64)
    val = np.empty((n, m), np.float32)
    bi = np.empty(m, np.int64)
    bv = np.empty(m, np.float32)
    for i in range(n):
        row = S[i]
        for j in range(m):
            _old_insert_sorted(bv, bi, j, row[j] - shift[j], j)
        thr = bv[m - 1]
        for j in range(m, k):
            s = row[j] - shift[j]
            if s > thr:
                _old_insert_sorted(bv, bi, m - 1, s, j)
                thr = bv[m - 1]
        idx[i] = bi
        val[i] = bv
    return idx, val


def old_nearest_descriptors(d1, d2, k=2, *, block_bytes=1 << 24, exact_recheck=2):
    d1 = np.asarray(d1)
    d2 = np.asarray(d2)
    k = min(int(k), len(d2))
    m = min(k + max(int(exact_recheck), 0), len(d2))
    n1, n2 = len(d1), len(d2)
    a32 = np.ascontiguousarray(d1, dtype=np.float32)
    b32 = np.ascontiguousarray(d2, dtype=np.float32)
    nb = np.einsum("ij,ij->i", d2, d2, dtype=np.float64)
    half_nb = (0.5 * nb).astype(np.float32)
    idx = np.empty((n1, k), np.int64)
    dist = np.empty((n1, k), np.float64)
    rows = max(1, int(block_bytes) // (4 * n2))
    for s in range(0, n1, rows):
        e = min(n1, s + rows)
        S = a32[s:e] @ b32.T
        cand, _ = _old_top_m_rows(S, half_nb, m)
        diff = np.asarray(d1[s:e], np.float64)[:, None, :] - np.asarray(d2[cand], np.float64)
        d2x = np.einsum("ijk,ijk->ij", diff, diff)
        o1 = np.argsort(cand, axis=1, kind="stable")
        cand = np.take_along_axis(cand, o1, axis=1)
        d2x = np.take_along_axis(d2x, o1, axis=1)
        o2 = np.argsort(d2x, axis=1, kind="stable")[:, :k]
        idx[s:e] = np.take_along_axis(cand, o2, axis=1)
        dist[s:e] = np.sqrt(np.take_along_axis(d2x, o2, axis=1))
    return idx, dist


# ------------------------------------------------------------------------------------------------
def timed(fn, *a, **kw):
    w, c = time.perf_counter(), time.process_time()
    out = fn(*a, **kw)
    return out, time.perf_counter() - w, time.process_time() - c


def unit_rows(rng, n, d=128):
    x = rng.standard_normal((n, d)).astype(np.float32)
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def compare(old, new, d1, d2, ratio=0.8):
    """Rows whose neighbour indices differ, and whether each difference is an exact float64 tie."""
    (io, do), (i_n, dn) = old, new
    rows = np.flatnonzero(np.any(io != i_n, axis=1))
    ties = 0
    for r in rows:  # a difference is acceptable only between neighbours at equal float64 distance
        a = np.float64(d1[r])
        dd_o = np.linalg.norm(a - np.float64(d2[io[r]]), axis=1)
        dd_n = np.linalg.norm(a - np.float64(d2[i_n[r]]), axis=1)
        ties += bool(np.allclose(dd_o, dd_n, rtol=0, atol=1e-12))
    sbr_o = do[:, 0] < ratio * do[:, 1]
    sbr_n = dn[:, 0] < ratio * dn[:, 1]
    same_sbr = bool(np.array_equal(sbr_o, sbr_n) and np.array_equal(io[sbr_o, 0], i_n[sbr_n, 0]))
    return {"rows_differ": int(len(rows)), "rows_differ_ties": int(ties), "max_abs_dist_diff": float(np.max(np.abs(do - dn))),
            "sbr_matches": int(sbr_n.sum()), "sbr_identical": same_sbr}


def stage_split(d1, d2, block_bytes=1 << 26):
    """The new implementation's loop with GEMM and kernel timed separately (CPU and wall seconds)."""
    from fitmatch.features import _knn_block

    n1, n2 = len(d1), len(d2)
    a32, b32 = np.ascontiguousarray(d1, np.float32), np.ascontiguousarray(d2, np.float32)
    half = (0.5 * np.einsum("ij,ij->i", d2, d2, dtype=np.float64)).astype(np.float32)
    rows = max(1, min(n1, block_bytes // (4 * n2)))
    S = np.empty((rows, n2), np.float32)
    idx, dist = np.empty((n1, 2), np.int64), np.empty((n1, 2))
    tg = [0.0, 0.0]
    tk = [0.0, 0.0]
    for s in range(0, n1, rows):
        e = min(n1, s + rows)
        w, c = time.perf_counter(), time.process_time()
        np.matmul(a32[s:e], b32.T, out=S[:e - s])
        w2, c2 = time.perf_counter(), time.process_time()
        _knn_block(S[:e - s], half, a32, b32, s, 4, 2, idx, dist)
        tg[0] += w2 - w
        tg[1] += c2 - c
        tk[0] += time.perf_counter() - w2
        tk[1] += time.process_time() - c2
    flops = 2.0 * n1 * n2 * d1.shape[1]
    return {"rows_per_block": rows, "gemm_wall": tg[0], "gemm_cpu": tg[1], "kernel_wall": tk[0], "kernel_cpu": tk[1],
            "gemm_gflops_cpu": flops / max(tg[1], 1e-9) / 1e9}


def old_stage_split(d1, d2, block_bytes=1 << 24):
    n1, n2 = len(d1), len(d2)
    a32, b32 = np.ascontiguousarray(d1, np.float32), np.ascontiguousarray(d2, np.float32)
    half = (0.5 * np.einsum("ij,ij->i", d2, d2, dtype=np.float64)).astype(np.float32)
    rows = max(1, block_bytes // (4 * n2))
    t = np.zeros((3, 2))
    for s in range(0, n1, rows):
        e = min(n1, s + rows)
        w0, c0 = time.perf_counter(), time.process_time()
        S = a32[s:e] @ b32.T
        w1, c1 = time.perf_counter(), time.process_time()
        cand, _ = _old_top_m_rows(S, half, 4)
        w2, c2 = time.perf_counter(), time.process_time()
        diff = np.asarray(d1[s:e], np.float64)[:, None, :] - np.asarray(d2[cand], np.float64)
        d2x = np.einsum("ijk,ijk->ij", diff, diff)
        o1 = np.argsort(cand, axis=1, kind="stable")
        cand = np.take_along_axis(cand, o1, axis=1)
        d2x = np.take_along_axis(d2x, o1, axis=1)
        np.argsort(d2x, axis=1, kind="stable")
        w3, c3 = time.perf_counter(), time.process_time()
        t += [[w1 - w0, c1 - c0], [w2 - w1, c2 - c1], [w3 - w2, c3 - c2]]
    flops = 2.0 * n1 * n2 * d1.shape[1]
    return {"rows_per_block": rows, "gemm_wall": t[0, 0], "gemm_cpu": t[0, 1], "scan_wall": t[1, 0],
            "scan_cpu": t[1, 1], "recheck_wall": t[2, 0], "recheck_cpu": t[2, 1],
            "gemm_gflops_cpu": flops / max(t[0, 1], 1e-9) / 1e9}


def flann_efm(args, pair_name="Boston", cap=35000, contrast=0.005, seed=0):
    """EFM with the exact SBR matching against EFM with FLANN's (monkeypatched into efm's module for
    this measurement only): agreement of the two SBR matchings, EFM time, matches and the error on
    the pair's hand-checked points (mean / max px, the model with most matches)."""
    import fitmatch.algorithms.efm as E
    from fitmatch.datasets.image_pairs import cmp_homogr
    from fitmatch.features import detect, match_ratio
    from fitmatch.geometry.homography import apply_homography

    pair = cmp_homogr(pair_name)
    f1 = detect(pair.image_a, cap, contrast_threshold=contrast)
    f2 = detect(pair.image_b, cap, contrast_threshold=contrast)
    a, b = pair.gt_points[:, :2], pair.gt_points[:, 2:]
    ex, tw_ex, tc_ex = timed(match_ratio, f1, f2, 0.8)
    fl, tw_fl, tc_fl = timed(match_ratio, f1, f2, 0.8, method="flann")
    se, sf = set(map(tuple, ex.tolist())), set(map(tuple, fl.tolist()))
    out = {"command": " ".join(sys.argv), "pair": pair_name, "n_features": [len(f1), len(f2)],
           "sbr_exact": len(ex), "sbr_flann": len(fl), "flann_recall": len(se & sf) / max(1, len(se)),
           "flann_precision": len(se & sf) / max(1, len(sf)), "sbr_seconds_exact": tw_ex, "sbr_seconds_flann": tw_fl,
           "sbr_cpu_exact": tc_ex, "sbr_cpu_flann": tc_fl, "efm": {}}
    print(f"{pair_name} {len(f1)} / {len(f2)}: SBR 0.8 exact {len(ex)} ({tw_ex:.2f} s), FLANN {len(fl)} ({tw_fl:.2f} s), "
          f"FLANN recall {out['flann_recall']:.3f} precision {out['flann_precision']:.3f}", flush=True)
    orig = E.match_ratio
    for name, method in (("exact", "exact"), ("flann", "flann")):
        E.match_ratio = (lambda f1_, f2_, r, method=method, **kw: orig(f1_, f2_, r, method=method, **kw))
        try:
            res, w, c = timed(E.efm, f1, f2, seed=seed)
        finally:
            E.match_ratio = orig
        rec = {"seconds": w, "cpu": c, "n_matches": int(len(res.matches)), "n_models": len(res.models),
               "timings": res.timings, "energy": float(res.energy)}
        if res.models:
            H = res.models[int(np.argmax(np.bincount(res.labels)))]
            e = np.linalg.norm(apply_homography(H, a) - b, axis=1)
            rec["error_mean"], rec["error_max"] = float(e.mean()), float(e.max())
        out["efm"][name] = rec
        print(f"  EFM with {name:5s} SBR: {w:.1f} s (SBR stage {res.timings.get('initial_matching', float('nan')):.1f} s), "
              f"{rec['n_matches']} matches, {rec['n_models']} models, energy {rec['energy']:.1f}, error "
              f"{rec.get('error_mean', float('inf')):.2f} / {rec.get('error_max', float('inf')):.2f} px", flush=True)
    p = Path(args.out).with_name("sbr_flann_efm.json")
    p.write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {p}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 5000, 10000, 20000, 35000],
                    help="left feature counts n1 (right: n1 * 28089 / 35000)")
    ap.add_argument("--data", nargs="*", default=["synthetic", "boston"], choices=["synthetic", "boston"])
    ap.add_argument("--block-sweep", type=int, nargs="*", default=[16, 32, 64, 128],
                    help="block sizes (MiB) of the new implementation timed at the largest size (real data)")
    ap.add_argument("--flann-efm", action="store_true",
                    help="only: EFM on Boston (35k x 28k features) with the exact SBR matching and with OpenCV FLANN's "
                         "approximate one substituted for it (a measurement, not an efm option)")
    ap.add_argument("--quick", action="store_true", help="sizes 1k and 5k, synthetic only, no sweep")
    ap.add_argument("--out", default="benchmarks/results/sbr_speed.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.data, args.block_sweep = [1000, 5000], ["synthetic"], []
    from fitmatch.features import nearest_descriptors

    if args.flann_efm:
        return flann_efm(args)
    # numba compilation outside the timings
    e4 = np.eye(8, dtype=np.float32)
    old_nearest_descriptors(e4, e4)
    nearest_descriptors(e4, e4)
    nmax = max(args.sizes)
    sets = {}
    if "synthetic" in args.data:
        rng = np.random.default_rng(0)
        sets["synthetic"] = (unit_rows(rng, nmax), unit_rows(rng, int(round(nmax * 28089 / 35000))))
    if "boston" in args.data:
        from fitmatch.datasets.image_pairs import cmp_homogr
        from fitmatch.features import detect

        pair = cmp_homogr("Boston")
        f1 = detect(pair.image_a, 35000, contrast_threshold=0.005)
        f2 = detect(pair.image_b, 35000, contrast_threshold=0.005)
        sets["boston"] = (f1.descriptors, f2.descriptors)
        print(f"Boston features (contrast 0.005, cap 35000): {len(f1)} / {len(f2)}", flush=True)
    out = {"command": " ".join(sys.argv), "rows": [], "split": {}, "block_sweep": []}
    print(f"{'data':10s} {'n1 x n2':>15s} {'old wall':>9s} {'new wall':>9s} {'old/new':>8s} {'old cpu':>8s} "
          f"{'new cpu':>8s} {'old/new':>8s}  identical (rows differ / of which exact ties)  SBR0.8 identical")
    for name, (D1, D2) in sets.items():
        for n in sorted(args.sizes):
            n1 = min(n, len(D1))
            n2 = min(len(D2), int(round(n * 28089 / 35000)))
            d1, d2 = D1[:n1], D2[:n2]
            old, ow, oc = timed(old_nearest_descriptors, d1, d2, 2)
            new, nw, nc = timed(nearest_descriptors, d1, d2, 2)
            cmp = compare(old, new, d1, d2)
            if cmp["rows_differ"] != cmp["rows_differ_ties"]:
                raise AssertionError(f"{name} {n1}x{n2}: {cmp['rows_differ'] - cmp['rows_differ_ties']} rows differ "
                                     "beyond exact ties")
            row = {"data": name, "n1": n1, "n2": n2, "old_wall": ow, "new_wall": nw, "old_cpu": oc, "new_cpu": nc,
                   "ratio_wall": ow / nw, "ratio_cpu": oc / nc, **cmp}
            out["rows"].append(row)
            print(f"{name:10s} {f'{n1}x{n2}':>15s} {ow:9.2f} {nw:9.2f} {ow / nw:8.2f} {oc:8.2f} {nc:8.2f} {oc / nc:8.2f}  "
                  f"{cmp['rows_differ'] == 0} ({cmp['rows_differ']} / {cmp['rows_differ_ties']})  "
                  f"{cmp['sbr_identical']} ({cmp['sbr_matches']} matches)", flush=True)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=1))
    # stage split at the largest size, old and new, each data set
    for name, (D1, D2) in sets.items():
        n1 = min(nmax, len(D1))
        n2 = min(len(D2), int(round(nmax * 28089 / 35000)))
        so = old_stage_split(D1[:n1], D2[:n2])
        sn = stage_split(D1[:n1], D2[:n2])
        out["split"][name] = {"n1": n1, "n2": n2, "old": so, "new": sn}
        print(f"split {name} {n1}x{n2} (CPU s): old GEMM {so['gemm_cpu']:.2f} ({so['gemm_gflops_cpu']:.0f} GFLOP/s, "
              f"{so['rows_per_block']} rows) + scan {so['scan_cpu']:.2f} + float64 re-rank/sorts {so['recheck_cpu']:.2f} | "
              f"new GEMM {sn['gemm_cpu']:.2f} ({sn['gemm_gflops_cpu']:.0f} GFLOP/s, {sn['rows_per_block']} rows) + "
              f"kernel (screen + re-rank) {sn['kernel_cpu']:.2f}", flush=True)
    if args.block_sweep:
        name = "boston" if "boston" in sets else next(iter(sets))
        D1, D2 = sets[name]
        n1 = min(nmax, len(D1))
        n2 = min(len(D2), int(round(nmax * 28089 / 35000)))
        for mib in args.block_sweep:
            sp = stage_split(D1[:n1], D2[:n2], block_bytes=mib << 20)
            _, w, c = timed(nearest_descriptors, D1[:n1], D2[:n2], 2, block_bytes=mib << 20)
            out["block_sweep"].append({"data": name, "MiB": mib, "wall": w, "cpu": c, **sp})
            print(f"block {mib:4d} MiB ({sp['rows_per_block']} rows): {w:.2f} s wall, {c:.2f} s CPU; GEMM "
                  f"{sp['gemm_cpu']:.2f} s CPU ({sp['gemm_gflops_cpu']:.0f} GFLOP/s), kernel {sp['kernel_cpu']:.2f}",
                  flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
