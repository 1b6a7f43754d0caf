"""Benchmark: fitmatch.find_homography against OpenCV USAC, PoseLib, pycolmap and pymagsac.

Data: the 8 CMP homogr pairs shipped in ``shared/data/homogr_lebeda_matas`` and Oxford
Graffiti img1 -> img2..img6. Matches: OpenCV SIFT + Lowe ratio 0.8
(:func:`fitmatch.features.sift_matches`), cached per pair outside the repository
(``$FITMATCH_CACHE`` or ``/tmp/fitmatch-cache``) so reruns skip detection.

Error of an estimate H (maps image A -> image B, pixels):
* CMP pairs: mean one-way transfer error ``||H a - b||`` on the hand-checked points
  (``gt_points``, CMP flag 1);
* Graffiti: mean ``||H p - H_gt p||`` over a 20 x 20 grid of points of image 1 restricted
  to those that ``H_gt`` maps inside image 2 (the visible overlap).
A failure is an error > 10 px (or no H at all).

Every method gets the same matches and the same 2 px threshold, single-threaded; peers
(``pip install -e ".[bench]"``) are skipped when not installed. Time per call: the median
of ``--repeat`` calls after one warm-up call, the methods taking turns call by call, all in
the same run; CPU time of the calling thread (``time.thread_time``, what the table shows and
the time ratios use) and wall time (also in the JSON and ratio rows); the machine's load
average is recorded beside them.

``--cv``: a grid of find_homography configurations on all pairs; defaults chosen by
leave-one-pair-out cross-validation (for each held-out pair, the configuration with the
lowest mean of log(min(error, 10 px)) on the other pairs, ties broken by the median);
the cross-validated error of each pair is that of its own selection.

Run::

    PYTHONPATH=src python benchmarks/robust_homography.py               # -> results/robust_homography_peers.json
    PYTHONPATH=src python benchmarks/robust_homography.py --quick       # 3 pairs, 1 repeat
    PYTHONPATH=src python benchmarks/robust_homography.py --cv          # + grid and cross-validation
    PYTHONPATH=src python benchmarks/robust_homography.py --shipped-matches  # CMP's own matches
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

# every method single-threaded: the machine is shared, and BLAS/OpenCV threads only add noise
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

FAIL_PX = 10.0
EPS = 2.0
CACHE = Path(os.environ.get("FITMATCH_CACHE", "/tmp/fitmatch-cache")) / "robust_homography"
RESULTS = Path(__file__).resolve().parent / "results"


# --------------------------------------------------------------------------- data
def pairs(quick: bool = False):
    """[(name, ImagePair, kind)] with kind 'cmp' or 'graf'."""
    from fitmatch.datasets.image_pairs import CMP_PAIRS, GRAF_TARGETS, cmp_homogr, oxford_graf

    out = [(n, cmp_homogr(n), "cmp") for n in CMP_PAIRS]
    out += [(f"graf1-{t}", oxford_graf(t), "graf") for t in GRAF_TARGETS]
    if quick:
        keep = {"boat", "BruggeTower", "graf1-3"}
        out = [p for p in out if p[0] in keep]
    return out


def cached_matches(name: str, pair, ratio: float = 0.8):
    """SIFT ratio matches of a pair, from the cache when present."""
    from fitmatch.features import sift_matches

    CACHE.mkdir(parents=True, exist_ok=True)
    f = CACHE / f"{name}_ratio{ratio:g}.npz"
    if f.exists():
        with np.load(f) as z:
            return z["src"], z["dst"]
    src, dst = sift_matches(pair.image_a, pair.image_b, ratio=ratio)
    np.savez(f, src=src, dst=dst)
    return src, dst


def grid_in_overlap(pair, n: int = 20) -> np.ndarray:
    import cv2

    from fitmatch.geometry.homography import apply_homography

    ha, wa = cv2.imread(str(pair.image_a), cv2.IMREAD_GRAYSCALE).shape
    hb, wb = cv2.imread(str(pair.image_b), cv2.IMREAD_GRAYSCALE).shape
    gx, gy = np.meshgrid(np.linspace(0, wa - 1, n), np.linspace(0, ha - 1, n))
    g = np.column_stack([gx.ravel(), gy.ravel()])
    q = apply_homography(pair.H, g)
    ok = (q[:, 0] >= 0) & (q[:, 0] <= wb - 1) & (q[:, 1] >= 0) & (q[:, 1] <= hb - 1)
    return g[ok]


def make_error_fn(pair, kind: str):
    from fitmatch.geometry.homography import apply_homography

    if kind == "cmp":
        a, b = pair.gt_points[:, :2], pair.gt_points[:, 2:]
    else:
        a = grid_in_overlap(pair)
        b = apply_homography(pair.H, a)

    def err(H):
        if H is None or not np.all(np.isfinite(H)):
            return float("inf")
        d = np.linalg.norm(apply_homography(H, a) - b, axis=1)
        return float(d.mean()) if np.all(np.isfinite(d)) else float("inf")

    return err


# --------------------------------------------------------------------------- methods
def m_cv2(flag_name: str, eps: float = EPS):
    import cv2

    flag = getattr(cv2, flag_name)

    def run(src, dst):
        H, mask = cv2.findHomography(src, dst, flag, eps)
        if H is None:
            return None, np.zeros(len(src), bool), {}
        return H / H[2, 2], mask.ravel().astype(bool), {}

    return run


def m_poselib(eps: float = EPS):
    import poselib

    def run(src, dst):
        H, info = poselib.estimate_homography(src, dst, {"max_reproj_error": eps, "seed": 0}, {})
        return H / H[2, 2], np.asarray(info["inliers"], bool), {}

    return run


def m_pycolmap(eps: float = EPS):
    import pycolmap

    opt = pycolmap.RANSACOptions()
    opt.max_error = eps
    opt.random_seed = 0

    def run(src, dst):
        r = pycolmap.estimate_homography_matrix(src, dst, opt)
        if r is None:
            return None, np.zeros(len(src), bool), {}
        return r["H"] / r["H"][2, 2], np.asarray(r["inlier_mask"], bool).ravel(), {}

    return run


def m_pymagsac(eps: float = EPS):
    """MAGSAC++ (pymagsac), uniform sampler, ``sigma_th`` = eps."""
    import pymagsac

    def run(src, dst):
        c = np.ascontiguousarray(np.c_[src, dst])
        w1, h1 = src.max(axis=0) + 1
        w2, h2 = dst.max(axis=0) + 1
        H, mask = pymagsac.findHomography(c, float(w1), float(h1), float(w2), float(h2), np.zeros(0), 0, True, eps)
        if H is None or not np.all(np.isfinite(H)) or np.abs(H).sum() == 0:
            return None, np.zeros(len(src), bool), {}
        return H / H[2, 2], np.asarray(mask, bool).ravel(), {}

    return run


def m_kslack(k=0.1, eps: float = EPS):
    import fitmatch

    def run(src, dst):
        res = fitmatch.kslack(fitmatch.Homography(src, dst, eps), k=k)
        return res.model, np.asarray(res.inliers, bool), {"n_lps": res.n_lps}

    return run


def m_find(eps: float = EPS, **kw):
    import fitmatch

    def run(src, dst):
        H, mask, info = fitmatch.find_homography(src, dst, eps=eps, **kw)
        return H, mask, {"n_lps": info.n_lps, "info": info.as_dict()}

    return run


#: Ablations of find_homography: one stage or option changed against the defaults.
ABLATIONS = {
    "fh_no_search": {"search_hypotheses": 0},
    "fh_keep3": {"search_keep": 3},
    "fh_no_lo": {"search_lo": 0},
    "fh_refine_ml": {"refine": "ml"},
    "fh_refine_sigma": {"refine": "sigma"},
    "fh_refine_cauchy": {"refine": "robust-lsq"},
    "fh_refine_lsq": {"refine": "lsq"},
    "fh_refine_none": {"refine": "none"},
    "fh_kslack_test": {"inlier_test": "kslack"},
    "fh_with_check": {"fallback_ratio": 0.8},
    "fh_with_kslack": {"k": 0.1},
}
#: Peers: (name, factory, module that must import).
PEERS = (("USAC_MAGSAC", lambda: m_cv2("USAC_MAGSAC"), "cv2"), ("USAC_ACCURATE", lambda: m_cv2("USAC_ACCURATE"), "cv2"),
         ("PoseLib", m_poselib, "poselib"), ("pycolmap", m_pycolmap, "pycolmap"),
         ("pymagsac++", m_pymagsac, "pymagsac"))


def available_methods(only=None, ablations=True, kslack_alone=False):
    import importlib

    meths = {"find_homography": m_find()}
    for name, make, mod in PEERS:
        try:
            importlib.import_module(mod)
        except ImportError:
            print(f"[skip] {name}: {mod} not installed (pip install -e '.[bench]')")
            continue
        meths[name] = make()
    if ablations:
        meths.update({name: m_find(**kw) for name, kw in ABLATIONS.items()})
    if kslack_alone:
        meths["kslack_alone"] = m_kslack(0.1)
    if only:
        meths = {k: v for k, v in meths.items() if k in only}
    return meths


def load_average() -> list:
    try:
        return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        return [float("nan")] * 3


# --------------------------------------------------------------------------- run
def load_pairs(data, shipped=False):
    out = []
    for name, pair, kind in data:
        if shipped:  # the CMP dataset's own tentative correspondences instead of our SIFT
            src, dst = pair.matches[:, :2].copy(), pair.matches[:, 2:].copy()
        else:
            src, dst = cached_matches(name, pair)
        out.append((name, np.ascontiguousarray(src, np.float64), np.ascontiguousarray(dst, np.float64),
                    make_error_fn(pair, kind)))
    return out


def run_methods(methods: dict, loaded, verbose=True, repeat: int = 1):
    """One row per (pair, method): error, inliers, median wall and CPU seconds of ``repeat`` calls.

    With ``repeat > 1`` every method is called once as a warm-up, then the methods take turns
    (one call each per turn, ``repeat`` turns), so that a change of the machine's load hits them
    alike. CPU seconds are the calling thread's (``time.thread_time``): every method runs
    single-threaded in it, and unlike wall time this does not count the time the thread waits
    while other processes run."""
    rows = []
    for name, src, dst, err in loaded:
        res = {}
        turns = repeat + (1 if repeat > 1 else 0)
        for r in range(turns):
            for mname, fn in methods.items():
                t0, c0 = time.perf_counter(), time.thread_time()
                note = ""
                try:
                    H, mask, extra = fn(src, dst)
                except Exception as exc:  # a method that raises counts as a failure, reported
                    H, mask, extra, note = None, np.zeros(len(src), bool), {}, f"{type(exc).__name__}: {exc}"
                sec, cpu = time.perf_counter() - t0, time.thread_time() - c0
                out = res.setdefault(mname, {"wall": [], "cpu": []})
                out.update(H=H, mask=mask, extra=extra, note=note)
                if repeat == 1 or r > 0:
                    out["wall"].append(sec)
                    out["cpu"].append(cpu)
        for mname in methods:
            o = res[mname]
            H, mask, extra, note = o["H"], o["mask"], o["extra"], o["note"]
            sec, cpu = float(np.median(o["wall"])), float(np.median(o["cpu"]))
            e = err(H)
            row = {"pair": name, "method": mname, "n_matches": int(len(src)), "error_px": e,
                   "inliers": int(np.asarray(mask).sum()), "seconds": sec, "cpu_seconds": cpu,
                   "failed": bool(not e <= FAIL_PX)}
            if "n_lps" in extra:
                row["n_lps"] = int(extra["n_lps"])
            if "info" in extra:
                row["path"] = extra["info"]["path"]
                row["sigma_px"] = extra["info"]["sigma"]
            if note:
                row["note"] = note
            rows.append(row)
            if verbose:
                print(f"  {name:12s} {mname:18s} err {e:9.3f}  inl {row['inliers']:5d}/{len(src):5d}  "
                      f"cpu {1000 * cpu:8.2f} ms  wall {1000 * sec:8.2f} ms {note}", flush=True)
    return rows


PEER_NAMES = tuple(name for name, _, _ in PEERS)


def summarize(rows, time_reference: str = "PoseLib"):
    """Per method: median / capped-mean error, failures, median time, time against ``time_reference``
    (median over pairs of the per-pair ratio), and the pairs some peer solves (< 10 px) but it fails."""
    by = {(r["pair"], r["method"]): r for r in rows}
    pairs = list(dict.fromkeys(r["pair"] for r in rows))
    peers = [m for m in dict.fromkeys(r["method"] for r in rows) if m in PEER_NAMES]
    out = {}
    for m in dict.fromkeys(r["method"] for r in rows):
        rs = [by[(p, m)] for p in pairs if (p, m) in by]
        errs = np.array([r["error_px"] for r in rs])
        s = {"median_error_px": float(np.median(errs)),
             "mean_capped_error_px": float(np.mean(np.minimum(errs, FAIL_PX))),
             "failures": int(sum(r["failed"] for r in rs)), "n_pairs": len(rs),
             "median_seconds": float(np.median([r["seconds"] for r in rs])),
             "median_cpu_seconds": float(np.median([r["cpu_seconds"] for r in rs]))}
        if all((r["pair"], time_reference) in by for r in rs):
            ref = {r["pair"]: by[(r["pair"], time_reference)] for r in rs}
            s[f"median_time_ratio_to_{time_reference}"] = float(np.median(
                [r["cpu_seconds"] / ref[r["pair"]]["cpu_seconds"] for r in rs]))
            s[f"median_wall_time_ratio_to_{time_reference}"] = float(np.median(
                [r["seconds"] / ref[r["pair"]]["seconds"] for r in rs]))
        s["fails_where_a_peer_succeeds"] = [
            r["pair"] for r in rs if r["failed"] and any(not by[(r["pair"], q)]["failed"] for q in peers if (r["pair"], q) in by)]
        out[m] = s
    if peers:
        best = min(peers, key=lambda q: out[q]["median_error_px"])
        out["_best_peer"] = {"method": best, "median_error_px": out[best]["median_error_px"]}
    return out


def markdown_table(rows, summary, methods=None) -> str:
    methods = methods or [m for m in summary if not m.startswith("_")]
    names = list(dict.fromkeys(r["pair"] for r in rows))
    by = {(r["pair"], r["method"]): r for r in rows}
    lines = ["| pair | N | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    for n in names:
        cells = []
        for m in methods:
            r = by.get((n, m))
            if r is None:
                cells.append("")
                continue
            e = "inf" if not np.isfinite(r["error_px"]) else f"{r['error_px']:.2f}"
            cells.append(f"{e}{'*' if r['failed'] else ''} / {1000 * r['cpu_seconds']:.2f}")
        lines.append(f"| {n} | {by[(n, methods[0])]['n_matches']} | " + " | ".join(cells) + " |")
    ref = next((k[len("median_time_ratio_to_"):] for k in summary[methods[0]] if k.startswith("median_time_ratio_to_")), None)
    lines.append("| **median error (px)** | | " + " | ".join(f"**{summary[m]['median_error_px']:.3f}**" for m in methods) + " |")
    lines.append("| mean of min(error, 10) | | " + " | ".join(f"{summary[m]['mean_capped_error_px']:.3f}" for m in methods) + " |")
    lines.append("| failures (> 10 px) | | " + " | ".join(f"{summary[m]['failures']}/{summary[m]['n_pairs']}" for m in methods) + " |")
    lines.append("| median CPU ms per call | | " + " | ".join(f"{1000 * summary[m]['median_cpu_seconds']:.2f}" for m in methods) + " |")
    lines.append("| median wall ms per call | | " + " | ".join(f"{1000 * summary[m]['median_seconds']:.2f}" for m in methods) + " |")
    if ref:
        for key, what in ((f"median_time_ratio_to_{ref}", "CPU time"), (f"median_wall_time_ratio_to_{ref}", "wall time")):
            lines.append(f"| median {what} / {ref} | | " + " | ".join(
                f"{summary[m][key]:.2f}" if key in summary[m] else "" for m in methods) + " |")
    lines.append("| fails where a peer succeeds | | " + " | ".join(
        ", ".join(summary[m]["fails_where_a_peer_succeeds"]) or "none" for m in methods) + " |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- cross-validation
#: The configurations cross-validated (every other parameter at its default). Left out after
#: earlier grids: no consensus search (2 px worse on graf, graf1-3), restoring the 3 best
#: hypotheses, the sigma-consensus fit and a pre-filter factor of 5 (none lowered the in-sample
#: error of the best configuration; a 102-point grid with them made the per-fold choice unstable).
CV_GRID = {
    "search_hypotheses": (100, 300),
    "search_sample": (8, 16),
    "search_threshold": (0.5, 1.0),
    "search_lo": (0, 3),
    "refine": ("ml", "symmetric"),
}


#: find_homography's defaults, in the grid's terms.
DEFAULT_CFG = {"search_hypotheses": 300, "search_sample": 16, "search_threshold": 0.5, "search_lo": 3,
               "refine": "symmetric"}


def cv_configs():
    import itertools

    keys = list(CV_GRID)
    return [dict(zip(keys, vals)) for vals in itertools.product(*(CV_GRID[k] for k in keys))]


def _select(E, cols):
    """Row of E (configs x items) with the lowest mean of log(min(error, 10 px)) over ``cols``
    (the geometric mean of the capped errors: every training item counts, a failure at most
    as much as a 10 px error); ties by the lower median."""
    sub = np.minimum(E[:, cols], FAIL_PX)
    score = np.mean(np.log(np.maximum(sub, 1e-6)), axis=1)
    order = np.lexsort((np.median(sub, axis=1), np.round(score, 9)))
    return int(order[0])


def cross_validate(loaded, groups=None):
    """Leave-one-pair-out CV over ``loaded`` items; items with the same ``groups`` entry (the same
    image pair with other matches) leave together."""
    configs = cv_configs()
    names = [n for n, *_ in loaded]
    groups = list(groups or names)
    E = np.empty((len(configs), len(loaded)))
    for c, kw in enumerate(configs):
        rows = run_methods({"cfg": m_find(**kw)}, loaded, verbose=False)
        E[c] = [r["error_px"] for r in rows]
        print(f"  cfg {c:3d} {kw}  median {np.median(E[c]):.3f}", flush=True)
    P = len(loaded)
    best_in = _select(E, list(range(P)))
    cv_err, chosen = np.empty(P), [None] * P
    for g in dict.fromkeys(groups):
        test = [q for q in range(P) if groups[q] == g]
        c = _select(E, [q for q in range(P) if groups[q] != g])
        for q in test:
            cv_err[q], chosen[q] = E[c, q], c

    def stats(errs, idx):
        e = np.asarray(errs)[idx]
        return {"median_error_px": float(np.median(e)), "mean_capped_error_px": float(np.mean(np.minimum(e, FAIL_PX))),
                "failures": int((e > FAIL_PX).sum()), "n": len(idx)}

    subsets = {"all": list(range(P))}
    for tag in dict.fromkeys(n.split("/")[1] if "/" in n else "sift" for n in names):
        subsets[tag] = [i for i, n in enumerate(names) if (n.split("/")[1] if "/" in n else "sift") == tag]
    return {
        "grid": CV_GRID, "configs": configs, "pairs": names, "groups": groups, "errors": E.tolist(),
        "selection": "lowest mean of log(min(error, 10 px)) over the training items, ties by the median; "
                     "all items of the held-out image pair leave together",
        "in_sample": {"config": configs[best_in], "errors": dict(zip(names, E[best_in].tolist())),
                      **{k: stats(E[best_in], v) for k, v in subsets.items()}},
        "cross_validated": {"errors": dict(zip(names, cv_err.tolist())),
                            "chosen": {n: configs[c] for n, c in zip(names, chosen)},
                            **{k: stats(cv_err, v) for k, v in subsets.items()}},
        "default_config_errors": {kw_name: dict(zip(names, E[configs.index(kw)].tolist()))
                                  for kw_name, kw in (("default", DEFAULT_CFG),) if kw in configs},
    }


# --------------------------------------------------------------------------- main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="3 pairs, 1 repeat, no ablations")
    ap.add_argument("--methods", nargs="*", default=None, help="subset of method names")
    ap.add_argument("--repeat", type=int, default=None, help="timed calls per pair and method (default 5; quick 1)")
    ap.add_argument("--cv", action="store_true", help="also the configuration grid and leave-one-pair-out CV")
    ap.add_argument("--kslack-alone", action="store_true", help="also K-slack on all matches (slow)")
    ap.add_argument("--shipped-matches", action="store_true",
                    help="CMP pairs only, on the dataset's own tentative matches")
    ap.add_argument("--out", default=None,
                    help="JSON path (default benchmarks/results/robust_homography_peers[_shipped][_quick].json)")
    args = ap.parse_args(argv)

    import cv2

    cv2.setNumThreads(1)
    data = pairs(args.quick)
    if args.shipped_matches:
        data = [d for d in data if d[2] == "cmp"]
    loaded = load_pairs(data, shipped=args.shipped_matches)
    repeat = args.repeat or (1 if args.quick else 5)
    methods = available_methods(args.methods, ablations=not args.quick, kslack_alone=args.kslack_alone)
    print(f"{len(data)} pairs, eps = {EPS} px, {repeat} timed calls, methods: {', '.join(methods)}")
    load_before = load_average()
    rows = run_methods(methods, loaded, repeat=repeat)
    load_after = load_average()
    summary = summarize(rows)
    main_methods = [m for m in ("find_homography",) + PEER_NAMES if m in summary]
    print()
    print(markdown_table(rows, summary, main_methods))
    abl = [m for m in summary if m.startswith("fh_") or m == "kslack_alone"]
    if abl:
        print()
        print(markdown_table(rows, summary, ["find_homography"] + abl))
    print(f"\nload average (1, 5, 15 min) before {load_before}, after {load_after}")
    result = {"eps_px": EPS, "fail_px": FAIL_PX, "ratio": 0.8, "quick": args.quick, "repeat": repeat,
              "matches": "CMP shipped tentative" if args.shipped_matches else "OpenCV SIFT, ratio 0.8",
              "error_definition": {"cmp": "mean ||H a - b|| on gt_points (CMP flag 1)",
                                   "graf": "mean ||H p - H_gt p|| on a 20x20 grid of image 1 inside image 2 under H_gt"},
              "load_average_before": load_before, "load_average_after": load_after,
              "ablations": ABLATIONS, "rows": rows, "summary": summary}
    if args.cv:
        print("\ncross-validation grid (SIFT matches and, for the CMP pairs, the dataset's own matches):")
        items = loaded if args.shipped_matches else loaded + [
            (f"{n}/cmp-matches", *rest) for n, *rest in load_pairs([d for d in data if d[2] == "cmp"], shipped=True)]
        cvr = cross_validate(items, groups=[n.split("/")[0] for n, *_ in items])
        result["cv"] = cvr
        ins, cvd = cvr["in_sample"], cvr["cross_validated"]
        print(f"in-sample choice {ins['config']}")
        for tag in (k for k in ins if isinstance(ins[k], dict) and "median_error_px" in ins[k]):
            print(f"  {tag:12s} in-sample median {ins[tag]['median_error_px']:.3f} px (capped mean "
                  f"{ins[tag]['mean_capped_error_px']:.3f}) | leave-one-pair-out median {cvd[tag]['median_error_px']:.3f} px "
                  f"(capped mean {cvd[tag]['mean_capped_error_px']:.3f}, failures {cvd[tag]['failures']}/{cvd[tag]['n']})")
        for n in cvr["pairs"]:
            print(f"  {n:24s} in-sample {ins['errors'][n]:8.3f}  CV {cvd['errors'][n]:8.3f}  chosen {cvd['chosen'][n]}")
    RESULTS.mkdir(parents=True, exist_ok=True)
    stem = "robust_homography_peers" + ("_shipped" if args.shipped_matches else "") + ("_quick" if args.quick else "")
    out = Path(args.out) if args.out else RESULTS / f"{stem}.json"
    out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
