"""The node graph as separate processes over loopback DDS, and the executables' start-up errors."""

import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseArray  # noqa: E402
from nodes_fixtures import PAPER, model_path, paper_yaml, synth_dir  # noqa: E402,F401  (fixtures)
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import (  # noqa: E402
    DdsTeardownHang,
    check_clean_exit,
    once_more_after_dds_teardown_hang,
    only_dds_teardown_hangs,
    spin_until,
)
from ros_helpers import child_env as _env  # noqa: E402

from clothgrasp_ros.benchmark.processes import GraphProcesses, proc_cpu_seconds, proc_rss_mib  # noqa: E402
from clothgrasp_ros.io.pcd import read_pcd  # noqa: E402
from clothgrasp_ros.nodes.keypart_node import load_model  # noqa: E402
from clothgrasp_ros.perception.config import GraspDetectorConfig  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = pathlib.Path(__file__).resolve().parents[1]
YAML = str(ROOT / "config" / "clothgrasp.yaml")


def _poses_probe(context, frame_id):
    node = rclpy.create_node("graph_probe", context=context)
    got = []
    node.create_subscription(
        PoseArray,
        "/clothgrasp/grasp_points",
        lambda m: got.append(m) if m.header.frame_id == frame_id else None,
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
    )
    return node, got


def _expected_positions(pcd, model_path):
    paper = GraspDetectorConfig(**PAPER)
    det = GraspDetector(paper, model=load_model(model_path, paper)).detect(read_pcd(pcd))
    assert len(det.grasp.xyz) == 2
    return det.grasp.xyz.astype(np.float64)


def test_separate_processes_over_dds(synth_dir, model_path, paper_yaml, tmp_path):
    """replay_node, keypart_node, wrinkle_node, grasp_node: four processes; the PoseArray comes back.

    A run that passed but whose teardown hung in Fast DDS is run once more
    (:func:`ros_helpers.once_more_after_dds_teardown_hang`).
    """
    pcd = str(sorted(pathlib.Path(synth_dir).glob("*.pcd"))[3])
    once_more_after_dds_teardown_hang(
        lambda: _separate_processes_once(pcd, model_path, paper_yaml, tmp_path)
    )


def _separate_processes_once(pcd, model_path, paper_yaml, tmp_path):
    """One run of :func:`test_separate_processes_over_dds`."""
    frame_id = f"proc_graph_{os.getpid()}"
    context = rclpy.Context()
    rclpy.init(context=context)  # this process's ROS_DOMAIN_ID, as the children
    node, got = _poses_probe(context, frame_id)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    graph = GraphProcesses(
        pcd,
        2.0,
        context.get_domain_id(),
        frame_id,
        str(tmp_path),
        params_file=paper_yaml,
        model_path=model_path,
    )
    passed = False
    try:
        for name in ("keypart_node", "wrinkle_node", "grasp_node", "replay_node"):
            graph.start(name)
        ok = spin_until(ex, lambda: got or graph.failed(), 90, step=0.05)
        assert graph.failed() is None, graph.failed()
        assert ok, "no PoseArray: " + "; ".join(graph.log_tail(n) for n in graph.procs)
        for pid in (p.pid for p in graph.procs.values()):
            assert proc_cpu_seconds(pid) > 0 and proc_rss_mib(pid) > 10
        msg = got[0]
        pos = np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses])
        np.testing.assert_array_equal(pos, _expected_positions(pcd, model_path))
        passed = True
    finally:
        status = graph.stop()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    nodes = ("keypart_node", "wrinkle_node", "grasp_node", "replay_node")
    check_clean_exit(status, graph.hung_logs, nodes, passed)  # Ctrl-C: clean


def test_bringup_process_with_params_file(synth_dir, model_path, paper_yaml, tmp_path):
    """clothgrasp_bringup: one process, --params-file + -p overrides (which win over the file)."""
    pcd = str(sorted(pathlib.Path(synth_dir).glob("*.pcd"))[3])
    frame_id = f"bringup_{os.getpid()}"
    context = rclpy.Context()
    rclpy.init(context=context)
    node, got = _poses_probe(context, frame_id)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "clothgrasp_ros.nodes.bringup",
            "--ros-args",
            "--params-file",
            paper_yaml,
            "-p",
            f"path:={pcd}",
            "-p",
            "rate_hz:=2.0",
            "-p",
            f"frame_id:={frame_id}",
            "-p",
            f"model_path:={model_path}",
        ],
        env=_env(),
        cwd=str(tmp_path),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        ok = spin_until(ex, lambda: got or proc.poll() is not None, 90, step=0.05)
        assert proc.poll() is None, proc.stdout.read().decode()
        assert ok
        pos = np.array([[p.position.x, p.position.y, p.position.z] for p in got[0].poses])
        np.testing.assert_array_equal(pos, _expected_positions(pcd, model_path))
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        if proc.poll() is None:
            proc.send_signal(2)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    assert proc.returncode == 0


class _StuckGraph(GraphProcesses):
    """Children that ignore SIGINT and wait in ``stuck_here`` (stop's SIGUSR1 path)."""

    def command(self, name):
        code = (
            "import faulthandler, signal, time\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "faulthandler.register(signal.SIGUSR1, all_threads=True)\n"
            "def stuck_here():\n"
            "    print('ready', flush=True)\n"
            "    time.sleep(120)\n"
            "stuck_here()\n"
        )
        return [sys.executable, "-c", code]


def test_stop_kills_a_stuck_child_and_keeps_its_stacks(tmp_path):
    graph = _StuckGraph("unused.pcd", 1.0, 0, "f", str(tmp_path))
    p = graph.start("wrinkle_node")
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and "ready" not in graph.log_tail("wrinkle_node"):
        time.sleep(0.05)
    t0 = time.monotonic()
    assert graph.stop(timeout=0.5) == {"wrinkle_node": None}
    assert p.poll() is not None and time.monotonic() - t0 < 10
    assert "stuck_here" in graph.hung_logs["wrinkle_node"], graph.hung_logs


class _StuckInDestroyGraph(GraphProcesses):
    """Children that stop on SIGINT into a function of ``rclpy/node.py`` named ``destroy_node``
    (as a node whose DDS participant's deletion hangs), or, for ``keypart_node``, elsewhere."""

    def command(self, name):
        where = "destroy_node" if name != "keypart_node" else "flush_logs"
        code = (
            "import faulthandler, signal, sys, time\n"
            "faulthandler.register(signal.SIGUSR1, all_threads=True)\n"
            f"sys.path.insert(0, {self.log_dir!r})\n"
            "from rclpy_stub import node\n"
            "print('ready', flush=True)\n"
            "try:\n"
            "    time.sleep(120)\n"
            "except KeyboardInterrupt:\n"
            f"    node.{where}()\n"
        )
        return [sys.executable, "-c", code]


def test_children_stuck_in_destroy_node_are_named(tmp_path):
    stub = tmp_path / "rclpy_stub"
    stub.mkdir()
    (stub / "__init__.py").write_text("")
    (stub / "node.py").write_text(
        "import time\n\ndef destroy_node():\n    time.sleep(120)\n\n"
        "def flush_logs():\n    time.sleep(120)\n"
    )
    graph = _StuckInDestroyGraph("unused.pcd", 1.0, 0, "f", str(tmp_path))
    assert graph.stuck_in_dds_teardown() == []  # nothing stopped yet
    for name in ("keypart_node", "grasp_node"):
        graph.start(name)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(
        "ready" in graph.log_tail(n) for n in ("keypart_node", "grasp_node")
    ):
        time.sleep(0.05)
    assert graph.stop(timeout=1.0) == {"keypart_node": None, "grasp_node": None}
    assert "in destroy_node" in graph.hung_logs["grasp_node"], graph.hung_logs
    assert "in flush_logs" in graph.hung_logs["keypart_node"], graph.hung_logs
    assert graph.stuck_in_dds_teardown() == ["grasp_node"]


def test_log_tail_reads_a_log_after_stop_closed_it(tmp_path):
    """A failed check's message reads the children's logs after the graph stopped."""
    graph = _StuckGraph("unused.pcd", 1.0, 0, "f", str(tmp_path))
    graph.start("wrinkle_node")
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and "ready" not in graph.log_tail("wrinkle_node"):
        time.sleep(0.05)
    graph.stop(timeout=0.5)
    tail = graph.log_tail("wrinkle_node", lines=80)  # raised ValueError before
    assert tail.startswith("ready") and "stuck_here" in tail, tail
    assert graph.log_tail("grasp_node") == ""  # never started


def test_executable_prints_its_stacks_on_sigusr1_and_goes_on(tmp_path):
    """``kill -USR1`` on a node: every thread's stack on stderr; it keeps running; Ctrl-C exits 0."""
    log = tmp_path / "wrinkle_node.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "clothgrasp_ros.nodes.wrinkle_node"],
            env=_env(),
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and "listening" not in log.read_text():
            assert proc.poll() is None, log.read_text()
            time.sleep(0.1)
        proc.send_signal(signal.SIGUSR1)
        while time.monotonic() < deadline and "spin" not in log.read_text():
            time.sleep(0.1)
        assert "Current thread" in log.read_text() and "spin" in log.read_text(), log.read_text()
        assert proc.poll() is None
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    assert proc.returncode == 0, log.read_text()


def test_startup_errors_one_line_no_traceback(tmp_path, model_path):
    """A bad params file or model: exit 1, one line naming the file and the parameter."""
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text(
        open(YAML)
        .read()
        .replace("entropy_bins: 64", "entropy_bins: 640")
        .replace("debug: false", "debug: false\n    debgu: true")
    )
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("keypart_node:\n  ros__parameters:\n    debgu: true\n")
    (tmp_path / "corrupt.npz").write_bytes(b"garbage")
    runs = {
        "range": [
            "clothgrasp_ros.nodes.keypart_node",
            "--ros-args",
            "--params-file",
            str(bad_yaml),
        ],
        "unknown": [
            "clothgrasp_ros.nodes.keypart_node",
            "--ros-args",
            "--params-file",
            str(unknown),
        ],
        "model": [
            "clothgrasp_ros.nodes.keypart_node",
            "--ros-args",
            "-p",
            f"model_path:={tmp_path / 'corrupt.npz'}",
            "-p",
            "keypart_detector:=paper",
        ],
        "bringup": ["clothgrasp_ros.nodes.bringup", "--ros-args", "--params-file", str(unknown)],
        "wrinkle": [
            "clothgrasp_ros.nodes.wrinkle_node",
            "--ros-args",
            "-p",
            "roughness_variant:=max",
        ],
    }
    procs = {
        k: subprocess.Popen(
            [sys.executable, "-m"] + v, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        for k, v in runs.items()
    }
    out = {}
    for k, p in procs.items():
        stdout, stderr = p.communicate(timeout=90)
        out[k] = (p.returncode, (stdout + stderr).decode())
    for k, (rc, text) in out.items():
        assert rc == 1 and "Traceback" not in text, (k, text)
        assert len([ln for ln in text.splitlines() if "[ERROR]" in ln]) == 1, (k, text)
    assert (
        "bad.yaml" in out["range"][1] and "'entropy_bins' = 640 is out of range" in out["range"][1]
    )
    assert "unknown.yaml" in out["unknown"][1] and "unknown parameter 'debgu'" in out["unknown"][1]
    assert "unknown parameter 'debgu'" in out["bringup"][1]
    assert "corrupt.npz" in out["model"][1] and "not a valid clothgrasp model" in out["model"][1]
    assert "roughness_variant" in out["wrinkle"][1] and "'max'" in out["wrinkle"][1]


def test_graph_benchmark_short_run(synth_dir, model_path, paper_yaml, tmp_path):
    """bench --graph's measurement on a 3 s run: every figure present, children stopped."""
    from clothgrasp_ros.benchmark.graph import format_report, run_graph_benchmark

    pcd = str(sorted(pathlib.Path(synth_dir).glob("*.pcd"))[3])
    r = run_graph_benchmark(
        pcd,
        rate_hz=2.0,
        duration_s=3.0,
        warmup_s=3.0,
        params_file=paper_yaml,
        model_path=model_path,
        domain_id=int(os.environ["ROS_DOMAIN_ID"]),
        log_dir=str(tmp_path),
    )
    assert r["frames_sent"] >= 3 and 0 < r["frames_processed"] <= r["frames_sent"]
    assert r["frames_dropped"] == r["frames_sent"] - r["frames_processed"]
    assert r["detections"] == r["frames_processed"]  # the model finds the key part in this frame
    assert 0 < r["latency_ms"]["median"] <= r["latency_ms"]["p95"] <= r["latency_ms"]["max"]
    assert set(r["nodes"]) == {"keypart_node", "wrinkle_node", "grasp_node", "replay_node"}
    for n in r["nodes"].values():
        assert n["cpu_percent"] is not None and n["cpu_percent"] >= 0 and n["rss_mib"] > 10
    assert "latency" in format_report(r)
    for name in r["nodes"]:
        assert "Traceback" not in (tmp_path / f"{name}.log").read_text()


def test_stuck_in_dds_teardown_reads_the_innermost_frame():
    from clothgrasp_ros.benchmark.processes import stuck_in_dds_teardown

    head = "Current thread 0x00007f (most recent call first):"
    destroy = '  File "/venv/site-packages/rclpy/node.py", line 1965 in destroy_node'
    spin = '  File "/venv/site-packages/rclpy/executors.py", line 700 in spin_once'
    logs = {
        "keypart_node": " | ".join([head, destroy, '  File "x.py", line 1 in main']),
        "wrinkle_node": " | ".join([head, spin, destroy]),  # destroy_node not innermost
        "grasp_node": "\n".join(["Thread 0x00007e (most recent call first):", destroy]),
        "replay_node": " | ".join([head, destroy]),
    }
    status = {"keypart_node": None, "wrinkle_node": None, "grasp_node": None, "replay_node": 0}
    assert stuck_in_dds_teardown(status, logs) == ["keypart_node", "grasp_node"]
    assert stuck_in_dds_teardown({"keypart_node": None}, {}) == []
    # a graph is run once more only when the others stopped cleanly
    assert only_dds_teardown_hangs(status, logs) == []  # wrinkle_node hung elsewhere
    del status["wrinkle_node"]
    assert only_dds_teardown_hangs(status, logs) == ["keypart_node", "grasp_node"]
    assert only_dds_teardown_hangs({**status, "replay_node": 1}, logs) == []
    # after a stop: a passed run spoiled only by such hangs is run again, anything else fails
    nodes = tuple(status)
    with pytest.raises(DdsTeardownHang, match="keypart_node"):
        check_clean_exit(status, logs, nodes, passed=True)
    with pytest.raises(AssertionError) as failed:
        check_clean_exit(status, logs, nodes, passed=False)
    assert failed.type is AssertionError  # a plain failure, not the retry's
    check_clean_exit({n: 0 for n in nodes}, {}, nodes, passed=True)
