"""replay_node: a simulated RGB-D camera that publishes PCD files or plays rosbag2 bags.

From PCD files it publishes, per frame and with one shared stamp:

* ``cloud_topic`` sensor_msgs/PointCloud2, organized, fields x y z rgb;
* when ``publish_images``: ``rgb_topic`` Image rgb8, ``depth_topic`` Image
  32FC1 (metres, NaN = no depth) and ``camera_info_topic`` CameraInfo
  (intrinsics fitted to the cloud, Kinect defaults fx = fy = 525,
  cx = 319.5, cy = 239.5 when the cloud does not tell).

Files are played in file-name order.  Each file is decoded the first time it
is played and its messages are cached (``cache_frames``), so replaying at
15 Hz only re-stamps and publishes.  A bad file is logged with its name and
skipped; when no file can be read at all the node stops with an error (exit
status 1 from ``main``).

From a rosbag2 bag (``path`` a bag folder with ``metadata.yaml``, or one
``.mcap`` / ``.db3`` file) it plays the recorded messages as ``ros2 bag play``
does: at the recorded timing scaled by ``bag_rate``, with their recorded
headers (stamp and frame_id), the CDR bytes unchanged.  Played are the
PointCloud2 topic (``bag_cloud_topic``, or ``cloud_topic`` when the bag has
it, or the bag's only PointCloud2 topic) on ``cloud_topic``, and with
``publish_images`` the bag's topics named ``rgb_topic``, ``depth_topic`` and
``camera_info_topic`` when it has them.  Each pass of a ``loop`` moves the
stamps on by the bag's length plus one frame period, so every published
frame has a new, later stamp (grasp_node pairs by stamp).  A bag with no
PointCloud2 topic or a damaged bag stops the node with one line naming the
file (exit status 1).

Run::

    replay_node --ros-args --params-file config/clothgrasp.yaml -p path:=/data/frames
    python -m clothgrasp_ros.nodes.replay_node --ros-args -p path:='/data/*.pcd' -p rate_hz:=2.0
    replay_node --ros-args -p path:=/data/run1 -p bag_rate:=0.5      # a bag, at half speed
"""

from __future__ import annotations

import glob
import os
import sys
import time
from collections import OrderedDict

from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import Header

import msg_adapters

from ..io import bag as rosbag
from ..io.pcd import read_pcd, read_pcd_header
from . import names as N
from .common import PUBLISHER_QOS, ClothgraspNode, NodeError
from .lifecycle import run_node
from .params import REPLAY_PARAMS

__all__ = ["ReplayNode", "resolve_paths", "main"]


def resolve_paths(path: str) -> list:
    """A PCD file, a folder (its ``*.pcd``) or a glob -> sorted list of files.

    Raises
    ------
    NodeError
        When nothing matches.
    """
    if not path:
        raise NodeError("parameter 'path' is empty: give a PCD file, a folder or a glob")
    path = os.path.expanduser(path)
    if os.path.isdir(path):
        files = sorted(glob.glob(os.path.join(glob.escape(path), "*.pcd")))
        if not files:
            raise NodeError(f"{path}: folder holds no *.pcd file")
    elif os.path.isfile(path):
        files = [path]
    else:
        files = sorted(f for f in glob.glob(path) if os.path.isfile(f))
        if not files:
            raise NodeError(f"{path}: no such file, folder or matching glob")
    return files


class ReplayNode(ClothgraspNode):
    """Publishes PCD files as a camera would (see the module docstring).

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (``context=``, ``parameter_overrides=``,
        ``namespace=``...), so tests and ``clothgrasp_bringup`` can compose it.

    Raises
    ------
    NodeError
        ``path`` matches no file, or no matched file has a valid PCD header.
    """

    NODE_NAME = N.REPLAY_NODE
    PARAMS = REPLAY_PARAMS

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        p = self.params
        self.frames_published = 0
        self.last_stamp = None
        self.finished = False
        self.bag = None
        self._pub_cloud = self.create_publisher(PointCloud2, p["cloud_topic"], PUBLISHER_QOS)
        self._pub_rgb = self.create_publisher(Image, p["rgb_topic"], PUBLISHER_QOS)
        self._pub_depth = self.create_publisher(Image, p["depth_topic"], PUBLISHER_QOS)
        self._pub_info = self.create_publisher(CameraInfo, p["camera_info_topic"], PUBLISHER_QOS)
        if p["path"] and rosbag.is_bag(os.path.expanduser(p["path"])):
            self.bag = _BagPlayer(self, os.path.expanduser(p["path"]))
            self._timer = self.create_timer(0.01, self._bag_tick)
            return
        candidates = resolve_paths(p["path"])
        self.files = []
        self.skipped = []  # (file, reason) of every file that could not be used
        for f in candidates:
            try:
                read_pcd_header(f)
                self.files.append(f)
            except (ValueError, OSError) as exc:
                self._skip(f, exc)
        if not self.files:
            raise NodeError(
                f"{p['path']}: no readable PCD file among {len(candidates)} candidate(s)"
            )
        self._cache = OrderedDict()
        self._index = 0
        self._timer = self.create_timer(1.0 / p["rate_hz"], self._tick)
        self.get_logger().info(
            f"replaying {len(self.files)} file(s) from {p['path']} at {p['rate_hz']} Hz"
        )

    # ------------------------------------------------------------------ parameters
    def on_parameters_changed(self, changed):
        if self.bag is not None:
            if "bag_rate" in changed:
                self.bag.set_rate(changed["bag_rate"])
            if "loop" in changed and changed["loop"] and self.finished:
                self.finished = False
                self.bag.restart()
            return
        if "rate_hz" in changed:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / changed["rate_hz"], self._tick)
        if "loop" in changed and changed["loop"] and self.finished:
            self.finished = False
            self._index = 0

    # ------------------------------------------------------------------ frames
    def _skip(self, path, exc):
        self.skipped.append((path, str(exc)))
        self.stats.dropped(f"{os.path.basename(path)}: {exc}")
        self.get_logger().warning(f"skipping {path}: {exc}")

    def _load(self, path):
        """Messages of one file: (cloud, rgb or None, depth, info), headers to be stamped."""
        if path in self._cache:
            self._cache.move_to_end(path)
            return self._cache[path]
        with self.stats.timed():
            cloud = read_pcd(path)
            header = Header()
            frame = (
                msg_adapters.to_pointcloud2(cloud, header),
                msg_adapters.array_to_image(cloud.rgb, "rgb8", header)
                if cloud.rgb is not None
                else None,
                msg_adapters.array_to_image(cloud.depth, "32FC1", header),
                msg_adapters.make_camera_info(header, cloud.camera()),
            )
        limit = self.params["cache_frames"]
        if limit > 0:
            self._cache[path] = frame
            while len(self._cache) > limit:
                self._cache.popitem(last=False)
        return frame

    def _next_frame(self):
        """The next decodable file's messages, skipping (and forgetting) bad ones; None at the end."""
        while self.files:
            if self._index >= len(self.files):
                if not self.params["loop"]:
                    return None
                self._index = 0
            path = self.files[self._index]
            try:
                frame = self._load(path)
            except (ValueError, OSError) as exc:
                self._skip(path, exc)
                del self.files[self._index]
                continue
            self._index += 1
            self.stats.received()
            return frame
        raise NodeError(
            f"{self.params['path']}: no readable PCD file (skipped: "
            + "; ".join(f"{os.path.basename(f)}: {r}" for f, r in self.skipped)[:500]
            + ")"
        )

    def _tick(self):
        if self.finished:
            return
        frame = self._next_frame()
        if frame is None:
            self.finished = True
            self.get_logger().info(f"replay finished after {self.frames_published} frame(s)")
            return
        self.publish_frame(frame)

    def publish_frame(self, frame):
        """Stamp the four messages with one ``now()`` and the ``frame_id`` parameter, and publish."""
        stamp = self.get_clock().now().to_msg()
        cloud, rgb, depth, info = frame
        msgs = (cloud, rgb, depth, info) if self.params["publish_images"] else (cloud,)
        for msg in msgs:
            if msg is not None:
                msg.header.stamp = stamp
                msg.header.frame_id = self.params["frame_id"]
        self._pub_cloud.publish(cloud)
        if self.params["publish_images"]:
            if rgb is not None:
                self._pub_rgb.publish(rgb)
            self._pub_depth.publish(depth)
            self._pub_info.publish(info)
        self.last_stamp = stamp
        self.frames_published += 1
        self.stats.published()

    # ------------------------------------------------------------------ bags
    def _bag_tick(self):
        """Publish every bag message that is due, then sleep until the next one."""
        if self.finished:
            return
        delay = self.bag.step(time.monotonic())
        if delay is None:
            self.finished = True
            self._timer.cancel()
            self.get_logger().info(f"bag finished after {self.frames_published} cloud(s)")
            return
        self._timer.timer_period_ns = max(int(delay * 1e9), 1_000_000)
        self._timer.reset()


class _BagPlayer:
    """The messages of one bag, due at their recorded receive times scaled by ``bag_rate``.

    Attributes
    ----------
    routes : dict
        Bag topic -> (publisher, is the cloud topic).
    """

    def __init__(self, node: ReplayNode, path: str):
        p = node.params
        self.node, self.path = node, path
        try:
            topics = rosbag.bag_topics(path)
            cloud = rosbag.pick_cloud_topic(
                path, topics, wanted=p["bag_cloud_topic"] or None, default=p["cloud_topic"]
            )
        except ValueError as exc:
            raise NodeError(str(exc)) from None
        if topics[cloud][1] == 0:
            raise NodeError(f"{path}: topic {cloud} holds no message")
        self.cloud_topic = cloud
        self.routes = {cloud: (node._pub_cloud, True)}
        if p["publish_images"]:
            for name, pub, msgtype in (
                (p["rgb_topic"], node._pub_rgb, rosbag.IMAGE_TYPE),
                (p["depth_topic"], node._pub_depth, rosbag.IMAGE_TYPE),
                (p["camera_info_topic"], node._pub_info, rosbag.CAMERA_INFO_TYPE),
            ):
                if name in topics and topics[name][0] == msgtype:
                    self.routes[name] = (pub, False)
                elif name in topics:
                    node.get_logger().warning(
                        f"{path}: topic {name} is {topics[name][0]}, not {msgtype}: not played"
                    )
        self.rate = p["bag_rate"]
        self.passes = 0
        self._offset_ns = 0  # added to every stamp: a loop's later passes get later stamps
        self.restart()
        node.get_logger().info(
            f"playing {path}: {', '.join(f'{t} ({topics[t][1]})' for t in self.routes)} "
            f"at {self.rate}x the recorded timing"
        )

    def restart(self):
        """Back to the bag's first message (a new pass, later stamps); its clock starts at the next :meth:`step`."""
        self._next_pass()
        self._t0 = None  # (shifted bag time, monotonic time) of the first message played since

    def _next_pass(self):
        """Open the bag again; after a pass with clouds, move the offset on by their span plus one period."""
        times = getattr(self, "_cloud_times", [])
        if times:
            span = times[-1] - times[0]
            period = span // (len(times) - 1) if len(times) > 1 and span > 0 else 1_000_000_000
            self._offset_ns += span + period
            self.passes += 1
        self._open()

    def _open(self):
        self._messages = rosbag.read_bag_messages(self.path, list(self.routes))
        self._pending = None
        self._cloud_times = []  # receive times of this pass's clouds

    def set_rate(self, rate: float):
        """Change the pace from now on (the bag time reached so far is kept)."""
        if self._t0 is not None:
            now = time.monotonic()
            bag_t = self._t0[0] + (now - self._t0[1]) * 1e9 * self.rate
            self._t0 = (bag_t, now)
        self.rate = rate

    def _next(self):
        try:
            return next(self._messages)
        except StopIteration:
            return None
        except ValueError as exc:  # damaged part way: what was read has been played
            self.node.get_logger().error(str(exc))
            self.node.stats.dropped(str(exc))
            return None

    def step(self, now: float):
        """Publish what is due at monotonic time ``now``; seconds until the next message, None at the end.

        A message recorded at ``t`` in pass ``k`` is due at
        ``t0_wall + (t + offset_k - t0_bag) / bag_rate``; ``offset_k`` (also
        added to its stamp) is ``k`` times the clouds' span plus one frame
        period, so a loop keeps the recorded pace across the seam.
        """
        while True:
            if self._pending is None:
                self._pending = self._next()
                if self._pending is None:
                    if not self.node.params["loop"] or not self._cloud_times:
                        return None
                    self._next_pass()
                    continue
            topic, _, t_ns, data = self._pending
            t = t_ns + self._offset_ns
            if self._t0 is None:
                self._t0 = (t, now)
            due = self._t0[1] + (t - self._t0[0]) * 1e-9 / self.rate
            if due > now + 0.0005:
                return due - now
            self._publish(topic, data)
            if self.routes[topic][1]:
                self._cloud_times.append(t_ns)
            self._pending = None

    def _publish(self, topic, data):
        pub, is_cloud = self.routes[topic]
        try:
            data = rosbag.shift_stamp(data, self._offset_ns)
        except ValueError as exc:
            self.node.stats.dropped(f"{topic}: {exc}")
            return
        pub.publish(data)
        if is_cloud:
            self.node.stats.received()
            self.node.stats.published()
            self.node.frames_published += 1


def main(args=None):
    """Entry point of the ``replay_node`` executable."""
    sys.exit(run_node(ReplayNode, args=args))


if __name__ == "__main__":
    main()
