"""Where the net loses a visible key part: its probabilities inside the labelled polygon.

    python tools/net_keypart_misses.py --dataset DIR [--labels LABELS] [--model NET.onnx]
        [-p NAME:=VALUE ...] [--json OUT.json]

For every sample with a visible key part: the net's mean probability of
each class over the labelled polygon (at the net's resolution), the share
of the polygon's pixels whose most probable class is a key part, and the
best region each rule of the detector finds (``net_region: class`` and
``keypart``) with no threshold, anywhere and near the label (the key-part
probabilities kept within 10 net pixels of the polygon), with its label,
confidence, area (frame pixels) and how far its centre lies from the
polygon's (frame pixels).  A miss is then one of:
the net does not see a key part there (low key-part share), it sees one of
the wrong class, or the region is not confident or large enough for the
thresholds, or a more confident region elsewhere wins.
"""

import argparse
import json
import os
import pathlib
import sys

import cv2
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clothgrasp_ros.commands._common import _parse_overrides  # noqa: E402
from clothgrasp_ros.io.dataset import iter_dataset  # noqa: E402
from clothgrasp_ros.perception.config import config_from_dict  # noqa: E402
from clothgrasp_ros.perception.keypart.net.channels import CLASSES, KEYPART_CLASSES  # noqa: E402
from clothgrasp_ros.perception.keypart.net.detector import best_region  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402


def polygon_mask(polygon_uv, shape, size):
    full = np.zeros(shape, np.uint8)
    pts = np.rint(np.asarray(polygon_uv, np.float64)).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(full, [pts], 1)
    return cv2.resize(full, size, interpolation=cv2.INTER_NEAREST).astype(bool)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--labels", default=None)
    ap.add_argument("--model", default="", help="net file (default: the bundled net)")
    ap.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    params = {"keypart_detector": "net", "model_path": args.model}
    params.update(_parse_overrides(args.param))
    config = config_from_dict(params, source="-p")
    det = GraspDetector(config)
    net = det.keypart_detector
    rows = []
    for s in iter_dataset(args.dataset, args.labels):
        kp = s.meta.get("keypart") or {}
        if kp.get("label") not in KEYPART_CLASSES or not kp.get("visible", True):
            continue
        frame = det.prepare(s.cloud)
        prob = net.probabilities(frame)
        h, w = prob.shape[1:]
        inside = polygon_mask(kp["polygon_uv"], s.cloud.shape, (w, h))
        scale = frame.shape[0] / float(h)
        centre = np.argwhere(inside).mean(axis=0) * scale
        row = {
            "name": s.name,
            "label": kp["label"],
            "mean_prob": {
                c: round(float(prob[k][inside].mean()), 3) for k, c in enumerate(CLASSES)
            },
            "keypart_share": round(float(np.isin(prob.argmax(0)[inside], [2, 3, 4]).mean()), 3),
        }
        # near the label: the key-part probabilities kept within 10 px (net pixels) of it
        near = cv2.dilate(inside.astype(np.uint8), np.ones((21, 21), np.uint8)).astype(bool)
        local = prob.copy()
        local[2:, ~near] = 0.0
        for rule in ("class", "keypart"):
            for where, p in (("best", prob), ("near_label", local)):
                found = best_region(p, 0.0, 1.0, merge=rule == "keypart")
                key = f"{rule}_{where}"
                if found is None:
                    row[key] = None
                    continue
                label, region, conf = found
                d = float(np.hypot(*(np.argwhere(region).mean(axis=0) * scale - centre)))
                row[key] = {
                    "label": label,
                    "confidence": round(conf, 3),
                    "area_px": int(region.sum() * scale * scale),
                    "centre_off_px": round(d, 1),
                }
        rows.append(row)
        print(json.dumps(row))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
