"""Same-run time of EFM-F with ``screen_runs=3`` (3 runs, no screening) and 6 (the default for F), the
two calls alternating on each AdelaideRMF-F pair at seed 0, twice each: wall and CPU seconds per call,
the load average, and the per-pair CPU ratio.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/efm_fundamental_screen_timing.py \
        benchmarks/results/efm_fundamental_e16g/timing_screen3_vs_6.json
"""
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from efm_fundamental import SCENES, load  # noqa: E402

from fitmatch import efm  # noqa: E402
from fitmatch.features import detect  # noqa: E402


def main(out_path):
    out = []
    for scene in SCENES:
        ia, ib, src, dst, gt = load(scene)
        f1, f2 = detect(ia), detect(ib)
        for sr in (3, 6, 3, 6):
            t, c = time.perf_counter(), time.process_time()
            efm(f1, f2, model="fundamental", seed=0, screen_runs=sr)
            out.append({"scene": scene, "screen_runs": sr, "seconds": time.perf_counter() - t,
                        "cpu_seconds": time.process_time() - c, "loadavg": os.getloadavg()})
            print(out[-1], flush=True)
    json.dump({"command": "benchmarks/efm_fundamental_screen_timing.py " + out_path,
               "rows": out}, open(out_path, "w"), indent=1)
    for sr in (3, 6):
        r = [x for x in out if x["screen_runs"] == sr]
        print(sr, "wall mean %.2f max %.2f cpu mean %.2f max %.2f" % (np.mean([x["seconds"] for x in r]), max(x["seconds"] for x in r), np.mean([x["cpu_seconds"] for x in r]), max(x["cpu_seconds"] for x in r)))
    a = {x["scene"]: 0 for x in out}
    ratios = [np.sum([x["cpu_seconds"] for x in out if x["scene"] == s and x["screen_runs"] == 6]) / np.sum([x["cpu_seconds"] for x in out if x["scene"] == s and x["screen_runs"] == 3]) for s in a]
    print("cpu ratio 6/3 per pair: median %.2f, range %.2f-%.2f" % (np.median(ratios), min(ratios), max(ratios)))


if __name__ == "__main__":
    main(sys.argv[1])
