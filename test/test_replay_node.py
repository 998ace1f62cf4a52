"""replay_node: in-process (private Context) and as a separate process over loopback DDS."""

import os
import pathlib
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import child_env as _env  # noqa: E402
from ros_helpers import ctx  # noqa: E402,F401  (fixture)
from ros_helpers import spin_until as _spin_until  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image, PointCloud2  # noqa: E402

import msg_adapters  # noqa: E402
from clothgrasp_ros import OrganizedCloud  # noqa: E402
from clothgrasp_ros.io.pcd import read_pcd, write_pcd  # noqa: E402
from clothgrasp_ros.nodes.common import NodeError  # noqa: E402
from clothgrasp_ros.nodes.qos import subscriber_qos  # noqa: E402
from clothgrasp_ros.nodes.replay_node import ReplayNode, resolve_paths  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = pathlib.Path(__file__).resolve().parents[1]
TOPICS = {
    "cloud": ("/camera/depth_registered/points", PointCloud2),
    "rgb": ("/camera/rgb/image_raw", Image),
    "depth": ("/camera/depth_registered/image_raw", Image),
    "info": ("/camera/rgb/camera_info", CameraInfo),
}
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
FRAME = f"test_optical_frame_{os.getpid()}"


class Probe:
    """A node subscribing to the four camera topics, recording messages by stamp."""

    def __init__(self, context, frame_id, extra_best_effort=False):
        # Only messages with our own frame_id count: a test run elsewhere on this
        # machine that happens to use the same ROS_DOMAIN_ID cannot interfere.
        self.node = rclpy.create_node("probe", context=context)
        self.got = {k: [] for k in TOPICS}
        self.best_effort = []

        def keep(store):
            return lambda m: store.append(m) if m.header.frame_id == frame_id else None

        for key, (topic, cls) in TOPICS.items():
            self.node.create_subscription(cls, topic, keep(self.got[key]), RELIABLE)
        if (
            extra_best_effort
        ):  # a best-effort subscriber (e.g. rviz set to sensor-data QoS) is served too
            self.node.create_subscription(
                PointCloud2,
                TOPICS["cloud"][0],
                keep(self.best_effort),
                subscriber_qos(ReliabilityPolicy.BEST_EFFORT),
            )

    def stamps(self, key):
        return {(m.header.stamp.sec, m.header.stamp.nanosec) for m in self.got[key]}

    def common_stamp(self):
        s = self.stamps("cloud") & self.stamps("rgb") & self.stamps("depth") & self.stamps("info")
        return min(s) if s else None


def _by_stamp(msgs, stamp):
    return next(m for m in msgs if (m.header.stamp.sec, m.header.stamp.nanosec) == stamp)


def test_replay_realdata_bit_for_bit(ctx, realdata):
    path = realdata[0]
    node = ReplayNode(
        context=ctx,
        parameter_overrides=[
            Parameter("path", value=str(path)),
            Parameter("rate_hz", value=20.0),
            Parameter("frame_id", value=FRAME),
        ],
    )
    probe = Probe(ctx, FRAME, extra_best_effort=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(probe.node)
    try:
        assert spin_until(ex, lambda: probe.common_stamp() is not None and probe.best_effort)
        stamp = probe.common_stamp()
        cloud_msg = _by_stamp(probe.got["cloud"], stamp)
        want = read_pcd(path)
        got = msg_adapters.from_pointcloud2(cloud_msg)
        assert got == want
        assert np.array_equal(
            got.xyz.view(np.uint32), want.xyz.view(np.uint32)
        )  # NaN payloads too
        assert bytes(cloud_msg.data) == bytes(
            msg_adapters.to_pointcloud2(want, cloud_msg.header).data
        )
        assert (cloud_msg.height, cloud_msg.width) == (480, 640)
        rgb = _by_stamp(probe.got["rgb"], stamp)
        depth = _by_stamp(probe.got["depth"], stamp)
        info = _by_stamp(probe.got["info"], stamp)
        assert rgb.encoding == "rgb8" and np.array_equal(
            msg_adapters.image_to_array(rgb), want.rgb
        )
        assert depth.encoding == "32FC1"
        assert np.array_equal(msg_adapters.image_to_array(depth), want.depth, equal_nan=True)
        cam = want.camera()
        assert list(info.k) == [cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1]
        assert (info.width, info.height) == (640, 480)
        for m in (cloud_msg, rgb, depth, info):
            assert m.header.frame_id == FRAME
        assert probe.best_effort[0].header.frame_id == FRAME
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.node.destroy_node()


def _small_cloud(seed, h=4, w=5):
    rng = np.random.default_rng(seed)
    return OrganizedCloud(
        xyz=rng.uniform(0.5, 1.5, (h, w, 3)).astype(np.float32),
        rgb=rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
    )


def test_file_order_bad_files_skipped_and_no_loop(ctx, tmp_path):
    for i, name in enumerate(("c.pcd", "a.pcd", "e.pcd")):
        write_pcd(tmp_path / name, _small_cloud(i), "binary")
    (tmp_path / "b.pcd").write_bytes(b"not a pcd\n")  # bad header: skipped at start-up
    blob = (tmp_path / "c.pcd").read_bytes()
    (tmp_path / "d.pcd").write_bytes(blob[:-7])  # truncated data: skipped when played
    node = ReplayNode(
        context=ctx,
        parameter_overrides=[
            Parameter("path", value=str(tmp_path)),
            Parameter("loop", value=False),
        ],
    )
    try:
        assert [pathlib.Path(f).name for f in node.files] == ["a.pcd", "c.pcd", "d.pcd", "e.pcd"]
        sent = []
        node.publish_frame = lambda frame: sent.append(msg_adapters.from_pointcloud2(frame[0]))
        for _ in range(6):
            node._tick()
        assert [c == _small_cloud(i) for c, i in zip(sent, (1, 0, 2))] == [True, True, True]
        assert len(sent) == 3 and node.finished
        assert {pathlib.Path(f).name for f, _ in node.skipped} == {"b.pcd", "d.pcd"}
        assert any("truncated" in r for _, r in node.skipped)
        assert node.stats.frames_dropped == 2 and node.stats.frames_in == 3
    finally:
        node.destroy_node()


def test_loop_and_cache(ctx, tmp_path):
    for i in range(2):
        write_pcd(tmp_path / f"f{i}.pcd", _small_cloud(i))
    node = ReplayNode(
        context=ctx, parameter_overrides=[Parameter("path", value=str(tmp_path / "f*.pcd"))]
    )
    try:
        frames = [node._next_frame() for _ in range(5)]
        assert (
            frames[0] is frames[2] is frames[4] and frames[1] is frames[3]
        )  # decoded once, reused
        assert msg_adapters.from_pointcloud2(frames[1][0]) == _small_cloud(1)
    finally:
        node.destroy_node()


def test_no_readable_file(ctx, tmp_path):
    with pytest.raises(NodeError, match="no such file"):
        ReplayNode(
            context=ctx,
            parameter_overrides=[Parameter("path", value=str(tmp_path / "nothing*.pcd"))],
        )
    (tmp_path / "bad.pcd").write_bytes(b"")
    with pytest.raises(NodeError, match="no readable PCD file"):
        ReplayNode(context=ctx, parameter_overrides=[Parameter("path", value=str(tmp_path))])
    with pytest.raises(NodeError, match="'path' is empty"):
        ReplayNode(context=ctx)
    # a header that parses but data that does not: fatal when the last file fails
    write_pcd(tmp_path / "ok.pcd", _small_cloud(0), "binary")
    (tmp_path / "bad.pcd").write_bytes((tmp_path / "ok.pcd").read_bytes()[:-1])
    node = ReplayNode(
        context=ctx, parameter_overrides=[Parameter("path", value=str(tmp_path / "bad.pcd"))]
    )
    try:
        with pytest.raises(NodeError, match="bad.pcd"):
            node._tick()
    finally:
        node.destroy_node()


def test_parameters_validated(ctx, tmp_path):
    write_pcd(tmp_path / "a.pcd", _small_cloud(0))
    with pytest.raises(NodeError, match="rate_hz"):
        ReplayNode(
            context=ctx,
            parameter_overrides=[
                Parameter("path", value=str(tmp_path)),
                Parameter("rate_hz", value=0.0),
            ],
        )
    with pytest.raises(NodeError, match="rate_hz.*wrong type"):
        ReplayNode(
            context=ctx,
            parameter_overrides=[
                Parameter("path", value=str(tmp_path)),
                Parameter("rate_hz", value=5),
            ],
        )
    node = ReplayNode(context=ctx, parameter_overrides=[Parameter("path", value=str(tmp_path))])
    try:
        desc = node.describe_parameter("rate_hz")
        assert desc.description and desc.floating_point_range[0].to_value == 100.0
        assert node.describe_parameter("cloud_topic").read_only
        for bad in (
            Parameter("rate_hz", value=-1.0),
            Parameter("rate_hz", value=1e6),
            Parameter("rate_hz", value="fast"),
            Parameter("frame_id", value=" "),
            Parameter("cloud_topic", value="/x"),
        ):
            (result,) = node.set_parameters([bad])
            assert not result.successful and result.reason, bad.name
        assert node.get_parameter("rate_hz").value == 5.0 and node.params["rate_hz"] == 5.0
        (result,) = node.set_parameters([Parameter("rate_hz", value=12.5)])
        assert result.successful and node.params["rate_hz"] == 12.5
        assert abs(node._timer.timer_period_ns - 80_000_000) < 10
    finally:
        node.destroy_node()


def test_resolve_paths(tmp_path):
    for name in ("b.pcd", "a.pcd", "c.txt"):
        (tmp_path / name).write_bytes(b"")
    assert [pathlib.Path(p).name for p in resolve_paths(str(tmp_path))] == ["a.pcd", "b.pcd"]
    assert [pathlib.Path(p).name for p in resolve_paths(str(tmp_path / "*"))] == [
        "a.pcd",
        "b.pcd",
        "c.txt",
    ]
    assert resolve_paths(str(tmp_path / "b.pcd")) == [str(tmp_path / "b.pcd")]
    (tmp_path / "empty").mkdir()
    with pytest.raises(NodeError, match="no \\*.pcd"):
        resolve_paths(str(tmp_path / "empty"))


def test_separate_process_over_dds(ctx, realdata, tmp_path):
    path = tmp_path / "frame.pcd"
    shutil.copy(realdata[1], path)  # a private copy in tmp, not in the repo
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "clothgrasp_ros.nodes.replay_node",
            "--ros-args",
            "--params-file",
            str(ROOT / "config" / "clothgrasp.yaml"),
            "-p",
            f"path:={path}",
            "-p",
            "rate_hz:=10.0",
            "-p",
            f"frame_id:=proc_{FRAME}",
        ],
        env=_env(),
        cwd=str(tmp_path),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    probe = Probe(ctx, f"proc_{FRAME}")
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(probe.node)
    try:
        ok = spin_until(ex, lambda: probe.got["cloud"] or proc.poll() is not None, timeout=60.0)
        assert proc.poll() is None, proc.stdout.read().decode()
        assert ok
        msg = probe.got["cloud"][0]
        assert msg.header.frame_id == f"proc_{FRAME}"
        assert msgs_equal_file(msg, path)
    finally:
        ex.shutdown()
        probe.node.destroy_node()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                rc = proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
                rc = None
        else:
            rc = proc.returncode
    assert rc == 0  # Ctrl-C is a clean exit


def msgs_equal_file(msg, path):
    return msg_adapters.from_pointcloud2(msg) == read_pcd(path)


def test_separate_process_no_file_exits_nonzero(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "clothgrasp_ros.nodes.replay_node",
            "--ros-args",
            "-p",
            f"path:={tmp_path / 'missing.pcd'}",
        ],
        env=_env(),
        capture_output=True,
        timeout=60,
    )
    assert proc.returncode == 1
    out = (proc.stdout + proc.stderr).decode()
    assert "missing.pcd" in out and "Traceback" not in out


def spin_until(executor, condition, timeout=30.0):
    return _spin_until(executor, condition, timeout, step=0.05)
