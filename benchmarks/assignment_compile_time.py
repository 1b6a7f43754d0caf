"""First-call numba compile time of the assignment engine (run with an empty cache).

    D=$(mktemp -d); NUMBA_CACHE_DIR=$D PYTHONPATH=src /usr/bin/time python benchmarks/assignment_compile_time.py

Exercises every engine path once (solve, eager and lazy left/right updates, batch update,
the dense cold path, the dual certificate), prints the cumulative wall time after each step
and every kernel that was compiled for more than one signature (beyond the intended ones).
"""

import time

t0 = time.perf_counter()

import fitmatch.engines.assignment as E  # noqa: E402
from fitmatch.engines.assignment import SparseAssignment  # noqa: E402


def step(name):
    print(f"{name:8} {time.perf_counter() - t0:7.1f} s", flush=True)


a = SparseAssignment(3, 3, [0, 1, 2], [1, 2, 0], [0.1, 0.2, 0.3], outlier_cost=1.0)
a.solve(); step("solve")
a.update_left(0, [0, 1], [0.05, 0.2]); a.solve(); step("left")
a.update_right(0, [1, 2], [0.05, 0.2]); a.solve(); step("right")
a.update_left_many([0, 1], [0, 1, 2], [0, 1], [0.1, 0.1]); a.solve(); step("many")
a.eager = False
a.update_left(0, [0, 1], [0.05, 0.2]); a.update_right(1, [0], [0.1]); a.solve(); step("lazy")
a._cold_start = "dense"; a.solve(cold=True); step("dense")
a.dual_violation(); step("dual")
# _set_list takes its side as a literal True / False: one specialisation per side, on purpose
# (the branch on the side folds away, as in the two copies it replaced)
INTENDED = {"_set_list": 2}
multi = {k: len(v.signatures) for k, v in vars(E).items()
         if hasattr(v, "signatures") and len(v.signatures) > INTENDED.get(k, 1)}
print("kernels with several signatures:", multi or "none",
      "(intended:", ", ".join(f"{k} {len(getattr(E, k).signatures)}" for k in INTENDED) + ")")
