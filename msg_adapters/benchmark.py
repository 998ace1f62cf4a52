"""Timing of the PointCloud2 adapters (a benchmark, not a test).

``python tools/bench_adapters.py`` or ``from msg_adapters.benchmark import
bench_pointcloud2``; the lead's ``clothgrasp bench`` can call the function.
"""

from __future__ import annotations

import time

import numpy as np
from std_msgs.msg import Header

from clothgrasp_ros.types import OrganizedCloud

from .pointcloud2 import from_pointcloud2, to_pointcloud2


def synthetic_cloud(height=480, width=640, seed=0) -> OrganizedCloud:
    """A Kinect-like (height, width) cloud with 10 % NaN points and random colours."""
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-1, 1, (height, width, 3)).astype(np.float32)
    xyz[rng.random((height, width)) < 0.1] = np.nan
    rgb = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    return OrganizedCloud(xyz=xyz, rgb=rgb)


def bench_pointcloud2(cloud=None, repeat=50, warmup=3) -> dict:
    """Median and min milliseconds of ``to_pointcloud2`` and ``from_pointcloud2``.

    Parameters
    ----------
    cloud : OrganizedCloud, optional
        Default: :func:`synthetic_cloud` (640 x 480, x y z rgb).
    repeat : int
        Timed calls each way.

    Returns
    -------
    dict
        ``{"shape": (H, W), "repeat": n, "to_msg_ms": {"median": .., "min": ..},
        "from_msg_ms": {...}}``
    """
    cloud = synthetic_cloud() if cloud is None else cloud
    header = Header(frame_id="camera_rgb_optical_frame")
    for _ in range(warmup):
        back = from_pointcloud2(to_pointcloud2(cloud, header))
    assert back == cloud
    to_t, from_t = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        msg = to_pointcloud2(cloud, header)
        t1 = time.perf_counter()
        from_pointcloud2(msg)
        t2 = time.perf_counter()
        to_t.append((t1 - t0) * 1e3)
        from_t.append((t2 - t1) * 1e3)
    return {
        "shape": cloud.shape,
        "repeat": repeat,
        "to_msg_ms": {"median": float(np.median(to_t)), "min": float(np.min(to_t))},
        "from_msg_ms": {"median": float(np.median(from_t)), "min": float(np.min(from_t))},
    }
