"""Two checks of a key-part detector on labelled frames that ``clothgrasp evaluate`` does not print.

    python tools/keypart_real_checks.py EVAL.json --labels LABELS [--dataset DIR -p NAME:=VALUE ...]

1. Grasp points off the labelled garment or within ``--border-px`` (10) of its
   border: every ``det_uv`` point of the evaluate JSON's records (``clothgrasp
   evaluate --json``) against the record's ``NAME_mask.png`` in ``--labels``.
2. With ``--dataset``: the key-part stage's median wall time (ms) on the
   frames, ``GraspDetector.detect_keypart`` after ``prepare`` (one warm-up
   frame first), with the detector the ``-p`` parameters give.
"""

import argparse
import json
import os
import pathlib
import sys
import time

import cv2
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clothgrasp_ros.commands._common import _parse_overrides  # noqa: E402
from clothgrasp_ros.io.dataset import iter_dataset  # noqa: E402
from clothgrasp_ros.perception.config import config_from_dict  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402


def grasp_border_counts(records, labels, border_px):
    """(points, off the mask, within border_px of its border, frames with points)."""
    points = off = near = frames = 0
    for r in records:
        uv = r.get("det_uv") or []
        if not uv:
            continue
        mask = cv2.imread(os.path.join(labels, r["name"] + "_mask.png"), cv2.IMREAD_GRAYSCALE)
        if mask is None:
            continue
        inside = (mask > 127).astype(np.uint8)
        dist = cv2.distanceTransform(inside, cv2.DIST_L2, 5)
        frames += 1
        for u, v in uv:
            points += 1
            if not inside[int(v), int(u)]:
                off += 1
            elif dist[int(v), int(u)] < border_px:
                near += 1
    return points, off, near, frames


def keypart_stage_ms(dataset, labels, params):
    det = GraspDetector(config_from_dict(params))
    times = []
    for i, s in enumerate(iter_dataset(dataset, labels)):
        frame = det.prepare(s.cloud)
        t0 = time.perf_counter()
        det.detect_keypart(frame)
        if i:  # the first frame warms up
            times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times)), len(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eval_json")
    ap.add_argument("--labels", required=True)
    ap.add_argument("--border-px", type=float, default=10.0)
    ap.add_argument("--dataset")
    ap.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE")
    args = ap.parse_args(argv)
    with open(args.eval_json, encoding="utf-8") as fh:
        records = json.load(fh)["records"]
    pts, off, near, frames = grasp_border_counts(records, args.labels, args.border_px)
    print(
        f"grasp points: {pts} on {frames} frames, {off} off the labelled garment, "
        f"{near} on it within {args.border_px:g} px of its border"
    )
    if args.dataset:
        params = _parse_overrides(args.param)
        ms, n = keypart_stage_ms(args.dataset, args.labels, params)
        print(f"key-part stage median: {ms:.1f} ms over {n} frames")
    return 0


if __name__ == "__main__":
    sys.exit(main())
