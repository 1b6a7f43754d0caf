"""Same-run time of EFM-F at several ``screen_runs`` (default: 3, i.e. 3 runs without screening, and 6),
the calls alternating on each AdelaideRMF-F pair at seed 0, twice each: wall and CPU seconds per call,
the load average, and each setting's per-pair CPU ratio to the first one.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/efm_fundamental_screen_timing.py \
        benchmarks/results/efm_fundamental_e16g/timing_screen3_vs_6.json [--settings 3 6 12]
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


def main(out_path, settings=(3, 6)):
    out = []
    for scene in SCENES:
        ia, ib, src, dst, gt = load(scene)
        f1, f2 = detect(ia), detect(ib)
        for sr in list(settings) * 2:
            t, c = time.perf_counter(), time.process_time()
            efm(f1, f2, model="fundamental", seed=0, screen_runs=sr)
            out.append({"scene": scene, "screen_runs": sr, "seconds": time.perf_counter() - t,
                        "cpu_seconds": time.process_time() - c, "loadavg": os.getloadavg()})
            print(out[-1], flush=True)
    json.dump({"command": "benchmarks/efm_fundamental_screen_timing.py " + out_path
               + ("" if tuple(settings) == (3, 6) else " --settings " + " ".join(map(str, settings))),
               "rows": out}, open(out_path, "w"), indent=1)
    for sr in settings:
        r = [x for x in out if x["screen_runs"] == sr]
        print(sr, "wall mean %.2f max %.2f cpu mean %.2f max %.2f" % (np.mean([x["seconds"] for x in r]), max(x["seconds"] for x in r), np.mean([x["cpu_seconds"] for x in r]), max(x["cpu_seconds"] for x in r)))
    scenes = list(dict.fromkeys(x["scene"] for x in out))

    def cpu(s, sr):
        return np.sum([x["cpu_seconds"] for x in out if x["scene"] == s and x["screen_runs"] == sr])

    for sr in settings[1:]:
        ratios = [cpu(s, sr) / cpu(s, settings[0]) for s in scenes]
        print("cpu ratio %d/%d per pair: median %.2f, range %.2f-%.2f"
              % (sr, settings[0], np.median(ratios), min(ratios), max(ratios)))


if __name__ == "__main__":
    args = sys.argv[1:]
    settings = (3, 6)
    if "--settings" in args:
        k = args.index("--settings")
        settings = tuple(int(x) for x in args[k + 1:])
        args = args[:k]
    main(args[0], settings)
