"""``clothgrasp detect --bag OUT``: a detection run as a rosbag2 bag, with the node graph's messages."""

from __future__ import annotations

import time

import numpy as np

from ..io.bag import BagWriter
from ..nodes import names as N

__all__ = ["DetectionBag"]


def _absolute(topic: str) -> str:
    """A graph topic as it is recorded: resolved in the root namespace."""
    return topic if topic.startswith("/") else "/" + topic


class DetectionBag:
    """Writes, per frame, what the node graph would publish for it.

    Topics (those of the graph, so a Foxglove or RViz layout made for the
    live graph shows the bag too): the input cloud on the camera's cloud topic
    (a bag input's own message, unchanged) and its colour image, and the outputs of
    keypart_node (mask, contour) and grasp_node (PoseArray, markers), built by
    the same functions the nodes use, with the frame's header.

    Parameters
    ----------
    path : str
        New bag folder (never overwritten).
    storage : {"mcap", "sqlite3"}
    frame_id : str
        Header frame_id of PCD inputs (a bag input keeps its recorded header).
    """

    def __init__(self, path, storage: str = "mcap", frame_id: str = "camera_rgb_optical_frame"):
        self.frame_id = frame_id
        self._bag = BagWriter(path, storage=storage).open()
        self._last_ns = 0

    def _header(self, frame):
        # ROS's message packages (the ros extra): only --bag needs them
        from std_msgs.msg import Header

        if frame is not None:
            return Header(stamp=frame.msg.header.stamp, frame_id=frame.msg.header.frame_id)
        # strictly increasing even within one clock tick
        t = max(time.time_ns(), self._last_ns + 1)
        self._last_ns = t
        h = Header(frame_id=self.frame_id)
        h.stamp.sec, h.stamp.nanosec = t // 1_000_000_000, t % 1_000_000_000
        return h

    def add(self, cloud, det, frame=None) -> None:
        """Write one frame: ``cloud`` (OrganizedCloud), its :class:`Detection`, its bag origin or None."""
        # ROS's message packages (the ros extra): only --bag needs them, detect on PCD files not.
        import msg_adapters

        from ..nodes.grasp_node import grasp_markers
        from ..nodes.keypart_node import contour_points_3d

        header = self._header(frame)
        t_ns = frame.t_ns if frame is not None else msg_adapters.stamp_ns(header)
        contour = (
            contour_points_3d(det.keypart.contour_rc, cloud.xyz) if det.label else np.zeros((0, 3))
        )
        messages = [
            (
                N.CLOUD_TOPIC,
                frame.msg if frame is not None else msg_adapters.to_pointcloud2(cloud, header),
            ),
            (
                N.RGB_TOPIC,
                msg_adapters.array_to_image(cloud.rgb, "rgb8", header)
                if cloud.rgb is not None
                else None,
            ),
            (N.CONTOUR_TOPIC, msg_adapters.make_polygon_stamped(header, contour)),
            (N.MASK_TOPIC, msg_adapters.array_to_image(det.keypart.label_mask, "mono8", header)),
            (
                N.POSES_TOPIC,
                msg_adapters.make_pose_array(header, det.grasp.xyz, det.grasp.normals),
            ),
            (N.MARKERS_TOPIC, grasp_markers(header, det.label, det.grasp, contour)),
        ]
        for topic, msg in messages:
            if msg is not None:
                self._bag.write(_absolute(topic), msg, t_ns)

    def summary(self) -> str:
        counts = self._bag.counts
        return f"{counts.get(N.CLOUD_TOPIC, 0)} frame(s) on {len(counts)} topics"

    def close(self) -> None:
        self._bag.close()
