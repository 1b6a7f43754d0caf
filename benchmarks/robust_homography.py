"""Benchmark: fitmatch.find_homography vs K-slack alone vs OpenCV USAC (MAGSAC, ACCURATE).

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

Run::

    PYTHONPATH=src python benchmarks/robust_homography.py          # all methods, all pairs
    PYTHONPATH=src python benchmarks/robust_homography.py --quick  # 3 pairs
    PYTHONPATH=src python benchmarks/robust_homography.py --sweep  # also the parameter sweeps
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
        H, mask = cv2.findHomography(src.astype(np.float64), dst.astype(np.float64), flag, eps)
        if H is None:
            return None, np.zeros(len(src), bool), {}
        return H / H[2, 2], mask.ravel().astype(bool), {}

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


def m_no_kslack(eps: float = EPS):
    """Ablation: find_homography's stages 1 and 3 only (pre-filter -> restoration)."""
    from fitmatch.algorithms import robust_homography as rh

    def run(src, dst):
        p = rh.prefilter(src, dst, eps)
        if p.H is None:
            return None, np.zeros(len(src), bool), {}
        r = rh.restore(src, dst, p.H, eps)
        return r.H, r.mask, {}

    return run


def available_methods(only=None):
    meths = {"MAGSAC": m_cv2("USAC_MAGSAC"), "ACCURATE": m_cv2("USAC_ACCURATE")}
    try:
        import fitmatch

        fitmatch.kslack  # noqa: B018  (raises AttributeError/ImportError until issue 2 lands)
        meths["kslack_alone"] = m_kslack(0.1)
        meths["find_homography"] = m_find()
        meths["no_kslack"] = m_no_kslack()
    except (ImportError, AttributeError) as exc:
        print(f"[skip] fitmatch.kslack not available ({exc}); only OpenCV baselines run")
    if only:
        meths = {k: v for k, v in meths.items() if k in only}
    return meths


# --------------------------------------------------------------------------- run
def run_methods(methods: dict, data, verbose=True, shipped=False):
    rows = []
    for name, pair, kind in data:
        if shipped:  # the CMP dataset's own tentative correspondences instead of our SIFT
            src, dst = pair.matches[:, :2].copy(), pair.matches[:, 2:].copy()
        else:
            src, dst = cached_matches(name, pair)
        err = make_error_fn(pair, kind)
        for mname, fn in methods.items():
            t0 = time.perf_counter()
            try:
                H, mask, extra = fn(src, dst)
                note = ""
            except Exception as exc:  # a method that raises counts as a failure, reported
                H, mask, extra, note = None, np.zeros(len(src), bool), {}, f"{type(exc).__name__}: {exc}"
            sec = time.perf_counter() - t0
            e = err(H)
            row = {"pair": name, "method": mname, "n_matches": int(len(src)), "error_px": e,
                   "inliers": int(mask.sum()), "seconds": sec, "failed": bool(not e <= FAIL_PX)}
            if "n_lps" in extra:
                row["n_lps"] = int(extra["n_lps"])
            if "info" in extra:
                row["info"] = extra["info"]
            if note:
                row["note"] = note
            rows.append(row)
            if verbose:
                print(f"  {name:12s} {mname:16s} err {e:9.3f}  inl {row['inliers']:5d}/{len(src):5d}  {sec:7.3f}s {note}",
                      flush=True)
    return rows


def summarize(rows, reference: str = "MAGSAC"):
    """Per method: median error, failures, median time; and against ``reference`` (MAGSAC):
    median/mean error on the pairs the reference solves, pairs won/lost there, and pairs
    the reference solves but the method fails."""
    by = {(r["pair"], r["method"]): r for r in rows}
    ref_ok = [p for (p, m), r in by.items() if m == reference and not r["failed"]]
    out = {}
    for m in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == m]
        errs = np.array([r["error_px"] for r in rs])
        s = {"median_error_px": float(np.median(errs)), "failures": int(sum(r["failed"] for r in rs)),
             "median_seconds": float(np.median([r["seconds"] for r in rs])), "n_pairs": len(rs)}
        mine = [by[(p, m)] for p in ref_ok if (p, m) in by]
        if mine:
            e = np.array([r["error_px"] for r in mine])
            ref = np.array([by[(r["pair"], reference)]["error_px"] for r in mine])
            s.update({f"median_error_on_{reference}_solved_px": float(np.median(e)),
                      f"mean_error_on_{reference}_solved_px": float(np.mean(e)),
                      f"better_than_{reference}": [r["pair"] for r, a, b in zip(mine, e, ref) if a < b],
                      f"worse_than_{reference}": [r["pair"] for r, a, b in zip(mine, e, ref) if a > b],
                      f"fails_where_{reference}_succeeds": [r["pair"] for r in mine if r["failed"]]})
        out[m] = s
    return out


def table(rows, summary) -> str:
    methods = list(summary)
    names = list(dict.fromkeys(r["pair"] for r in rows))
    by = {(r["pair"], r["method"]): r for r in rows}
    head = f"{'pair':12s} {'N':>5s} | " + " | ".join(f"{m[:16]:>16s} err/inl/s" for m in methods)
    lines = [head, "-" * len(head)]
    for n in names:
        cells = []
        for m in methods:
            r = by.get((n, m))
            e = "fail" if r is None else ("inf" if not np.isfinite(r["error_px"]) else f"{r['error_px']:.2f}")
            mark = "*" if r is not None and r["failed"] else " "
            cells.append(f"{e:>9s}{mark}{r['inliers']:5d} {r['seconds']:6.3f}s" if r else " " * 26)
        lines.append(f"{n:12s} {by[(n, methods[0])]['n_matches']:5d} | " + " | ".join(cells))
    lines.append("-" * len(head))
    for m, s in summary.items():
        lines.append(f"{m:16s} median error {s['median_error_px']:.3f} px, failures (>10 px) "
                     f"{s['failures']}/{s['n_pairs']}, median time {s['median_seconds']:.3f} s")
    for m, s in summary.items():
        if "median_error_on_MAGSAC_solved_px" in s and m != "MAGSAC":
            lines.append(f"{m:16s} on the {len(s['better_than_MAGSAC']) + len(s['worse_than_MAGSAC'])} pairs MAGSAC "
                         f"solves: median {s['median_error_on_MAGSAC_solved_px']:.3f} px, mean "
                         f"{s['mean_error_on_MAGSAC_solved_px']:.3f} px; better on {len(s['better_than_MAGSAC'])}, "
                         f"worse on {s['worse_than_MAGSAC']}; fails where MAGSAC succeeds: "
                         f"{s['fails_where_MAGSAC_succeeds']}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="3 pairs only")
    ap.add_argument("--methods", nargs="*", default=None, help="subset of method names")
    ap.add_argument("--sweep", action="store_true", help="also sweep the find_homography parameters")
    ap.add_argument("--shipped-matches", action="store_true",
                    help="CMP pairs only, on the dataset's own tentative matches (a hold-out check of the defaults)")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/robust_homography[_quick].json)")
    args = ap.parse_args(argv)

    import cv2

    cv2.setNumThreads(1)
    data = pairs(args.quick)
    if args.shipped_matches:
        data = [d for d in data if d[2] == "cmp"]
    methods = available_methods(args.methods)
    print(f"{len(data)} pairs, eps = {EPS} px, methods: {', '.join(methods)}")
    rows = run_methods(methods, data, shipped=args.shipped_matches)
    summary = summarize(rows)
    print()
    print(table(rows, summary))
    result = {"eps_px": EPS, "fail_px": FAIL_PX, "ratio": 0.8, "quick": args.quick,
              "matches": "CMP shipped tentative" if args.shipped_matches else "OpenCV SIFT, ratio 0.8",
              "error_definition": {"cmp": "mean ||H a - b|| on gt_points (CMP flag 1)",
                                   "graf": "mean ||H p - H_gt p|| on a 20x20 grid of image 1 inside image 2 under H_gt"},
              "rows": rows, "summary": summary}
    RESULTS.mkdir(parents=True, exist_ok=True)
    stem = "robust_homography" + ("_shipped" if args.shipped_matches else "") + ("_quick" if args.quick else "")
    out = Path(args.out) if args.out else RESULTS / f"{stem}.json"
    out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(f"wrote {out}")
    if args.sweep:
        sw = {"eps_px": EPS, "pairs": [d[0] for d in data], "sweep": sweep(data)}
        sout = out.with_name(out.stem + "_sweep.json")
        sout.write_text(json.dumps(sw, indent=1, default=float) + "\n")
        print(f"wrote {sout}")


def sweep(data):
    """Parameter sweeps that set find_homography's defaults (each a full run over ``data``)."""
    out = {}
    grids = {
        "k": [{"k": k} for k in (1, 0.02, 0.05, 0.1, 0.2, 0.4)],
        "prefilter_factor": [{"prefilter_factor": f} for f in (1.0, 2.0, 3.0, 5.0, 8.0, 15.0)],
        "prefilter_method": [{"prefilter_method": m} for m in ("magsac", "accurate", "default")],
        "refine": [{"refine": r} for r in ("none", "linf", "lsq", "linf+lsq", "robust-lsq")],
        "cauchy_scale": [{"cauchy_scale": c} for c in (0.125, 0.25, 0.375, 0.5)],
        "restore_rounds": [{"restore_rounds": r} for r in (1, 2, 3)],
        "fallback_ratio": [{"fallback_ratio": r} for r in (0.0, 0.5, 0.8, 0.95)],
    }
    for gname, grid in grids.items():
        out[gname] = []
        for kw in grid:
            print(f"sweep {kw}")
            rows = run_methods({f"find_homography{kw}": m_find(**kw)}, data, verbose=False)
            s = next(iter(summarize(rows, reference="").values()))
            s["params"] = kw
            s["errors"] = {r["pair"]: r["error_px"] for r in rows}
            print(f"   median {s['median_error_px']:.3f} px  failures {s['failures']}  median {s['median_seconds']:.3f} s")
            out[gname].append(s)
    return out


if __name__ == "__main__":
    main()
