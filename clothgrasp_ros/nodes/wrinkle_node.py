"""wrinkle_node: wrinkle candidates and roughness of the garment in each cloud.

Subscribes ``cloud_topic`` (organized sensor_msgs/PointCloud2 with x y z,
depth 1, reliability matching the publisher's) and runs :meth:`GraspDetector.prepare` +
:meth:`GraspDetector.analyse_wrinkles` (segmentation, normals, multiscale
Frangi vesselness on the depth image, its local maxima, the roughness
index).  Publishes (RELIABLE):

* ``clothgrasp/wrinkles/candidates`` sensor_msgs/PointCloud2, unorganized
  (height 1), fields ``u v x y z nx ny nz score`` all FLOAT32: the pixel
  (u = column, v = row), the point (metres, camera frame), the unit surface
  normal toward the camera and the vesselness at the candidate, in the
  detector's order; width 0 when there is none.  Header of the cloud.
* ``clothgrasp/wrinkles/vesselness`` sensor_msgs/Image 32FC1 of the cloud's
  size (0 off the garment).  Header of the cloud.
* ``clothgrasp/roughness`` std_msgs/Float32: the garment's roughness index,
  the entropy (nats) or the mean of the vesselness over the garment,
  chosen by ``roughness_variant`` (Float32 has no header).

A cloud the method cannot use (unorganized, smaller than 32 pixels a side,
no valid point) gives no candidates, an all-zero vesselness and roughness 0.

Run::

    wrinkle_node --ros-args --params-file config/clothgrasp.yaml -p roughness_variant:=mean
"""

from __future__ import annotations

import sys

import numpy as np
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Float32

import msg_adapters

from ..perception.pipeline import GraspDetector
from ..perception.results import WrinkleResult, empty_wrinkles
from ..perception.scene.cloud_check import unusable_reason
from . import names as N
from ._base import DetectorNode
from .common import PUBLISHER_QOS
from .lifecycle import run_node
from .params import WRINKLE_PARAMS

__all__ = ["WrinkleNode", "CANDIDATE_FIELDS", "candidates_message", "main"]

#: Fields of ``clothgrasp/wrinkles/candidates``, in order (all FLOAT32).
CANDIDATE_FIELDS = ("u", "v", "x", "y", "z", "nx", "ny", "nz", "score")


def candidates_message(header, result: WrinkleResult):
    """The candidates PointCloud2 of a :class:`WrinkleResult` (see the module docstring)."""
    rc = np.asarray(result.rc).reshape(-1, 2)
    xyz = np.asarray(result.xyz, np.float32).reshape(-1, 3)
    nrm = np.asarray(result.normals, np.float32).reshape(-1, 3)
    cols = {
        "u": rc[:, 1],
        "v": rc[:, 0],
        "x": xyz[:, 0],
        "y": xyz[:, 1],
        "z": xyz[:, 2],
        "nx": nrm[:, 0],
        "ny": nrm[:, 1],
        "nz": nrm[:, 2],
        "score": np.asarray(result.scores).reshape(-1),
    }
    return msg_adapters.make_pointcloud2(
        header, {k: np.asarray(cols[k], np.float32) for k in CANDIDATE_FIELDS}
    )


class WrinkleNode(DetectorNode):
    """Wrinkle analysis on every cloud (see the module docstring).

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (``context=``, ``parameter_overrides=``...).
    """

    NODE_NAME = N.WRINKLE_NODE
    PARAMS = WRINKLE_PARAMS

    def __init__(self, subscribe: bool = True, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)

        self._detector_cls = GraspDetector
        self.detector = GraspDetector(self.config)
        self.last_result = None
        self._pub_cand = self.create_publisher(PointCloud2, N.CANDIDATES_TOPIC, PUBLISHER_QOS)
        self._pub_ves = self.create_publisher(Image, N.VESSELNESS_TOPIC, PUBLISHER_QOS)
        self._pub_rough = self.create_publisher(Float32, N.ROUGHNESS_TOPIC, PUBLISHER_QOS)
        self._sub = self.subscribe_cloud() if subscribe else None
        if self._sub is not None:
            self.get_logger().info(f"listening on {self._sub.topic_name}")

    def on_config_changed(self, changed):
        self.detector = self._detector_cls(self.config)

    def analyse(self, cloud, prep=None) -> WrinkleResult:
        """The :class:`WrinkleResult` of one cloud; an unusable cloud gives an empty one.

        ``prep``: the cloud's :class:`Prepared` when another stage already
        made it with the same segmentation and normals parameters.
        """
        if unusable_reason(cloud) is not None:
            return empty_wrinkles(cloud.shape)
        if prep is None:
            prep = self.detector.prepare(cloud)
        return self.detector.analyse_wrinkles(prep)

    def process(self, msg: PointCloud2, prep=None) -> None:
        """Decode one cloud (ValueError on a malformed message), analyse, publish.

        ``prep``: see :meth:`analyse` (``clothgrasp_bringup`` passes
        keypart_node's, so one process prepares each frame once).
        """
        if not self.frame_due(msg.header):
            return
        self.stats.received()
        cloud = prep.cloud if prep is not None else msg_adapters.from_pointcloud2(msg)
        result = self.analyse(cloud, prep)
        self.last_result = result
        self._pub_cand.publish(candidates_message(msg.header, result))
        self._pub_ves.publish(
            msg_adapters.array_to_image(result.vesselness.astype(np.float32), "32FC1", msg.header)
        )
        self._pub_rough.publish(
            Float32(data=float(result.roughness.get(self.params["roughness_variant"], 0.0)))
        )
        self.stats.published()

    def extra_diagnostics(self) -> dict:
        r = self.last_result
        return dict(super().extra_diagnostics(), last_candidates=len(r.rc) if r is not None else 0)


def main(args=None):
    """Entry point of the ``wrinkle_node`` executable."""
    sys.exit(run_node(WrinkleNode, args=args))


if __name__ == "__main__":
    main()
