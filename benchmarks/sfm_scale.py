"""How the known-rotation SfM LP scales, and which backend wins.

    PYTHONPATH=src python benchmarks/sfm_scale.py [--quick] [--sizes 10000,50000,200000]
        [--budget 900] [--backends house] [--kslack-first] [--no-kslack] [--out PATH]

For each size: a synthetic scene (cameras on a sphere, points in a box, 15% outliers of
10-40 px, noise 0.3 px), one cold L1 LP (k="all") and a K-slack run (K = 10%), each in its own
subprocess (peak RSS per size). Reports s/LP, peak memory, the fitted exponent of s/LP against
M, and K-slack total / one cold L1 LP (``--kslack-first``: only the first, cold K-slack LP,
for sizes where a whole run does not fit the time). A size whose single LP exceeds --budget s is stopped.
``--backends DATASET`` times the first K-slack LP (K=10%) of a real set with HiGHS simplex,
HiGHS IPM and Clarabel. Writes benchmarks/results/sfm_scale.json.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results"


def scene_for(m_obs: int, seed: int = 0, **overrides):
    """The synthetic scene of about ``m_obs`` observations; ``overrides`` go to ``synthetic_scene``."""
    from fitmatch.datasets.sfm import synthetic_scene

    n_points = max(10, int(m_obs / 5))  # 4..6 views per point -> ~5 obs per point
    n_cams = max(6, min(60, int(np.sqrt(m_obs) / 5)))
    kw = dict(views=(4, 6), noise=0.3, outlier_fraction=0.15, seed=seed)
    kw.update(overrides)
    return synthetic_scene(n_cams, n_points, **kw)


def child(mode: str, arg: str, backend: str, k: str):
    import fitmatch
    from fitmatch.datasets import sfm as ds
    from fitmatch.problems.sfm import KnownRotationSfM

    if arg.startswith("syn:"):
        scene, _ = scene_for(int(arg[4:]))
    else:
        scene = ds.load(arg)
    t0 = time.perf_counter()
    prob = KnownRotationSfM(scene.obs, scene.K, scene.R, 2.0, (0.1, 100.0))
    prob.rows()
    build = time.perf_counter() - t0
    kk = "all" if k == "all" else float(k)
    max_rounds = 1 if mode == "first" else None
    out = {"n_obs": int(scene.n_obs), "n_rows": int(prob.rows().A.shape[0]), "n_vars": int(prob.n_vars),
           "build_s": build, "backend": backend, "k": k}
    if mode == "first":
        from fitmatch.engines.lp import KSlackLP
        import math
        r = prob.rows()
        lp = KSlackLP(r.A, r.b, r.owner, prob.n_data, k=math.ceil(kk * prob.n_data) if k != "all" else prob.n_data,
                      backend=backend)
        t = time.perf_counter()
        sol = lp.solve()
        out.update(first_lp_s=time.perf_counter() - t, iterations=sol.iterations, objective=sol.objective)
    else:
        t = time.perf_counter()
        res = fitmatch.kslack(prob, k=kk, backend=backend)
        out.update(total_s=time.perf_counter() - t, lps=res.n_lps,
                   lp_seconds=[r.seconds for r in res.rounds], removed=int((~res.inliers).sum()))
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def run_child(args, budget):
    cmd = [sys.executable, __file__, "--child", *args]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=budget)
    except subprocess.TimeoutExpired:
        return {"stopped_after_s": budget}
    if p.returncode != 0:
        return {"error": p.stderr[-2000:]}
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--child", nargs=4, metavar=("MODE", "ARG", "BACKEND", "K"))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", default="10000,50000,200000")
    ap.add_argument("--budget", type=float, default=900.0)
    ap.add_argument("--backend", default="clarabel")
    ap.add_argument("--backends", default=None, help="real data set for the backend comparison")
    ap.add_argument("--backend-budget", type=float, default=300.0)
    ap.add_argument("--no-kslack", action="store_true", help="only the cold L1 LP per size")
    ap.add_argument("--kslack-first", action="store_true",
                    help="K-slack (K = 10%%): only its first LP (cold), not the whole run")
    ap.add_argument("--out", default=str(OUT / "sfm_scale.json"))
    a = ap.parse_args(argv)
    if a.child:
        return child(*a.child)
    path = Path(a.out)
    results = json.loads(path.read_text()) if path.exists() else {}
    if a.backends:
        rows = []
        for be in ("highs-simplex", "highs-ipm", "clarabel"):
            r = run_child(["first", a.backends, be, "0.1"], a.backend_budget)
            r["backend"] = be
            rows.append(r)
            print(f"{a.backends} first K-slack LP (K=10%) {be}: "
                  + (f"{r['first_lp_s']:.1f} s, {r['iterations']} it, obj {r['objective']:.6g}, "
                     f"peak {r['peak_rss_mb']:.0f} MB" if "first_lp_s" in r else str(r)), flush=True)
        results.setdefault("backends", {})[a.backends] = rows
        path.write_text(json.dumps(results, indent=1))
    sizes = [int(s) for s in ("3000,10000".split(",") if a.quick else a.sizes.split(","))]
    scale = results.setdefault("scale", {})
    for m in sizes:
        first = run_child(["first", f"syn:{m}", a.backend, "all"], a.budget)
        entry = scale.get(str(m), {})
        entry["l1_first"] = first
        print(f"M={m}: one cold L1 LP: " + (f"{first['first_lp_s']:.1f} s ({first['n_rows']} rows, "
              f"{first['n_vars']} vars), peak {first['peak_rss_mb']:.0f} MB" if "first_lp_s" in first else str(first)),
              flush=True)
        if not a.no_kslack and a.kslack_first and "first_lp_s" in first:
            ks = run_child(["first", f"syn:{m}", a.backend, "0.1"], a.budget)
            entry["kslack_first"] = ks
            print("   K-slack 10%, first LP: " + (f"{ks['first_lp_s']:.1f} s ({ks['iterations']} it), "
                  f"ratio to the cold L1 LP {ks['first_lp_s'] / first['first_lp_s']:.2f}, peak "
                  f"{ks['peak_rss_mb']:.0f} MB" if "first_lp_s" in ks else str(ks)), flush=True)
        elif not a.no_kslack and "first_lp_s" in first:
            ks = run_child(["kslack", f"syn:{m}", a.backend, "0.1"], a.budget)
            entry["kslack"] = ks
            if "total_s" in ks:
                print(f"   K-slack 10%: {ks['lps']} LPs, {ks['total_s']:.1f} s, ratio total / cold L1 LP "
                      f"{ks['total_s'] / first['first_lp_s']:.2f}, peak {ks['peak_rss_mb']:.0f} MB", flush=True)
            else:
                print("   K-slack:", ks, flush=True)
        scale[str(m)] = entry
        path.write_text(json.dumps(results, indent=1))
    ms = [int(m) for m, e in scale.items() if "first_lp_s" in e["l1_first"]]
    if len(ms) >= 2:
        t = [scale[str(m)]["l1_first"]["first_lp_s"] for m in ms]
        p = np.polyfit(np.log(ms), np.log(t), 1)[0]
        results["growth_exponent_s_per_lp"] = float(p)
        print(f"fitted exponent of s/LP vs M: {p:.2f}")
    path.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
