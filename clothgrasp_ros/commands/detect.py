"""``clothgrasp detect FILE.pcd|BAG... [--model MODEL] [--json] [--figure OUT.png] [--bag OUT]``.

Inputs are PCD files and rosbag2 bags (each PointCloud2 of the bag's cloud
topic is a frame).  ``--bag OUT`` writes a rosbag2 bag of the run for
Foxglove or RViz: per frame the input cloud (and its colour image), the
key-part mask and contour, the grasp PoseArray and the markers, on the
topics of the node graph and with the frame's stamp (a bag input's recorded
header; a PCD file's: the time it was detected).
"""

from __future__ import annotations

import json
import os
import sys

from ..evaluation.figures import detection_figure
from ._common import add_input_arguments, detector_from_args, input_frames
from .bagout import DetectionBag

HELP = "find the key part and the two grasp points in PCD files or rosbag2 bags"


def register(p):
    add_input_arguments(
        p,
        "+",
        "organized PCD files (e.g. a camera frame) or rosbag2 bags (a folder with "
        "metadata.yaml, a .mcap or .db3 file)",
    )
    p.add_argument(
        "--json", action="store_true", help="print one JSON object per file, one per line"
    )
    p.add_argument(
        "--figure",
        metavar="OUT.png",
        help="draw the paper's Figure 4 panels (one file: OUT.png; several: OUT_<name>.png)",
    )
    p.add_argument(
        "--mask",
        choices=("auto", "dataset"),
        default="auto",
        help="garment foreground: segment it (auto, default) or read NAME_mask.png beside the file",
    )
    p.add_argument(
        "--bag",
        metavar="OUT",
        help="also write the run as a rosbag2 bag OUT (a new folder): input cloud, mask, contour, "
        "grasp PoseArray and markers with the frames' stamps",
    )
    p.add_argument(
        "--bag-storage",
        choices=("mcap", "sqlite3"),
        default="mcap",
        help="storage of --bag (default mcap, what Foxglove opens directly)",
    )
    p.add_argument(
        "--frame-id",
        default="camera_rgb_optical_frame",
        help="frame_id of the --bag messages of PCD inputs (default camera_rgb_optical_frame)",
    )


def _figure_path(base: str, pcd: str, many: bool, index=None) -> str:
    if not many:
        return base
    root, ext = os.path.splitext(base)
    name = os.path.splitext(os.path.basename(os.path.normpath(pcd)))[0]
    return f"{root}_{name}{'' if index is None else f'_{index:05d}'}{ext or '.png'}"


def _human(name: str, result: dict) -> str:
    if result["label"] is None:
        return f"{name}: no detection ({result['timings_ms'].get('total', 0):.0f} ms)"
    pts = (
        "; ".join(
            f"uv=({p['uv'][0]}, {p['uv'][1]}) xyz=({p['xyz'][0]:+.3f}, {p['xyz'][1]:+.3f}, {p['xyz'][2]:.3f}) m"
            for p in result["grasp_points"]
        )
        or "no grasp points"
    )
    return f"{name}: {result['label']}: {pts} ({result['timings_ms'].get('total', 0):.0f} ms)"


def _frames(path, args):
    """(cloud, mask, bag frame or None, None) of one input's frames; an error ends it with (.., message)."""
    try:
        for cloud, mask, frame in input_frames(
            path, topic=args.topic, use_dataset_mask=args.mask == "dataset"
        ):
            yield cloud, mask, frame, None
    except (ValueError, TypeError, OSError) as exc:
        msg = str(exc)
        yield None, None, None, (msg if path in msg else f"{path}: {msg}")


def run(args) -> int:
    detector = detector_from_args(args)
    bag_out = None
    if args.bag:
        bag_out = DetectionBag(args.bag, storage=args.bag_storage, frame_id=args.frame_id)
    # Pay numba's start-up (cache loads; a compile on the very first run after installing)
    # before the first file, so its timings are its own.
    detector.warmup()
    failures = 0
    try:
        for path in args.files:
            for cloud, mask, frame, error in _frames(path, args):
                if error is not None:
                    print(f"clothgrasp detect: error: {error}", file=sys.stderr)
                    failures += 1
                    break
                try:
                    det = detector.detect(cloud, garment_mask=mask)
                except (ValueError, TypeError) as exc:
                    where = (
                        path if frame is None else f"{path}: {frame.topic} message {frame.index}"
                    )
                    print(f"clothgrasp detect: error: {where}: {exc}", file=sys.stderr)
                    failures += 1
                    continue
                result = det.to_json_dict()
                name = path if frame is None else f"{path}#{frame.index}"
                if args.json:
                    where = (
                        {}
                        if frame is None
                        else {
                            "topic": frame.topic,
                            "index": frame.index,
                            "stamp": {"sec": frame.stamp[0], "nanosec": frame.stamp[1]},
                        }
                    )
                    print(json.dumps({"file": path, **where, **result}), flush=True)
                else:
                    print(_human(name, result), flush=True)
                if bag_out is not None:
                    bag_out.add(cloud, det, frame)
                if args.figure:
                    many = len(args.files) > 1 or frame is not None
                    detection_figure(
                        cloud,
                        det,
                        _figure_path(
                            args.figure, path, many, None if frame is None else frame.index
                        ),
                        title=os.path.basename(name),
                    )
    finally:
        if bag_out is not None:
            bag_out.close()
            print(f"wrote {args.bag} ({bag_out.summary()})", file=sys.stderr)
    return 2 if failures else 0
