"""rosbag2 in and out: reading clouds, errors, stamps, ``detect BAG``, ``detect --bag OUT``, replay_node."""

import json
import pathlib
import struct
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from bag_helpers import CLOUD, T0_NS, frame_of, storage_file, write_bag  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from nodes_fixtures import model_path, paper_parameters, synth_dir  # noqa: E402,F401  (fixtures)
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from ros_helpers import ctx, spin_until  # noqa: E402,F401  (ctx: fixture)
from sensor_msgs.msg import CameraInfo, Image, PointCloud2  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from clothgrasp_ros import cli  # noqa: E402
from clothgrasp_ros.io import bag as B  # noqa: E402
from clothgrasp_ros.io.pcd import read_pcd  # noqa: E402
from clothgrasp_ros.nodes.bringup import make_graph  # noqa: E402
from clothgrasp_ros.nodes.common import NodeError  # noqa: E402
from clothgrasp_ros.nodes.keypart_node import load_model  # noqa: E402
from clothgrasp_ros.nodes.replay_node import ReplayNode  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402
from msg_adapters import from_pointcloud2  # noqa: E402

pytestmark = pytest.mark.ros
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture(scope="module")
def pcds(synth_dir):
    return [str(p) for p in sorted(pathlib.Path(synth_dir).glob("*.pcd"))]


@pytest.fixture(scope="module", params=["mcap", "sqlite3"])
def bag(request, pcds, tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / f"frames_{request.param}"
    stamps = write_bag(path, pcds, storage=request.param)
    return str(path), stamps


# ---------------------------------------------------------------------- reading
def test_read_bag_clouds_equal_the_pcd_files(bag, pcds):
    path, stamps = bag
    assert B.is_bag(path) and B.is_bag(storage_file(path)) and not B.is_bag(pcds[0])
    topics = B.bag_topics(path)
    assert (
        topics[CLOUD] == (B.CLOUD_TYPE, len(pcds))
        and topics["/camera/rgb/camera_info"][0] == B.CAMERA_INFO_TYPE
    )
    for source in (path, storage_file(path)):  # the bag folder, or its storage file alone
        frames = list(B.read_bag_clouds(source))
        assert [f.index for f in frames] == list(range(len(pcds)))
        for f, pcd, stamp in zip(frames, pcds, stamps):
            c = read_pcd(pcd)
            np.testing.assert_array_equal(
                f.cloud.xyz, c.xyz
            )  # NaN where NaN, every bit of the rest
            np.testing.assert_array_equal(f.cloud.rgb, c.rgb)
            assert f.stamp == stamp and f.frame_id == "bag_frame" and f.topic == CLOUD
        assert [f.t_ns for f in frames] == [T0_NS + i * 200_000_000 for i in range(len(pcds))]


def _bag_of(tmp_path, name, topics):
    """A bag with the given {topic: (msgtype, message)} (rosbags' own writer)."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    path = tmp_path / name
    with Writer(str(path), version=9) as w:
        for topic, (msgtype, msg) in topics.items():
            w.write(
                w.add_connection(topic, msgtype, typestore=store), T0_NS, serialize_message(msg)
            )
    return str(path)


def test_bag_errors_are_one_line_naming_the_file(tmp_path, pcds, capsys):
    from std_msgs.msg import String

    no_cloud = _bag_of(
        tmp_path, "no_cloud", {"/chatter": ("std_msgs/msg/String", String(data="hi"))}
    )
    with pytest.raises(
        ValueError,
        match=r"no_cloud: no sensor_msgs/msg/PointCloud2 topic in the bag "
        r"\(topics: /chatter \(std_msgs/msg/String\)\)",
    ):
        list(B.read_bag_clouds(no_cloud))
    with pytest.raises(
        ValueError,
        match="topic '/chatter' is std_msgs/msg/String, not sensor_msgs/msg/PointCloud2",
    ):
        list(B.read_bag_clouds(no_cloud, topic="/chatter"))
    with pytest.raises(ValueError, match="no topic '/nope' in the bag"):
        list(B.read_bag_clouds(no_cloud, topic="/nope"))
    cloud = deserialize_message(serialize_message(_cloud_msg(pcds[0])), PointCloud2)
    two = _bag_of(
        tmp_path, "two", {"/a/points": (B.CLOUD_TYPE, cloud), "/b/points": (B.CLOUD_TYPE, cloud)}
    )
    with pytest.raises(ValueError, match=r"several PointCloud2 topics \(/a/points, /b/points\)"):
        list(B.read_bag_clouds(two))
    assert len(list(B.read_bag_clouds(two, topic="/b/points"))) == 1
    # a message of the cloud topic that is no PointCloud2 at all: its index is named
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    bad = str(tmp_path / "bad_msg2")
    with Writer(bad, version=9) as w:
        conn = w.add_connection(CLOUD, B.CLOUD_TYPE, typestore=get_typestore(Stores.ROS2_JAZZY))
        w.write(conn, T0_NS, serialize_message(cloud))
        w.write(conn, T0_NS + 1, b"\x00\x01\x00\x00garbage")
    with pytest.raises(
        ValueError, match=f"bad_msg2: {CLOUD} message 1 is not a valid PointCloud2"
    ):
        list(B.read_bag_clouds(bad))
    (tmp_path / "plain").mkdir()
    with pytest.raises(
        ValueError, match="plain: a folder without metadata.yaml is no rosbag2 bag"
    ):
        B.bag_topics(str(tmp_path / "plain"))
    with pytest.raises(ValueError, match="missing.mcap: no such bag"):
        B.bag_topics(str(tmp_path / "missing.mcap"))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_truncated_bag(tmp_path, pcds, storage, capsys):
    path = tmp_path / f"cut_{storage}"
    write_bag(path, pcds, storage=storage)
    f = storage_file(path)
    data = open(f, "rb").read()
    open(f, "wb").write(data[: len(data) // 2])
    with pytest.raises(ValueError) as exc:
        list(B.read_bag_clouds(str(path)))
    msg = str(exc.value)
    assert msg.startswith(str(path)) and "\n" not in msg
    rc = cli.main(["detect", str(path), "--json"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and str(path) in err


def test_shift_stamp_moves_only_the_stamp():
    h = Header(frame_id="f")
    h.stamp.sec, h.stamp.nanosec = 10, 900_000_000
    msg = CameraInfo(header=h, width=640, height=480)
    data = serialize_message(msg)
    out = deserialize_message(B.shift_stamp(data, 250_000_000), CameraInfo)
    assert (out.header.stamp.sec, out.header.stamp.nanosec) == (
        11,
        150_000_000,
    )  # carried into the seconds
    assert out.header.frame_id == "f" and (out.width, out.height) == (640, 480)
    assert B.shift_stamp(data, 250_000_000)[12:] == data[12:] and B.shift_stamp(data, 0) is data
    big = (
        bytes([0, 0, 0, 0]) + struct.pack(">iI", 5, 999_999_999) + b"rest"
    )  # a big-endian CDR stream
    assert struct.unpack_from(">iI", B.shift_stamp(big, 1), 4) == (6, 0)
    with pytest.raises(ValueError, match="not a CDR message"):
        B.shift_stamp(b"\x07\x07\x00\x00" + bytes(8), 1)


def _cloud_msg(pcd, sec=1):
    import msg_adapters

    h = Header(frame_id="w")
    h.stamp.sec = sec
    return msg_adapters.to_pointcloud2(read_pcd(pcd), h)


def test_bag_writer_read_by_rosbags_alone(tmp_path, pcds):
    """What BagWriter writes, rosbags' own deserializer reads (so Foxglove / ros2 bag can, without this package)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    import msg_adapters

    h = Header(frame_id="cam")
    h.stamp.sec, h.stamp.nanosec = 42, 7
    xyz = np.array([[0.1, 0.2, 0.9], [-0.1, 0.0, 1.1]], np.float32)
    normals = np.array([[0.0, 0.0, -1.0], [0.0, -0.6, -0.8]], np.float32)
    with B.BagWriter(tmp_path / "out", storage="sqlite3") as w:
        w.write("/poses", msg_adapters.make_pose_array(h, xyz, normals))
        w.write(CLOUD, _cloud_msg(pcds[0]), t_ns=5)
    with pytest.raises(ValueError, match="exists already"):
        B.BagWriter(tmp_path / "out")
    with pytest.raises(ValueError, match="bag storage 'zip' is not one of mcap, sqlite3"):
        B.BagWriter(tmp_path / "x", storage="zip")
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(tmp_path / "out") as r:
        got = {
            c.topic: (c.msgtype, t, store.deserialize_cdr(d, c.msgtype))
            for c, t, d in r.messages()
        }
    msgtype, t, poses = got["/poses"]
    assert (
        msgtype == "geometry_msgs/msg/PoseArray" and t == 42 * 10**9 + 7
    )  # receive time: the header stamp
    assert poses.header.frame_id == "cam" and (
        poses.header.stamp.sec,
        poses.header.stamp.nanosec,
    ) == (42, 7)
    np.testing.assert_array_equal(
        [[p.position.x, p.position.y, p.position.z] for p in poses.poses], xyz.astype(np.float64)
    )
    assert got[CLOUD][0] == B.CLOUD_TYPE and got[CLOUD][1] == 5
    assert (got[CLOUD][2].height, got[CLOUD][2].width) == read_pcd(pcds[0]).shape


# ---------------------------------------------------------------------- clothgrasp detect
def _json_lines(out):
    return [json.loads(line) for line in out.splitlines()]


def _same_detection(a, b):
    keys = ("label", "contour_uv", "grasp_points", "roughness")
    return {k: a[k] for k in keys} == {k: b[k] for k in keys}


def test_detect_bag_equals_detect_pcds_and_writes_a_bag(bag, pcds, model_path, tmp_path, capsys):
    path, stamps = bag
    assert (
        cli.main(
            ["detect", *pcds, "--json", "--model", model_path, "-p", "keypart_detector:=paper"]
        )
        == 0
    )
    from_pcds = _json_lines(capsys.readouterr().out)
    out_bag = str(tmp_path / "run")
    assert (
        cli.main(
            [
                "detect",
                path,
                "--json",
                "--model",
                model_path,
                "-p",
                "keypart_detector:=paper",
                "--bag",
                out_bag,
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    from_bag = _json_lines(captured.out)
    assert f"wrote {out_bag} ({len(pcds)} frame(s) on 6 topics)" in captured.err
    assert len(from_bag) == len(pcds)
    for i, (a, b) in enumerate(zip(from_pcds, from_bag)):
        assert _same_detection(a, b), i
        assert b["file"] == path and b["index"] == i and b["topic"] == CLOUD
        assert (b["stamp"]["sec"], b["stamp"]["nanosec"]) == stamps[i]
    assert any(
        d["label"] for d in from_bag
    )  # the fixture model finds key parts: the comparison means something
    # the written bag: the graph's topics, the input's stamps, the detections' poses
    topics = B.bag_topics(out_bag)
    assert set(topics) == {
        CLOUD,
        "/camera/rgb/image_raw",
        "/clothgrasp/keypart/mask",
        "/clothgrasp/keypart/contour",
        "/clothgrasp/grasp_points",
        "/clothgrasp/markers",
    }
    assert all(n == len(pcds) for _, n in topics.values())
    msgs = list(B.read_bag_messages(out_bag, ["/clothgrasp/grasp_points"]))
    for (_, msgtype, t_ns, data), d, stamp, orig_t in zip(
        msgs, from_bag, stamps, [T0_NS + i * 200_000_000 for i in range(len(pcds))]
    ):
        poses = deserialize_message(data, PoseArray)
        assert (
            msgtype == "geometry_msgs/msg/PoseArray" and t_ns == orig_t
        )  # the recorded receive time
        assert (
            poses.header.stamp.sec,
            poses.header.stamp.nanosec,
        ) == stamp and poses.header.frame_id == "bag_frame"
        np.testing.assert_allclose(
            [[p.position.x, p.position.y, p.position.z] for p in poses.poses],
            np.array([g["xyz"] for g in d["grasp_points"]]).reshape(-1, 3),
            atol=6e-6,
        )
    # the bag written from a bag replays the same detections again
    assert (
        cli.main(
            ["detect", out_bag, "--json", "--model", model_path, "-p", "keypart_detector:=paper"]
        )
        == 0
    )
    again = _json_lines(capsys.readouterr().out)
    assert all(_same_detection(a, b) for a, b in zip(from_bag, again))
    # never overwritten
    assert cli.main(["detect", pcds[0], "--bag", out_bag]) == 2
    assert "exists already" in capsys.readouterr().err


def test_detect_pcd_bag_out_stamps_increase(pcds, tmp_path, capsys):
    out_bag = str(tmp_path / "pcd_run")
    assert (
        cli.main(
            [
                "detect",
                *pcds[:2],
                "--json",
                "--bag",
                out_bag,
                "--bag-storage",
                "sqlite3",
                "--frame-id",
                "my_cam",
            ]
        )
        == 0
    )
    capsys.readouterr()
    frames = list(B.read_bag_clouds(out_bag))
    assert [f.frame_id for f in frames] == ["my_cam", "my_cam"] and frames[0].t_ns < frames[1].t_ns
    np.testing.assert_array_equal(frames[1].cloud.xyz, read_pcd(pcds[1]).xyz)


def test_bench_takes_a_bag(bag, tmp_path, capsys):
    path, _ = bag
    out = tmp_path / "bench.json"
    assert (
        cli.main(
            [
                "bench",
                path,
                "--frames",
                "2",
                "--warmup",
                "0",
                "--startup-runs",
                "0",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    report = json.loads(out.read_text())
    assert report["files"] == [f"{path}#{i}" for i in range(4)] and report["frames"] == 2


# ---------------------------------------------------------------------- replay_node
class _Probe:
    def __init__(self, context, frame_id="bag_frame"):
        self.node = rclpy.create_node("bag_probe", context=context)
        self.got = {"cloud": [], "rgb": [], "info": []}
        for key, topic, cls in (
            ("cloud", CLOUD, PointCloud2),
            ("rgb", "/camera/rgb/image_raw", Image),
            ("info", "/camera/rgb/camera_info", CameraInfo),
        ):
            self.node.create_subscription(
                cls,
                topic,
                (
                    lambda k: (
                        lambda m: (
                            self.got[k].append((time.monotonic(), m))
                            if m.header.frame_id == frame_id
                            else None
                        )
                    )
                )(key),
                RELIABLE,
            )


def _stamp(m):
    return (m.header.stamp.sec, m.header.stamp.nanosec)


def test_replay_node_plays_a_bag_at_scaled_timing_and_loops(ctx, bag, pcds):
    path, stamps = bag
    replay = ReplayNode(
        context=ctx,
        parameter_overrides=[Parameter("path", value=path), Parameter("bag_rate", value=2.0)],
    )
    probe = _Probe(ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(replay)
    ex.add_node(probe.node)
    try:
        n = len(pcds)
        assert spin_until(ex, lambda: len(probe.got["cloud"]) >= 2 * n, timeout=30)
        clouds = [m for _, m in probe.got["cloud"]]
        assert [_stamp(m) for m in clouds[:n]] == stamps  # the recorded headers
        np.testing.assert_array_equal(
            next(B.read_bag_clouds(path)).cloud.xyz, from_pointcloud2(clouds[0]).xyz
        )
        # second pass: every stamp moved on by the bag's length plus one frame period
        # (0.6 s + 0.2 s)
        shifted = [sec * 10**9 + nsec + 800_000_000 for sec, nsec in stamps]
        assert [
            m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in clouds[n : 2 * n]
        ] == shifted
        # at twice the recorded speed: frames 0.2 s apart arrive about 0.1 s apart
        times = [t for t, _ in probe.got["cloud"][:n]]
        gaps = np.diff(times)
        assert 0.05 < float(np.median(gaps)) < 0.2, gaps
        assert spin_until(
            ex, lambda: len(probe.got["rgb"]) >= n and len(probe.got["info"]) >= n, timeout=10
        )
        assert [_stamp(m) for _, m in probe.got["info"][:n]] == stamps
        assert replay.bag.passes >= 1 and replay.frames_published >= 2 * n
    finally:
        ex.shutdown()
        probe.node.destroy_node()
        replay.destroy_node()


def test_replay_node_bag_errors(ctx, tmp_path, pcds):
    from std_msgs.msg import String

    no_cloud = _bag_of(
        tmp_path, "no_cloud", {"/chatter": ("std_msgs/msg/String", String(data="x"))}
    )
    with pytest.raises(NodeError, match="no_cloud: no sensor_msgs/msg/PointCloud2 topic"):
        ReplayNode(context=ctx, parameter_overrides=[Parameter("path", value=no_cloud)])
    path = tmp_path / "once"
    write_bag(path, pcds[:2], images=False)
    with pytest.raises(NodeError, match="no topic '/x' in the bag"):
        ReplayNode(
            context=ctx,
            parameter_overrides=[
                Parameter("path", value=str(path)),
                Parameter("bag_cloud_topic", value="/x"),
            ],
        )
    replay = ReplayNode(
        context=ctx,
        parameter_overrides=[
            Parameter("path", value=str(path)),
            Parameter("loop", value=False),
            Parameter("bag_rate", value=10.0),
        ],
    )
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(replay)
    try:
        assert spin_until(ex, lambda: replay.finished, timeout=10)
        assert replay.frames_published == 2 and replay.bag.passes == 0
    finally:
        ex.shutdown()
        replay.destroy_node()


def test_bag_through_the_graph_gives_the_poses_of_detect(ctx, bag, pcds, model_path):
    """A bag played by replay_node through keypart, wrinkle and grasp nodes: detect's poses, frame by frame.

    The bag loops (a frame published before discovery matched the subscriptions is
    seen in a later pass, with its stamp moved on by whole passes).
    """
    path, stamps = bag
    nodes = make_graph(
        ctx,
        with_replay=True,
        overrides={
            "replay_node": [Parameter("path", value=path), Parameter("bag_rate", value=0.5)],
            "keypart_node": paper_parameters(model_path),
        },
        diagnostics_period_s=0.0,
    )
    got = {}

    def keep(m):
        i = frame_of(_stamp(m), stamps) if m.header.frame_id == "bag_frame" else None
        if i is not None:
            got.setdefault(i, m)

    probe = rclpy.create_node("poses_probe", context=ctx)
    probe.create_subscription(PoseArray, "/clothgrasp/grasp_points", keep, RELIABLE)
    ex = SingleThreadedExecutor(context=ctx)
    for n in nodes + [probe]:
        ex.add_node(n)
    try:
        assert spin_until(ex, lambda: len(got) == len(pcds), timeout=90), sorted(got)
        keypart = nodes[1]
        detector = GraspDetector(keypart.config, model=load_model(model_path, keypart.config))
        found = 0
        for i, pcd in enumerate(pcds):
            det = detector.detect(read_pcd(pcd))
            pos = np.array(
                [[p.position.x, p.position.y, p.position.z] for p in got[i].poses]
            ).reshape(-1, 3)
            np.testing.assert_array_equal(pos, det.grasp.xyz.astype(np.float64).reshape(-1, 3))
            found += len(pos) == 2
        assert found >= 2
    finally:
        ex.shutdown()
        probe.destroy_node()
        for n in nodes:
            n.destroy_node()
