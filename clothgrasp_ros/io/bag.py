"""rosbag2 files in and out (mcap and sqlite3 storage), with ``rosbags``.

``rosbags`` (pure Python, no ROS installation) reads and writes the
container; the messages are CDR bytes, (de)serialized with
``rclpy.serialization`` into the ``sensor_msgs`` classes that
:mod:`msg_adapters` converts, so they need the ``ros`` extra.

A bag is a rosbag2 directory (``metadata.yaml`` and its storage files) or
one ``.mcap`` / ``.db3`` storage file.  Every error is a ``ValueError``
whose message starts with the bag's path and says what is wrong in one line:
no cloud topic, a topic of another message type, a truncated or corrupt file.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from typing import Dict, Iterator, Optional, Sequence, Tuple

#: The camera driver's cloud topic, the default one to read (``nodes/names.py``'s ``CLOUD_TOPIC``;
#: ``test/test_structure.py`` checks that they are the same).
DEFAULT_CLOUD_TOPIC = "/camera/depth_registered/points"

__all__ = [
    "CLOUD_TYPE",
    "IMAGE_TYPE",
    "CAMERA_INFO_TYPE",
    "DEFAULT_CLOUD_TOPIC",
    "STORAGES",
    "is_bag",
    "bag_topics",
    "pick_cloud_topic",
    "read_bag_messages",
    "BagCloud",
    "read_bag_clouds",
    "shift_stamp",
    "BagWriter",
    "ros_type_name",
]

CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
IMAGE_TYPE = "sensor_msgs/msg/Image"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
#: Storage plugins of :class:`BagWriter`.
STORAGES = ("mcap", "sqlite3")
_STORAGE_SUFFIXES = (".mcap", ".db3")


def is_bag(path) -> bool:
    """Whether ``path`` looks like a rosbag2 bag: a folder with ``metadata.yaml``, or a ``.mcap`` / ``.db3`` file."""
    path = os.fspath(path)
    if os.path.isdir(path):
        return os.path.isfile(os.path.join(path, "metadata.yaml"))
    return path.lower().endswith(_STORAGE_SUFFIXES)


def _fail(path, what, exc=None) -> ValueError:
    detail = (
        f" ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
        if exc is not None
        else ""
    )
    return ValueError(f"{os.fspath(path)}: {what}{detail}")


def _reader(path):
    """An open ``rosbags.rosbag2.Reader`` of ``path`` (ValueError naming the file otherwise)."""
    # rosbags: only bags need it, reading PCD files does not
    from rosbags.rosbag2 import Reader

    path = os.fspath(path)
    if not os.path.exists(path):
        raise ValueError(f"{path}: no such bag")
    if os.path.isdir(path) and not os.path.isfile(os.path.join(path, "metadata.yaml")):
        raise ValueError(f"{path}: a folder without metadata.yaml is no rosbag2 bag")
    try:
        reader = Reader(path)
        reader.open()
    except (
        Exception
    ) as exc:  # rosbags raises ReaderError, sqlite3 and struct errors on damaged files
        raise _fail(path, "cannot open the bag (truncated or not a rosbag2 bag?)", exc) from None
    return reader


def bag_topics(path) -> Dict[str, Tuple[str, int]]:
    """topic -> (message type, message count) of a bag."""
    reader = _reader(path)
    try:
        return {c.topic: (c.msgtype, int(c.msgcount)) for c in reader.connections}
    finally:
        reader.close()


def pick_cloud_topic(
    path,
    topics: Dict[str, Tuple[str, int]],
    wanted: Optional[str] = None,
    default: str = DEFAULT_CLOUD_TOPIC,
) -> str:
    """The PointCloud2 topic to read from a bag.

    Parameters
    ----------
    path : str
        For the error message.
    topics : dict
        :func:`bag_topics`.
    wanted : str, optional
        The topic asked for; it must be in the bag and a PointCloud2.
    default : str
        Taken when it is a PointCloud2 topic of the bag; else the bag's only
        PointCloud2 topic.

    Raises
    ------
    ValueError
        No PointCloud2 topic, the wanted topic missing or of another type,
        or several PointCloud2 topics and none of them ``default``.
    """
    clouds = sorted(t for t, (ty, _) in topics.items() if ty == CLOUD_TYPE)
    if wanted:
        if wanted not in topics:
            raise ValueError(
                f"{os.fspath(path)}: no topic {wanted!r} in the bag (topics: "
                f"{', '.join(sorted(topics)) or 'none'})"
            )
        if topics[wanted][0] != CLOUD_TYPE:
            raise ValueError(
                f"{os.fspath(path)}: topic {wanted!r} is {topics[wanted][0]}, not {CLOUD_TYPE}"
            )
        return wanted
    if not clouds:
        listed = ", ".join(f"{t} ({ty})" for t, (ty, _) in sorted(topics.items())) or "none"
        raise ValueError(f"{os.fspath(path)}: no {CLOUD_TYPE} topic in the bag (topics: {listed})")
    if default in clouds:
        return default
    if len(clouds) == 1:
        return clouds[0]
    raise ValueError(
        f"{os.fspath(path)}: several PointCloud2 topics ({', '.join(clouds)}): choose one"
    )


def read_bag_messages(path, topics: Sequence[str]) -> Iterator[Tuple[str, str, int, bytes]]:
    """(topic, message type, receive time in ns, CDR bytes) of ``topics``, in receive-time order.

    Raises
    ------
    ValueError
        The bag cannot be opened or is damaged part way (the messages before
        the damage have been yielded).
    """
    reader = _reader(path)
    try:
        conns = [c for c in reader.connections if c.topic in set(topics)]
        if not conns:
            return
        try:
            for conn, t_ns, data in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, int(t_ns), bytes(data)
        except Exception as exc:  # a truncated chunk, a corrupt page: name the file
            raise _fail(path, "damaged bag, reading stopped", exc) from None
    finally:
        reader.close()


@dataclass
class BagCloud:
    """One PointCloud2 of a bag: where it was, its header and the cloud."""

    index: int  # 0-based among the topic's messages
    topic: str
    t_ns: int  # receive (log) time
    stamp: Tuple[int, int]  # header stamp (sec, nanosec)
    frame_id: str
    cloud: object  # OrganizedCloud
    msg: object  # the sensor_msgs/PointCloud2


def _deserialize(data: bytes, msg_class):
    try:
        # ROS's message packages (the ros extra): a bag needs them, reading PCD files does not
        from rclpy.serialization import deserialize_message
    except ImportError:  # pragma: no cover - the ros extra is part of the documented install
        raise ValueError(
            "reading bags needs the ROS 2 message packages: pip install -e '.[ros]'"
        ) from None
    return deserialize_message(data, msg_class)


def read_bag_clouds(path, topic: Optional[str] = None) -> Iterator[BagCloud]:
    """The clouds of a bag's PointCloud2 topic (see :func:`pick_cloud_topic`), in receive order.

    Raises
    ------
    ValueError
        See :func:`pick_cloud_topic` and :func:`read_bag_messages`; a message
        that is not a valid PointCloud2 names its index.
    """
    # ROS's message packages (the ros extra): a bag needs them, reading PCD files does not.
    from sensor_msgs.msg import PointCloud2

    import msg_adapters

    chosen = pick_cloud_topic(path, bag_topics(path), wanted=topic)
    for i, (_, _, t_ns, data) in enumerate(read_bag_messages(path, [chosen])):
        try:
            msg = _deserialize(data, PointCloud2)
            cloud = msg_adapters.from_pointcloud2(msg)
        except ValueError as exc:
            raise ValueError(f"{os.fspath(path)}: {chosen} message {i}: {exc}") from None
        except Exception as exc:  # rclpy's deserializer on garbage bytes
            raise _fail(path, f"{chosen} message {i} is not a valid PointCloud2", exc) from None
        yield BagCloud(
            i,
            chosen,
            t_ns,
            (int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)),
            msg.header.frame_id,
            cloud,
            msg,
        )


def shift_stamp(data: bytes, offset_ns: int) -> bytes:
    """CDR bytes of a message that starts with a ``std_msgs/Header``, its stamp moved by ``offset_ns``.

    The CDR stream begins with a 4-byte encapsulation header (byte 1: 0 big,
    1 little endian) and then the Header's ``stamp.sec`` (int32) and
    ``stamp.nanosec`` (uint32); nothing else changes, so a replay can
    re-stamp recorded messages without decoding them.
    """
    if offset_ns == 0:
        return data
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError("not a CDR message with a header")
    order = "<" if data[1] == 1 else ">"
    sec, nsec = struct.unpack_from(order + "iI", data, 4)
    total = sec * 1_000_000_000 + nsec + int(offset_ns)
    out = bytearray(data)
    struct.pack_into(order + "iI", out, 4, total // 1_000_000_000, total % 1_000_000_000)
    return bytes(out)


def ros_type_name(msg) -> str:
    """``pkg/msg/Name`` of an rclpy message object.

    ``sensor_msgs.msg.PointCloud2`` -> ``sensor_msgs/msg/PointCloud2``.
    """
    cls = type(msg)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


class BagWriter:
    """Writes rclpy messages to a new rosbag2 bag.

    Parameters
    ----------
    path : str
        The bag folder to make; it must not exist.
    storage : {"mcap", "sqlite3"}

    Use as a context manager; :meth:`write` adds topics as they come.  The
    message definitions come from rosbags' ROS 2 Jazzy type store, so
    Foxglove and ``ros2 bag`` can read the bag without this package.
    """

    def __init__(self, path, storage: str = "mcap"):
        # rosbags: only bags need it, reading PCD files does not
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        if storage not in STORAGES:
            raise ValueError(f"bag storage {storage!r} is not one of {', '.join(STORAGES)}")
        self.path = os.fspath(path)
        if os.path.exists(self.path):
            raise ValueError(f"{self.path}: exists already; a bag is never overwritten")
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._connections = {}
        self.counts: Dict[str, int] = {}

    def open(self) -> "BagWriter":
        """Make the bag folder (a ValueError naming it when that fails); returns self."""
        try:
            self._writer.open()
        except Exception as exc:
            raise _fail(self.path, "cannot make the bag", exc) from None
        return self

    def close(self) -> None:
        """Write the metadata and close the storage file."""
        self._writer.close()

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()
        return False

    def write(self, topic: str, msg, t_ns: Optional[int] = None) -> None:
        """Add ``msg`` on ``topic`` at receive time ``t_ns`` (default: its header stamp)."""
        # ROS's message packages (the ros extra): a bag needs them, reading PCD files does not.
        from rclpy.serialization import serialize_message

        from msg_adapters import stamp_ns

        msgtype = ros_type_name(msg)
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self._typestore
            )
        elif conn.msgtype != msgtype:
            raise ValueError(f"{self.path}: topic {topic} holds {conn.msgtype}, not {msgtype}")
        if t_ns is None:
            t_ns = stamp_ns(msg.header)
        self._writer.write(conn, int(t_ns), serialize_message(msg))
        self.counts[topic] = self.counts.get(topic, 0) + 1
