"""Image check of a CMP pair's hand-checked points and of EFM's models there.

For each hand-checked point ``a_i`` (image A) the image A is warped into image B by a homography
``H`` and a (2r+1)² patch around ``H a_i`` is aligned with image B by normalised cross-correlation
over shifts of up to ``s`` px: the shift is where image B's content actually is, relative to
``H a_i`` (independent of the hand-checked ``b_i``). Done for the reference homography
(``<name>_model.txt``, exact on the hand-checked points by construction) and for every model of
:func:`fitmatch.algorithms.efm.images.efm_images`. Printed per point: each homography's distance to
the hand-checked ``b_i``, and its NCC shift (px) and peak; then each model's mean error against the
hand-checked points and against the image-checked points ``H_ref a_i + shift`` (points whose patch
leaves the image are checked with a smaller patch, or skipped).

    PYTHONPATH=src python benchmarks/cmp_point_check.py [--pair BruggeSquare] [--seed 0]

Writes benchmarks/results/cmp_point_check_<pair>.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import cv2
import numpy as np

from fitmatch.algorithms.efm.images import efm_images
from fitmatch.datasets.image_pairs import cmp_homogr
from fitmatch.geometry.homography import apply_homography


def ncc_shift(A, B, H, q, r=30, s=20):
    """(dx, dy, peak) aligning the warped patch of A at q with B, or None if it leaves the image."""
    W = cv2.warpPerspective(A, H, (B.shape[1], B.shape[0]), flags=cv2.INTER_LINEAR)
    for rr, ss in ((r, s), (15, 12)):
        x, y = int(round(q[0])), int(round(q[1]))
        if x - rr - ss < 0 or y - rr - ss < 0 or x + rr + ss >= B.shape[1] or y + rr + ss >= B.shape[0]:
            continue
        tpl = W[y - rr:y + rr + 1, x - rr:x + rr + 1]
        win = B[y - rr - ss:y + rr + ss + 1, x - rr - ss:x + rr + ss + 1]
        res = cv2.matchTemplate(win, tpl, cv2.TM_CCOEFF_NORMED)
        _, peak, _, loc = cv2.minMaxLoc(res)
        return float(loc[0] - ss), float(loc[1] - ss), float(peak)
    return None


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pair", default="BruggeSquare")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    pair = cmp_homogr(args.pair)
    A, B = cv2.imread(str(pair.image_a), 0), cv2.imread(str(pair.image_b), 0)
    a, b = pair.gt_points[:, :2], pair.gt_points[:, 2:]
    H_ref = pair.H          # image A -> image B, exact on the hand-checked points
    load = os.getloadavg()
    r = efm_images(pair.image_a, pair.image_b, seed=args.seed)
    models = [np.asarray(H, float) for H in r.result.models]
    counts = [int(np.sum(r.result.labels == k)) for k in range(len(models))]
    names = ["reference"] + [f"efm{k} ({counts[k]} matches)" for k in range(len(models))]
    Hs = [H_ref] + models
    rows, checked = [], []
    for i in range(len(a)):
        row = {"point": i, "a": a[i].tolist(), "b": b[i].tolist()}
        for nm, H in zip(names, Hs):
            q = apply_homography(H, a[i:i + 1])[0]
            row[nm] = {"to_hand_point": float(np.linalg.norm(q - b[i])), "ncc_shift": ncc_shift(A, B, H, q)}
        sh = row["reference"]["ncc_shift"]
        checked.append(None if sh is None else (apply_homography(H_ref, a[i:i + 1])[0] + sh[:2]))
        rows.append(row)
        print(f"point {i} a=({a[i][0]:.0f},{a[i][1]:.0f}): " + "  ".join(
            f"{nm.split(' ')[0]} {row[nm]['to_hand_point']:.1f}px shift "
            + ("-" if row[nm]["ncc_shift"] is None else
               f"({row[nm]['ncc_shift'][0]:+.0f},{row[nm]['ncc_shift'][1]:+.0f}) ncc {row[nm]['ncc_shift'][2]:.2f}")
            for nm in names))
    ok = [i for i, c in enumerate(checked) if c is not None]
    C = np.array([checked[i] for i in ok])
    summary = {}
    for nm, H in zip(names, Hs):
        hand = float(np.mean(np.linalg.norm(apply_homography(H, a) - b, axis=1)))
        img = float(np.mean(np.linalg.norm(apply_homography(H, a[ok]) - C, axis=1)))
        per = np.linalg.norm(apply_homography(H, a[ok]) - C, axis=1)
        summary[nm] = {"mean_to_hand_points": hand, "mean_to_image_checked": img,
                       "per_point_to_image_checked": per.tolist()}
        print(f"{nm:22s} mean to hand-checked points {hand:6.2f} px; to image-checked points {img:6.2f} px "
              f"(per point {np.round(per, 1).tolist()})")
    print(f"hand-checked points moved by the image check: "
          f"{np.round(np.linalg.norm(C - b[ok], axis=1), 1).tolist()} px (points {ok})")
    out = Path(args.out or f"benchmarks/results/cmp_point_check_{args.pair}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"command": " ".join(sys.argv), "loadavg": load, "policy": r.policy,
                               "seconds": r.timings, "points": rows, "summary": summary,
                               "image_checked_points": ok}, indent=1, default=float))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
