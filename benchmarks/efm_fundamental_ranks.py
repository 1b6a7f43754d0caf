"""Descriptor ranks of EFM-F's matches made with the appearance gate Q alone (``descriptor_rank=0``;
``--descriptor-rank k``: with EFM's rank gate at k), on AdelaideRMF-F pairs: for each match ``(p, q)``, the rank of ``q`` among the nearest right
descriptors (L2) of ``p``, split into matches within 2 px (Sampson) of some labelled motion's F
("on") and the others ("off"; each motion's F fitted by 8-point + LM on its labelled matches).

    PYTHONPATH=src python benchmarks/efm_fundamental_ranks.py [--scenes breadcartoychips boardgame breadcube]
        [--descriptor-rank 0] [--out ...]

Writes benchmarks/results/efm_fundamental_ranks.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from efm_fundamental import load  # noqa: E402

RANKS = (1, 2, 3, 5, 10, 20, 50)


def main(argv=None):
    from fitmatch import efm
    from fitmatch.features import detect, nearest_descriptors
    from fitmatch.models.fundamental import eight_point, refine_fundamental, sampson_distance

    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", nargs="*", default=["breadcartoychips", "boardgame", "breadcube"])
    ap.add_argument("--descriptor-rank", type=int, default=0, help="efm's descriptor_rank for the run (0: Q alone)")
    ap.add_argument("--out", default="benchmarks/results/efm_fundamental_ranks.json")
    args = ap.parse_args(argv)
    rows = []
    print("pair              matches  on   " + "  ".join(f"rank<{k}: on/off" for k in RANKS))
    for scene in args.scenes:
        ia, ib, src, dst, gt = load(scene)
        f1, f2 = detect(ia), detect(ib)
        res = efm(f1, f2, model="fundamental", seed=0, descriptor_rank=args.descriptor_rank)
        Fs = [refine_fundamental(eight_point(src[gt == k], dst[gt == k]), src[gt == k], dst[gt == k])
              for k in sorted(set(gt[gt > 0].tolist()))]
        m = res.matches
        on = sampson_distance(Fs, f1.xy[m[:, 0]], f2.xy[m[:, 1]]).min(axis=1) <= 2.0
        idx, _ = nearest_descriptors(f1.descriptors[m[:, 0]], f2.descriptors, k=max(RANKS))
        hit = idx == m[:, 1:2]
        rank = np.where(hit.any(axis=1), hit.argmax(axis=1), max(RANKS))
        row = {"scene": scene, "matches": int(len(m)), "on": int(on.sum()),
               "on_within": {k: float(np.mean(rank[on] < k)) for k in RANKS},
               "off_within": {k: float(np.mean(rank[~on] < k)) for k in RANKS}, "loadavg": os.getloadavg()}
        rows.append(row)
        print(f"{scene:17s} {len(m):6d} {on.sum():5d}   " + "  ".join(
            f"{row['on_within'][k]:.2f}/{row['off_within'][k]:.2f}   " for k in RANKS), flush=True)
    def count(r, side):
        return r["on"] if side == "on_within" else r["matches"] - r["on"]

    tot = {side: {k: float(sum(r[side][k] * count(r, side) for r in rows if count(r, side))
                           / max(1, sum(count(r, side) for r in rows))) for k in RANKS}
           for side in ("on_within", "off_within")}
    print("all pairs         " + " " * 14 + "  ".join(f"{tot['on_within'][k]:.2f}/{tot['off_within'][k]:.2f}   "
                                                     for k in RANKS))
    out = {"command": " ".join(sys.argv), "rows": rows, "all": tot}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
