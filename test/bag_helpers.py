"""Bags for the tests, written with rosbags' own Writer (not the project's BagWriter)."""

import os

from clothgrasp_ros.io.pcd import read_pcd

T0_NS = 1_700_000_000 * 1_000_000_000  # receive time of the first message
CLOUD = "/camera/depth_registered/points"


def write_bag(
    path,
    pcds,
    storage="mcap",
    period_ns=200_000_000,
    frame_id="bag_frame",
    cloud_topic=CLOUD,
    images=True,
):
    """A rosbag2 bag of the PCD files: cloud (+ rgb, depth, camera_info) per frame, ``period_ns`` apart.

    Header stamps are ``T0_NS + i * period_ns`` shifted by 1 ms from the
    receive times, so a test can tell the two apart.  Returns the stamps
    (sec, nanosec) of the frames.
    """
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from std_msgs.msg import Header

    import msg_adapters

    store = get_typestore(Stores.ROS2_JAZZY)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    stamps = []
    with Writer(os.fspath(path), version=9, storage_plugin=plugin) as w:
        conns = {}

        def put(topic, msgtype, msg, t):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], t, serialize_message(msg))

        for i, pcd in enumerate(pcds):
            cloud = read_pcd(pcd)
            t = T0_NS + i * period_ns
            stamp_ns = t - 1_000_000
            h = Header(frame_id=frame_id)
            h.stamp.sec, h.stamp.nanosec = stamp_ns // 10**9, stamp_ns % 10**9
            stamps.append((h.stamp.sec, h.stamp.nanosec))
            put(
                cloud_topic,
                "sensor_msgs/msg/PointCloud2",
                msg_adapters.to_pointcloud2(cloud, h),
                t,
            )
            if images:
                put(
                    "/camera/rgb/image_raw",
                    "sensor_msgs/msg/Image",
                    msg_adapters.array_to_image(cloud.rgb, "rgb8", h),
                    t + 1000,
                )
                put(
                    "/camera/depth_registered/image_raw",
                    "sensor_msgs/msg/Image",
                    msg_adapters.array_to_image(cloud.depth, "32FC1", h),
                    t + 2000,
                )
                put(
                    "/camera/rgb/camera_info",
                    "sensor_msgs/msg/CameraInfo",
                    msg_adapters.make_camera_info(h, cloud.camera()),
                    t + 3000,
                )
    return stamps


def storage_file(bag):
    """The one storage file of a bag folder."""
    (f,) = [n for n in os.listdir(bag) if n.endswith((".mcap", ".db3"))]
    return os.path.join(bag, f)


def frame_of(stamp, stamps, period_ns=200_000_000):
    """Index of the bag frame a (sec, nanosec) stamp is, in any pass of a looped replay (None: none).

    replay_node moves each pass's stamps on by the bag's length plus one period,
    i.e. ``len(stamps) * period_ns``.
    """
    ns = [s * 10**9 + n for s, n in stamps]
    t = stamp[0] * 10**9 + stamp[1]
    passes, rest = divmod(t - ns[0], len(ns) * period_ns)
    i, off = divmod(rest, period_ns)
    return int(i) if passes >= 0 and off == 0 else None
