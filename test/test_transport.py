"""Separate processes with no DDS profile: a plain camera-driver publisher and the three nodes, each in its own process.

No Fast DDS profile is exported anywhere (the children's environment has none,
see ``GraphProcesses(dds_profile=None)``); traffic stays on loopback in this
test process's own ROS_DOMAIN_ID.
"""

import os
import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from nodes_fixtures import PAPER, model_path, synth_dir, write_paper_yaml  # noqa: E402,F401  (fixtures)
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import (  # noqa: E402
    DdsTeardownHang,
    check_clean_exit,
    once_more_after_dds_teardown_hang,
)

from clothgrasp_ros.benchmark.processes import GraphProcesses  # noqa: E402
from clothgrasp_ros.io.pcd import read_pcd  # noqa: E402
from clothgrasp_ros.nodes.keypart_node import load_model  # noqa: E402
from clothgrasp_ros.perception.config import GraspDetectorConfig  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
HERE = pathlib.Path(__file__).resolve().parent
PAPER_CONFIG = GraspDetectorConfig(**PAPER)  # the detector of the model_path fixture's model
NODES = ("keypart_node", "wrinkle_node", "grasp_node")


class _Probe:
    """PoseArrays by stamp, and the nodes' last /diagnostics values."""

    def __init__(self, context, frame_id):
        self.node = rclpy.create_node("transport_probe", context=context)
        self.poses = {}
        self.diag = {}
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(
            PoseArray,
            "/clothgrasp/grasp_points",
            lambda m: (
                self.poses.setdefault((m.header.stamp.sec, m.header.stamp.nanosec), m)
                if m.header.frame_id == frame_id
                else None
            ),
            reliable,
        )
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, reliable)

    def _on_diag(self, msg):
        for s in msg.status:
            self.diag[s.hardware_id] = {v.key: v.value for v in s.values}


def _probe_in_own_context(frame_id):
    """A private rclpy Context (this process's ROS_DOMAIN_ID), a :class:`_Probe` in it, its executor."""
    context = rclpy.Context()
    rclpy.init(context=context)
    probe = _Probe(context, frame_id)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(probe.node)
    return context, probe, ex


def _run_graph(*args, **kwargs):
    """The three nodes and a stand-in driver publishing ``count`` clouds; returns (probe, graph, driver output).

    ``dds_profile``: None (Fast DDS defaults everywhere) or "shm" (the package's shared-memory
    profile in every process, the driver's too).  A run that passed but whose teardown hung in
    Fast DDS is run once more (:func:`ros_helpers.once_more_after_dds_teardown_hang`).
    """
    return once_more_after_dds_teardown_hang(lambda: _run_graph_once(*args, **kwargs))


def _run_graph_once(tmp_path, pcd, model_path, qos, rate, count, dds_profile=None):
    """One run of :func:`_run_graph`."""
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        assert var not in os.environ, (
            f"{var} is set: this test is about running without a DDS profile"
        )
    frame_id = f"transport_{qos}_{dds_profile}_{os.getpid()}"
    context, probe, ex = _probe_in_own_context(frame_id)
    graph = GraphProcesses(
        pcd,
        rate,
        context.get_domain_id(),
        frame_id,
        str(tmp_path),
        params_file=write_paper_yaml(tmp_path),
        model_path=model_path,
        dds_profile=dds_profile,
    )
    assert ("FASTDDS_DEFAULT_PROFILES_FILE" in graph.env()) == (dds_profile is not None)
    driver = None
    passed = False
    try:
        for name in NODES:
            graph.start(name)
        # the nodes are up when each has published its diagnostics
        end = time.monotonic() + 60
        while (
            time.monotonic() < end and not (set(NODES) <= set(probe.diag)) and not graph.failed()
        ):
            ex.spin_once(timeout_sec=0.1)
        assert graph.failed() is None and set(NODES) <= set(probe.diag), graph.failed()
        env = graph.env()
        env["PYTHONPATH"] = str(HERE.parent) + os.pathsep + env.get("PYTHONPATH", "")
        driver = subprocess.Popen(
            [
                sys.executable,
                str(HERE / "cloud_publisher.py"),
                pcd,
                str(rate),
                str(count),
                qos,
                frame_id,
            ],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        end = time.monotonic() + count / rate + 60
        while time.monotonic() < end and driver.poll() is None:
            ex.spin_once(timeout_sec=0.1)
        settle = time.monotonic() + 5  # the last frames' poses and a fresh /diagnostics
        while time.monotonic() < settle and len(probe.poses) < count:
            ex.spin_once(timeout_sec=0.1)
        out = driver.communicate(timeout=30)[0].decode() if driver.poll() is not None else ""
        assert driver.returncode == 0 and f"sent {count}" in out, out
        passed = True
        return probe, graph, out
    finally:
        if driver is not None and driver.poll() is None:
            driver.kill()
        # 20 s: Ctrl-C's clean exit under the load of a whole test run; a child still running
        # then is killed, and its threads' stacks (SIGUSR1) are in the message
        status = graph.stop(timeout=20.0)
        ex.shutdown()
        probe.node.destroy_node()
        rclpy.try_shutdown(context=context)
        check_clean_exit(status, graph.hung_logs, NODES, passed)


def test_default_reliable_driver_no_profile_95_percent_at_2hz_over_60s(
    synth_dir, model_path, tmp_path
):
    pcd = str(sorted(pathlib.Path(synth_dir).glob("*.pcd"))[3])
    count = 120  # 60 s at 2 Hz
    probe, graph, _ = _run_graph(tmp_path, pcd, model_path, "default", 2.0, count)
    answered = len(probe.poses)
    print(f"PoseArrays for {answered} of {count} frames (default reliable driver, no DDS profile)")
    assert answered >= 0.95 * count, (answered, [graph.log_tail(n) for n in NODES])
    for name in ("keypart_node", "wrinkle_node"):
        assert (
            probe.diag[name]["reliability"] == "reliable"
        )  # matched the driver's reliable publisher
        assert probe.diag[name]["messages_lost"] == "0"
    expected = (
        GraspDetector(PAPER_CONFIG, model=load_model(model_path, PAPER_CONFIG))
        .detect(read_pcd(pcd))
        .grasp.xyz.astype(np.float64)
    )
    for msg in probe.poses.values():
        np.testing.assert_array_equal(
            [[p.position.x, p.position.y, p.position.z] for p in msg.poses], expected
        )


def test_best_effort_driver_connects_and_reports_losses(synth_dir, model_path, tmp_path):
    """640 x 480 clouds from a best-effort driver: matched, and every cloud received or reported lost."""
    pcd = str(sorted(pathlib.Path(synth_dir).glob("*.pcd"))[3])
    # 1 Hz: a node that takes longer than the period (a loaded machine) would let a received
    # cloud be replaced in its depth-1 history before it runs, neither processed nor
    # reported lost
    count = 20
    probe, graph, _ = _run_graph(tmp_path, pcd, model_path, "sensor_data", 1.0, count)
    keypart, wrinkle = probe.diag["keypart_node"], probe.diag["wrinkle_node"]
    print(
        f"best-effort driver: PoseArrays for {len(probe.poses)} of {count} frames; received / reported lost: "
        f"keypart_node {keypart['frames_in']} / {keypart['messages_lost']}, "
        f"wrinkle_node {wrinkle['frames_in']} / {wrinkle['messages_lost']}"
    )
    # connected: the subscriptions switched to best effort
    # (a reliable one would match no best-effort writer)
    assert keypart["reliability"] == wrinkle["reliability"] == "best_effort"
    for name, d in (("keypart_node", keypart), ("wrinkle_node", wrinkle)):
        received, lost = int(d["frames_in"]), int(d["messages_lost"])
        assert int(d["frames_out"]) == received
        # every cloud sent is accounted for in /diagnostics: received, or reported lost by
        # the middleware (a loss is seen when a fragment of a later sample arrives, so the
        # last few may be neither)
        assert count - 4 <= received + lost <= count, (name, received, lost)
        if lost:  # warned once, naming the remedy
            log = (tmp_path / f"{name}.log").read_text()
            assert (
                log.count("message(s) lost by the middleware") == 1 and "publish RELIABLE" in log
            )
    # the grasp node's inputs come from reliable clothgrasp publishers
    assert probe.diag["grasp_node"]["mask.reliability"] == "reliable"


def test_best_effort_driver_small_clouds_are_processed(synth_dir, model_path, tmp_path):
    """A best-effort driver whose clouds fit Fast DDS's default shared-memory segment: frames processed end to end."""
    from clothgrasp_ros.io.pcd import write_pcd
    from clothgrasp_ros.types import OrganizedCloud

    full = read_pcd(str(sorted(pathlib.Path(synth_dir).glob("*.pcd"))[3]))
    small = OrganizedCloud(
        xyz=full.xyz[::4, ::4].copy(), rgb=full.rgb[::4, ::4].copy()
    )  # 160 x 120, 0.3 MB
    pcd = str(tmp_path / "small.pcd")
    write_pcd(pcd, small)
    count = 20
    probe, graph, _ = _run_graph(tmp_path, pcd, model_path, "sensor_data", 2.0, count)
    print(
        f"best-effort driver, 160 x 120 clouds: PoseArrays for {len(probe.poses)} of {count} frames"
    )
    assert probe.diag["keypart_node"]["reliability"] == "best_effort"
    # best effort may drop a few when the machine is busy; most frames must come through
    assert len(probe.poses) >= count // 2


def test_best_effort_driver_with_the_shared_memory_profile(synth_dir, model_path, tmp_path):
    """The remedy the nodes name: with the profile in every process a best-effort driver's clouds arrive."""
    pcd = str(sorted(pathlib.Path(synth_dir).glob("*.pcd"))[3])
    count = 30
    probe, graph, _ = _run_graph(
        tmp_path, pcd, model_path, "sensor_data", 2.0, count, dds_profile="shm"
    )
    print(
        f"best-effort driver, shared-memory profile: PoseArrays for {len(probe.poses)} of {count} frames"
    )
    assert probe.diag["keypart_node"]["reliability"] == "best_effort"
    assert len(probe.poses) >= 0.9 * count


def test_bag_replayed_by_a_replay_node_process(synth_dir, model_path, tmp_path):
    """replay_node playing an mcap bag in its own process, the three nodes in theirs: detect's poses per frame.

    The bag loops: a frame sent before discovery matched is seen in a later pass.
    """
    from bag_helpers import frame_of, write_bag

    pcds = [str(p) for p in sorted(pathlib.Path(synth_dir).glob("*.pcd"))]
    bag = tmp_path / "frames"
    frame_id = f"bagproc_{os.getpid()}"
    stamps = write_bag(bag, pcds, storage="mcap", period_ns=500_000_000, frame_id=frame_id)
    context, probe, ex = _probe_in_own_context(frame_id)
    graph = GraphProcesses(
        str(bag),
        2.0,
        context.get_domain_id(),
        "unused",
        str(tmp_path),
        params_file=write_paper_yaml(tmp_path),
        model_path=model_path,
        dds_profile=None,
    )
    try:
        for name in NODES + ("replay_node",):
            graph.start(name)
        frames = {}
        end = time.monotonic() + 90
        while time.monotonic() < end and len(frames) < len(pcds) and not graph.failed():
            ex.spin_once(timeout_sec=0.1)
            for stamp, msg in probe.poses.items():
                i = frame_of(stamp, stamps, 500_000_000)
                if i is not None:
                    frames.setdefault(i, msg)
        assert graph.failed() is None, graph.failed()
        assert sorted(frames) == list(range(len(pcds))), (
            sorted(probe.poses),
            graph.log_tail("replay_node"),
        )
        detector = GraspDetector(PAPER_CONFIG, model=load_model(model_path, PAPER_CONFIG))
        for i, pcd in enumerate(pcds):
            expected = detector.detect(read_pcd(pcd)).grasp.xyz.astype(np.float64).reshape(-1, 3)
            got = [[p.position.x, p.position.y, p.position.z] for p in frames[i].poses]
            np.testing.assert_array_equal(np.array(got).reshape(-1, 3), expected)
    finally:
        graph.stop()
        ex.shutdown()
        probe.node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_dds_teardown_hang_runs_the_graph_once_more(monkeypatch):
    """:func:`_run_graph` runs again after one teardown hang only; a second one fails."""
    calls = []

    def once(hangs):
        calls.append(1)
        if len(calls) <= hangs:
            raise DdsTeardownHang("['grasp_node'] stuck in destroy_node")
        return "ran"

    monkeypatch.setattr(sys.modules[__name__], "_run_graph_once", once)
    with pytest.warns(UserWarning, match="run once more"):
        assert _run_graph(1) == "ran"
    assert len(calls) == 2
    calls.clear()
    with pytest.warns(UserWarning), pytest.raises(DdsTeardownHang):
        _run_graph(2)
    assert len(calls) == 2
