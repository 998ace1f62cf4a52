"""The nodes' parameters: detector specs made from the detector config, and each node's ParamSpec table.

:func:`detector_specs` turns the fields of
:class:`~clothgrasp_ros.perception.config.GraspDetectorConfig` into
:class:`~clothgrasp_ros.nodes.common.ParamSpec` rows (same names, defaults,
descriptions and ranges), so ``config/clothgrasp.yaml``, the nodes and the
offline ``clothgrasp`` command share one source of truth.  Each node declares
the fields of the stages it runs (:data:`NODE_STAGES`) and its own parameters;
:data:`NODE_PARAMS` holds every node's table, for the nodes and for the
start-up checks of :mod:`.ros_args`, without importing a node class.
"""

from __future__ import annotations

import dataclasses
from typing import Dict, Iterable, List, Optional, Tuple

from ..perception.config import GraspDetectorConfig, config_from_dict
from . import names as N
from .common import ParamSpec

__all__ = [
    "NODE_STAGES",
    "detector_field_names",
    "detector_specs",
    "detector_config",
    "MAX_RATE_DESCRIPTION",
    "REPLAY_PARAMS",
    "KEYPART_PARAMS",
    "WRINKLE_PARAMS",
    "GRASP_PARAMS",
    "NODE_PARAMS",
    "known_node_specs",
]

#: Detector stages (the ``stage`` metadata of GraspDetectorConfig's fields) each node runs.
NODE_STAGES = {
    N.KEYPART_NODE: (
        "segmentation",
        "normals",
        "keypart",
        "entropy",
        "candidates",
        "contour",
        "descriptor",
        "classifier",
    ),
    N.WRINKLE_NODE: ("segmentation", "normals", "vesselness", "wrinkles", "roughness"),
    N.GRASP_NODE: ("grasp",),
}


def detector_field_names(stages: Optional[Iterable[str]] = None) -> List[str]:
    """Names of the GraspDetectorConfig fields of ``stages`` (all when None), in field order."""
    keep = None if stages is None else set(stages)
    return [
        f.name
        for f in dataclasses.fields(GraspDetectorConfig)
        if keep is None or f.metadata.get("stage") in keep
    ]


def _array_check(low, high):
    def check(values):
        if len(values) == 0:
            return "must not be empty"
        for v in values:
            if v != v or (low is not None and v < low) or (high is not None and v > high):
                return f"every value must lie in [{low}, {high}], got {v!r}"
        return None

    return check


def detector_specs(stages: Optional[Iterable[str]] = None) -> Tuple[ParamSpec, ...]:
    """ParamSpecs of the detector fields of ``stages`` (all fields when None).

    Tuples (``frangi_sigmas``) become double arrays whose every element must
    lie in the field's range; ``choices`` and ranges of scalars are copied.
    """
    specs = []
    keep = None if stages is None else set(stages)
    for f in dataclasses.fields(GraspDetectorConfig):
        meta = f.metadata
        if keep is not None and meta.get("stage") not in keep:
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        low, high = meta.get("low"), meta.get("high")
        desc = f"{meta.get('description', '')} [detector, stage {meta.get('stage')}]"
        if isinstance(default, tuple):
            specs.append(
                ParamSpec(
                    f.name,
                    [float(v) for v in default],
                    desc + f"; each in [{low}, {high}]",
                    check=_array_check(low, high),
                )
            )
            continue
        rng = None
        if (
            low is not None
            and high is not None
            and isinstance(default, (int, float))
            and not isinstance(default, bool)
        ):
            rng = (type(default)(low), type(default)(high))
        specs.append(
            ParamSpec(
                f.name,
                default,
                desc,
                range=rng,
                choices=tuple(meta["choices"]) if meta.get("choices") else None,
            )
        )
    return tuple(specs)


def detector_config(
    values: Dict, base: Optional[GraspDetectorConfig] = None
) -> GraspDetectorConfig:
    """A GraspDetectorConfig from ``base`` (default: the defaults) with the detector keys of ``values``."""
    names = set(detector_field_names())
    d = (base or GraspDetectorConfig()).to_dict()
    d.update(
        {
            k: (list(v) if isinstance(v, (list, tuple)) else v)
            for k, v in values.items()
            if k in names
        }
    )
    return config_from_dict(d, source="parameters")


# ------------------------------------------------------------------ each node's table
MAX_RATE_DESCRIPTION = (
    "Process at most this many frames per second, chosen by their stamps (the first frame of "
    "each 1/rate s slot), so keypart_node and wrinkle_node with the same value pick the same "
    "frames; 0: every frame the node can take"
)


def _rate_ok(value):
    return None if value > 0 else "must be > 0"


def _cloud_input(fields: str) -> Tuple[ParamSpec, ParamSpec]:
    """``cloud_topic`` and ``max_rate_hz`` of a node that reads the camera's cloud (``fields``: its fields)."""
    return (
        ParamSpec(
            "cloud_topic",
            N.CLOUD_TOPIC,
            f"Input organized PointCloud2 ({fields}); or remap it with -r",
            read_only=True,
        ),
        ParamSpec("max_rate_hz", 0.0, MAX_RATE_DESCRIPTION, range=(0.0, 1000.0)),
    )


REPLAY_PARAMS = (
    ParamSpec(
        "path",
        "",
        "PCD file, folder of *.pcd files or glob pattern to replay (file-name order), "
        "or a rosbag2 bag (folder with metadata.yaml, .mcap or .db3 file)",
        read_only=True,
    ),
    ParamSpec(
        "rate_hz", 5.0, "PCD frames published per second", range=(0.01, 100.0), check=_rate_ok
    ),
    ParamSpec(
        "bag_rate",
        1.0,
        "Bag playback speed: 1.0 the recorded timing, 2.0 twice as fast",
        range=(0.01, 100.0),
        check=_rate_ok,
    ),
    ParamSpec(
        "bag_cloud_topic",
        "",
        "The bag's PointCloud2 topic to play; empty: cloud_topic when the bag "
        "has it, else its only PointCloud2 topic",
        read_only=True,
    ),
    ParamSpec("loop", True, "Start again at the first file after the last one"),
    ParamSpec(
        "frame_id",
        "camera_rgb_optical_frame",
        "frame_id of every header published from PCD files (a bag keeps its recorded headers)",
        check=lambda v: None if v.strip() else "must not be empty",
    ),
    ParamSpec("cloud_topic", N.CLOUD_TOPIC, "Organized PointCloud2 (x y z rgb)", read_only=True),
    ParamSpec("rgb_topic", N.RGB_TOPIC, "RGB Image (rgb8)", read_only=True),
    ParamSpec(
        "depth_topic", N.DEPTH_TOPIC, "Depth Image (32FC1, metres, NaN invalid)", read_only=True
    ),
    ParamSpec(
        "camera_info_topic", N.CAMERA_INFO_TOPIC, "CameraInfo of the frames", read_only=True
    ),
    ParamSpec("publish_images", True, "Also publish the RGB and depth images and the CameraInfo"),
    ParamSpec(
        "cache_frames",
        64,
        "Decoded frames kept in memory (about 7 MB each at 640x480); 0 = none",
        range=(0, 100000),
    ),
)

KEYPART_PARAMS = (
    detector_specs(NODE_STAGES[N.KEYPART_NODE])
    + _cloud_input("x y z [rgb]")
    + (
        ParamSpec(
            "debug",
            False,
            f"Also publish {N.ENTROPY_TOPIC} (32FC1) and {N.OVERLAY_TOPIC} (rgb8 overlay)",
        ),
    )
)

WRINKLE_PARAMS = (
    detector_specs(NODE_STAGES[N.WRINKLE_NODE])
    + _cloud_input("x y z")
    + (
        ParamSpec(
            "roughness_variant",
            "entropy",
            f"Roughness index published on {N.ROUGHNESS_TOPIC}: entropy "
            "(of the vesselness histogram, nats) or mean (vesselness)",
            choices=("entropy", "mean"),
        ),
    )
)

GRASP_PARAMS = detector_specs(NODE_STAGES[N.GRASP_NODE]) + (
    ParamSpec(
        "cache_size",
        10,
        "Most frames waiting for their other half (mask or candidates); "
        "the oldest is dropped when full",
        range=(1, 1000),
    ),
    ParamSpec(
        "pair_timeout_s",
        2.0,
        "A frame unpaired this long after its first half arrived is dropped and counted (s)",
        range=(0.01, 600.0),
    ),
)

#: Node name -> its ParamSpec table, in :data:`~.names.NODE_NAMES` order.
NODE_PARAMS: Dict[str, Tuple[ParamSpec, ...]] = {
    N.REPLAY_NODE: REPLAY_PARAMS,
    N.KEYPART_NODE: KEYPART_PARAMS,
    N.WRINKLE_NODE: WRINKLE_PARAMS,
    N.GRASP_NODE: GRASP_PARAMS,
}


def known_node_specs() -> Dict[str, Tuple[ParamSpec, ...]]:
    """name -> ParamSpecs of every clothgrasp node (what ``/**`` and ``-p`` keys may name)."""
    return dict(NODE_PARAMS)
