"""Arguments and helpers shared by the ``clothgrasp`` verbs."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from typing import Any, Dict, Optional

import cv2
import yaml

from ..io.bag import is_bag, read_bag_clouds
from ..io.params import read_params_file
from ..io.pcd import read_pcd
from ..nodes.names import CLOUD_TOPIC
from ..perception.config import GraspDetectorConfig, config_from_dict
from ..perception.pipeline import GraspDetector


def add_config_arguments(p, model: bool = True):
    """``--config PARAMS.yaml`` and ``--model MODEL.npz`` (and ``-p name:=value`` overrides)."""
    if model:
        p.add_argument(
            "--model",
            metavar="MODEL.npz",
            help="key-part model (default: config's model_path, else the bundled model)",
        )
    p.add_argument(
        "--config",
        metavar="PARAMS.yaml",
        help="ROS 2 parameter file with detector parameters (e.g. config/clothgrasp.yaml)",
    )
    p.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="override one detector parameter, as with --ros-args -p (repeatable)",
    )


def _parse_overrides(items):
    """``{name: value}`` of ``-p NAME:=VALUE`` items, each value read as YAML (as ROS 2
    reads ``--ros-args -p``); an empty value is the empty string (``-p model_path:=``:
    the bundled model), not YAML's null."""
    out = {}
    for item in items:
        if ":=" not in item:
            raise ValueError(f"-p {item!r}: expected NAME:=VALUE")
        name, value = item.split(":=", 1)
        out[name.strip()] = yaml.safe_load(value) if value.strip() else ""
    return out


def detector_config_from_file(
    path, node: str = "clothgrasp_detector", extra: Optional[dict] = None
) -> GraspDetectorConfig:
    """A :class:`GraspDetectorConfig` from the ``/**`` and ``node`` sections of a parameter file.

    Keys that are not detector parameters are refused with an error naming the
    file and the key, so a typo never passes silently.
    """
    names = {f.name for f in dataclasses.fields(GraspDetectorConfig)}
    sections = read_params_file(path)
    values: Dict[str, Any] = {}
    for sec_name in ("/**", node):
        for k, v in sections.get(sec_name, {}).items():
            if sec_name == "/**" and k not in names:
                continue  # wildcard entries may belong to other nodes (use_sim_time, ...)
            values[k] = v
    values.update(extra or {})
    return config_from_dict(values, source=os.fspath(path))


def config_from_args(args):
    overrides = _parse_overrides(getattr(args, "param", []) or [])
    if getattr(args, "config", None):
        return detector_config_from_file(args.config, extra=overrides)
    return config_from_dict(overrides, source="-p")


def detector_from_args(args):
    config = config_from_args(args)
    model = getattr(args, "model", None)
    if model is not None and not os.path.isfile(model):
        raise ValueError(f"{model}: model file not found")
    detector = GraspDetector(config, model=model)
    detector.keypart_detector  # noqa: B018 - load now: a bad model is an error before the first file
    return detector


def add_input_arguments(p, nargs: str, help: str):
    """The ``files`` (PCD files and rosbag2 bags), :func:`add_config_arguments` and ``--topic`` (of bag inputs)."""
    p.add_argument("files", nargs=nargs, metavar="FILE.pcd|BAG", help=help)
    add_config_arguments(p)
    p.add_argument(
        "--topic",
        metavar="TOPIC",
        help=f"PointCloud2 topic of bag inputs (default: {CLOUD_TOPIC} when the bag "
        "has it, else the bag's only PointCloud2 topic)",
    )


def check_at_least(args, **minimums) -> None:
    """Refuse an option below its minimum: ``check_at_least(args, jobs=1)``.

    Raises
    ------
    ValueError
        ``"--jobs must be >= 1, got 0"`` for the first option (in the order given) that is too
        small.
    """
    for name, low in minimums.items():
        value = getattr(args, name)
        if value < low:
            raise ValueError(f"--{name.replace('_', '-')} must be >= {low}, got {value}")


def write_json(path: str, data, indent: int = 2) -> None:
    """Write ``data`` as JSON to ``path`` and say so on stderr."""
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=indent)
    print(f"wrote {path}", file=sys.stderr)


def input_frames(path, topic=None, use_dataset_mask=False):
    """The frames of one input: a PCD file (one frame) or a rosbag2 bag (each cloud of ``topic``).

    Yields
    ------
    (cloud, mask or None, bag : BagCloud or None)
        ``bag`` says where in the bag the frame was (index, stamp, the message).

    Raises
    ------
    ValueError
        Naming the file: unreadable PCD, no or damaged bag, no cloud topic.
    """

    if is_bag(path):
        if use_dataset_mask:
            raise ValueError(f"{path}: --mask dataset needs PCD files, not a bag")
        if not os.path.exists(path):
            raise ValueError(f"{path}: no such bag")
        for frame in read_bag_clouds(path, topic=topic):
            yield frame.cloud, None, frame
        return
    cloud, mask = load_cloud_for_detection(path, use_dataset_mask=use_dataset_mask)
    yield cloud, mask, None


def load_cloud_for_detection(path, use_dataset_mask=False):
    """Read ``path`` and, with ``use_dataset_mask``, the ``NAME_mask.png`` beside it."""

    if not os.path.exists(path):
        raise ValueError(f"{path}: no such file")
    if os.path.isdir(path):
        raise ValueError(
            f"{path}: is a directory, neither a PCD file nor a rosbag2 bag (no metadata.yaml)"
        )
    if not os.path.isfile(path):  # a FIFO or a device would block or never end
        raise ValueError(f"{path}: not a regular file")
    cloud = read_pcd(path)
    mask = None
    if use_dataset_mask:
        mpath = os.path.splitext(path)[0] + "_mask.png"
        if not os.path.isfile(mpath):
            raise ValueError(f"{mpath}: garment mask not found (needed by --mask dataset)")
        m = cv2.imread(mpath, cv2.IMREAD_GRAYSCALE)
        if m is None or m.shape != cloud.shape:
            raise ValueError(f"{mpath}: not a {cloud.shape[1]}x{cloud.shape[0]} mask image")
        mask = m > 0
    return cloud, mask
