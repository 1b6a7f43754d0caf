"""Per-call time of the STE refit: analytic Jacobian (fitmatch.geometry.ste_refine, now) against
the refit before it (commit be9f2dd: the same residuals in numpy, finite-difference Jacobian
estimated by scipy with 9 extra evaluations per iteration, budget 9 * max_nfev; reproduced here
as ``before_refit``).

    PYTHONPATH=src python benchmarks/ste_refit_speed.py [--problems 30]

Random problems: 20..800 matches of a random homography, 0.5 px noise, 20 % of them 1.5 px
further off, a start with ~2 px translation and a perspective perturbation. Prints mean ms per
call and the relative objective difference; writes benchmarks/results/ste_refit_speed.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from fitmatch.geometry.homography import apply_homography, normalize_scale, normalizing_transform
from fitmatch.geometry.ste_refine import refine_homography_ste, ste_sum


def _numpy_residuals(x, a, b, s1, s2, eps=1e-3):
    """The residuals of the refit before the analytic Jacobian (numpy, one array op per term)."""
    Hx = x.reshape(3, 3)
    ph = a @ Hx[:, :2].T + Hx[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        fa = ph[:, :2] / ph[:, 2:3]
        try:
            Hi = np.linalg.inv(Hx)
        except np.linalg.LinAlgError:
            return np.full(2 * len(a) + 1, 1e6)
        qh = b @ Hi[:, :2].T + Hi[:, 2]
        fb = qh[:, :2] / qh[:, 2:3]
    ef = np.sqrt(np.sum((fa - b) ** 2, axis=1)) / s2
    eb = np.sqrt(np.sum((fb - a) ** 2, axis=1)) / s1
    r = np.concatenate([np.sqrt(np.sqrt(ef ** 2 + eps ** 2)), np.sqrt(np.sqrt(eb ** 2 + eps ** 2)), [np.sum(x ** 2) - 1.0]])
    r[~np.isfinite(r)] = 1e6
    return r


def fd_refit(H, src, dst, max_nfev):
    T1, T2 = normalizing_transform(src), normalizing_transform(dst)
    a = src @ T1[:2, :2].T + T1[:2, 2]
    b = dst @ T2[:2, :2].T + T2[:2, 2]
    Hn = T2 @ normalize_scale(H) @ np.linalg.inv(T1)
    sol = least_squares(lambda x: _numpy_residuals(x, a, b, T1[0, 0], T2[0, 0]), (Hn / np.linalg.norm(Hn)).ravel(),
                        method="lm", max_nfev=9 * max_nfev)
    Hr = normalize_scale(np.linalg.inv(T2) @ sol.x.reshape(3, 3) @ T1)
    return Hr if ste_sum(Hr, src, dst) < ste_sum(H, src, dst) else H


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--problems", type=int, default=30)
    ap.add_argument("--out", default="benchmarks/results/ste_refit_speed.json")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    refine_homography_ste(np.eye(3), rng.uniform(0, 9, (8, 2)), rng.uniform(0, 9, (8, 2)))  # numba warm-up
    out = {"command": " ".join(sys.argv), "rows": []}
    for nf in (20, 200):
        t_new, t_fd, rel = [], [], []
        for _ in range(args.problems):
            n = int(rng.integers(20, 800))
            H = np.array([[1.0, 0.1, 20], [-0.05, 0.9, 5], [2e-4, -1e-4, 1.0]])
            H = H + rng.normal(0, 0.02, (3, 3)) * [[1, 1, 100], [1, 1, 100], [1e-3, 1e-3, 0]]
            p = rng.uniform(0, 800, (n, 2))
            q = apply_homography(H, p) + rng.normal(0, 0.5, (n, 2))
            off = rng.random(n) < 0.2
            q[off] += rng.normal(0, 1.5, (off.sum(), 2))
            H0 = H.copy()
            H0[0, 2] += rng.normal(0, 2)
            H0[2, 0] += rng.normal(0, 2e-5)
            t = time.perf_counter()
            Hn = refine_homography_ste(H0, p, q, max_nfev=nf)
            t_new.append(time.perf_counter() - t)
            t = time.perf_counter()
            Hf = fd_refit(H0, p, q, nf)
            t_fd.append(time.perf_counter() - t)
            rel.append((ste_sum(Hn, p, q) - ste_sum(Hf, p, q)) / ste_sum(Hf, p, q))
        row = {"max_nfev": nf, "ms_analytic": 1e3 * float(np.mean(t_new)), "ms_before": 1e3 * float(np.mean(t_fd)),
               "speedup": float(np.mean(t_fd) / np.mean(t_new)), "rel_objective_diff_max": float(np.max(rel)),
               "rel_objective_diff_min": float(np.min(rel)), "fraction_not_worse": float(np.mean(np.array(rel) <= 1e-9))}
        out["rows"].append(row)
        print(f"max_nfev={nf}: analytic {row['ms_analytic']:.1f} ms/call, before (numpy, finite-difference) {row['ms_before']:.1f} "
              f"ms/call (x{row['speedup']:.1f}); (new - before)/before objective in [{row['rel_objective_diff_min']:.1e}, "
              f"{row['rel_objective_diff_max']:.1e}], not worse in {row['fraction_not_worse']:.0%}", flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
