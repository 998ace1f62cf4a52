"""``clothgrasp bench --graph``: the node graph as separate processes, measured end to end.

replay_node, keypart_node, wrinkle_node and grasp_node each run as their own
process (:class:`~.processes.GraphProcesses`) on loopback with a private
``ROS_DOMAIN_ID``; replay_node plays the frames at ``rate_hz``.  A probe node
in this process subscribes

* ``/camera/rgb/camera_info`` (small; replay_node gives it the stamp of each
  cloud) to know which frames were sent,
* ``clothgrasp/grasp_points`` to time each frame: latency = arrival time of
  the PoseArray - the stamp replay_node put on the cloud (both from this
  machine's clock),
* ``/diagnostics`` for the nodes' own counters and processing times,

and per-node CPU comes from ``/proc/<pid>/stat`` (utime + stime) and memory
from ``/proc/<pid>/status`` (VmRSS).  The run is bounded in time: it stops
and kills its children by itself, also on an error or Ctrl-C.

With ``sample_period_s`` > 0 the measured window is also sampled over time
(each node's RSS, CPU seconds and /diagnostics counters, the probe's frame
counts and latency): the soak test (``tools/soak.py``) is this benchmark run
for ten minutes, with :func:`rss_growth` over the samples.
"""

from __future__ import annotations

import os
import tempfile
import time
from typing import Optional

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo

from msg_adapters import stamp_ns

from ..nodes import names as N
from ..synth import generate_dataset
from .processes import (
    PACKAGE_ROOT,
    GraphProcesses,
    private_domain_id,
    proc_cpu_seconds,
    proc_rss_mib,
)
from .report import counter_resets, diag_counters, format_report, rss_growth

__all__ = [
    "default_frames",
    "run_graph_benchmark",
    "format_report",
    "rss_growth",
    "counter_resets",
    "diag_counters",
]


def default_frames(tmp: str) -> str:
    """The real frames of ``shared/realdata`` when present, else a few synthetic frames written in ``tmp``."""
    cand = PACKAGE_ROOT.parent / "shared" / "realdata"  # the project's frames, beside a checkout
    if cand.is_dir() and any(cand.glob("*.pcd")):
        return str(cand)

    generate_dataset(tmp, count=6, seed=7)
    return tmp


#: The grasp poses, resolved in the root namespace of the children.
POSES_TOPIC = "/" + N.POSES_TOPIC


class _Probe:
    def __init__(self, context, frame_id):

        self._ns = stamp_ns
        self.node = rclpy.create_node("clothgrasp_graph_probe", context=context)
        self.frame_id = frame_id
        self.sent = {}  # stamp ns -> arrival time (s) of its CameraInfo
        self.poses = {}  # stamp ns -> (arrival time (s), number of poses)
        self.diag = {}
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(CameraInfo, N.CAMERA_INFO_TOPIC, self._on_info, reliable)
        self.node.create_subscription(PoseArray, POSES_TOPIC, self._on_poses, reliable)
        self.node.create_subscription(
            DiagnosticArray, N.DIAGNOSTICS_TOPIC, self._on_diag, reliable
        )

    def _on_info(self, msg):
        if msg.header.frame_id == self.frame_id:
            self.sent.setdefault(self._ns(msg.header), time.time())

    def _on_poses(self, msg):
        if msg.header.frame_id == self.frame_id:
            self.poses.setdefault(self._ns(msg.header), (time.time(), len(msg.poses)))

    def _on_diag(self, msg):
        for s in msg.status:
            name = s.name.lstrip("/")
            if name in N.NODE_NAMES:
                self.diag[name] = {kv.key: kv.value for kv in s.values}


def run_graph_benchmark(
    frames: Optional[str] = None,
    rate_hz: float = 5.0,
    duration_s: float = 30.0,
    warmup_s: float = 5.0,
    startup_timeout_s: float = 120.0,
    params_file: Optional[str] = None,
    model_path: Optional[str] = None,
    domain_id: Optional[int] = None,
    log_dir: Optional[str] = None,
    progress=None,
    dds_profile: Optional[str] = "auto",
    threads: Optional[int] = 1,
    max_rate_hz: float = 0.0,
    bringup: bool = False,
    sample_period_s: float = 0.0,
    raise_on_exit: bool = True,
) -> dict:
    """Run the separate-process graph for ``warmup_s + duration_s`` seconds of frames; return the figures.

    Parameters
    ----------
    frames : str, optional
        replay_node's ``path``; default :func:`default_frames`.
    rate_hz : float
        Replay rate (frames per second), > 0.
    duration_s, warmup_s : float
        Measured time after a warm-up that starts with the first PoseArray.
    startup_timeout_s : float
        Longest wait for the nodes to come up and the first PoseArray.
    params_file, model_path : str, optional
        See :class:`GraphProcesses`.
    domain_id : int, optional
        Default: a private ID from the process id.
    log_dir : str, optional
        Keep the children's logs there (default: a temporary folder).
    progress : callable(str), optional
        Called with one-line progress messages.
    dds_profile : str or None or "auto"
        See :class:`GraphProcesses` (None: Fast DDS's defaults).
    threads : int or None
        Worker threads per node process, see :class:`GraphProcesses`.
    max_rate_hz : float
        ``max_rate_hz`` of keypart_node and wrinkle_node (0: every frame).
    bringup : bool
        Run the four nodes in one ``clothgrasp_bringup`` process instead
        (one executor, keypart_node and wrinkle_node sharing the cloud).
    sample_period_s : float
        When > 0, sample the run every this many seconds of the measured
        window (the report's ``samples``); 0 (default): no time series.
    raise_on_exit : bool
        True (default): a node exiting raises RuntimeError.  False: a node
        exiting during the measured window ends it early and the report
        says so (``failure``), with the figures up to then.

    Returns
    -------
    dict
        ``rate_hz``, ``frames`` (path), ``duration_s``, ``frames_sent``,
        ``frames_processed`` (a PoseArray came back), ``frames_dropped``,
        ``detections`` (PoseArrays with two poses), ``latency_ms``
        (``median``, ``p95``, ``max`` over the processed frames),
        ``throughput_hz``, ``nodes`` (name -> ``cpu_percent`` of one core,
        ``rss_mib``, and the node's /diagnostics counters), ``alive_at_end``
        (process name -> still running when the window ended),
        ``exit_status`` (process name -> exit status after the final SIGINT;
        0 is a clean stop, None killed after 10 s), ``hung_logs`` (process name
        -> the end of its log with its threads' stacks, for each one killed),
        ``failure`` (None, or
        which node exited), and ``samples`` when ``sample_period_s`` > 0: a
        list of ``{"t_s", "load_average", "rss_mib": {process: MiB},
        "cpu_s": {process: s}, "diagnostics": {node: frame counters},
        "frames_sent", "frames_processed"`` (cumulative over the window)
        ``, "latency_ms_median"`` (of the PoseArrays that arrived since the
        previous sample, None when none)``}``.

    Raises
    ------
    RuntimeError
        A node exited or nothing came back within ``startup_timeout_s``
        (the message holds the node's last log lines).
    """

    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
    if not duration_s > 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
    if not sample_period_s >= 0:
        raise ValueError(f"sample_period_s must be >= 0, got {sample_period_s!r}")
    say = progress or (lambda s: None)
    domain_id = private_domain_id() if domain_id is None else int(domain_id)
    frame_id = f"bench_graph_{os.getpid()}"
    with tempfile.TemporaryDirectory() as tmp:
        frames = frames or default_frames(tmp)
        logs = log_dir or tmp
        os.makedirs(logs, exist_ok=True)
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain_id)
        probe = _Probe(ctx, frame_id)
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(probe.node)

        def spin_for(seconds, until=None):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.02)
                if until is not None and until():
                    return True
            return False

        extra = {}
        if max_rate_hz:
            extra = {
                n: ["-p", f"max_rate_hz:={float(max_rate_hz)!r}"]
                for n in (N.KEYPART_NODE, N.WRINKLE_NODE, N.BRINGUP)
            }
        try:
            with GraphProcesses(
                frames,
                rate_hz,
                domain_id,
                frame_id,
                logs,
                params_file,
                model_path,
                extra=extra,
                dds_profile=dds_profile,
                threads=threads,
            ) as graph:
                t0 = time.monotonic()
                for name in (
                    (N.BRINGUP,) if bringup else (N.KEYPART_NODE, N.WRINKLE_NODE, N.GRASP_NODE)
                ):
                    graph.start(name)
                say(
                    f"starting nodes (ROS_DOMAIN_ID={domain_id}, DDS profile {graph.dds_profile or 'default'}, "
                    f"logs in {logs})"
                )
                dds_profile = graph.dds_profile

                def ready():
                    n = probe.node
                    return (
                        n.count_subscribers(N.CLOUD_TOPIC) >= 2
                        and n.count_publishers(POSES_TOPIC) >= 1
                    ) or graph.failed() is not None

                if not bringup:  # the bringup process replays as soon as it is up
                    spin_for(startup_timeout_s, ready)
                    if graph.failed():
                        raise RuntimeError(graph.failed())
                    graph.start(N.REPLAY_NODE)
                say(
                    f"nodes up after {time.monotonic() - t0:.1f} s; replaying {frames} at {rate_hz} Hz"
                )
                ok = spin_for(
                    max(startup_timeout_s - (time.monotonic() - t0), 5.0),
                    lambda: bool(probe.poses) or graph.failed() is not None,
                )
                if graph.failed():
                    raise RuntimeError(graph.failed())
                if not ok:
                    source = N.BRINGUP if bringup else N.REPLAY_NODE
                    raise RuntimeError(
                        f"no PoseArray within {startup_timeout_s:.0f} s "
                        f"({source}: {graph.log_tail(source)})"
                    )
                spin_for(warmup_s)
                pids = {name: p.pid for name, p in graph.procs.items()}
                cpu0 = {n: proc_cpu_seconds(pid) for n, pid in pids.items()}
                w0 = time.monotonic()
                start_ns = time.time_ns()
                say(f"measuring for {duration_s:.0f} s")
                samples = []
                last_wall = [time.time()]

                def sample():
                    now = time.time()
                    sent_w = [st for st in probe.sent if st >= start_ns]
                    lat_i = [
                        (a - st / 1e9) * 1e3
                        for st, (a, _) in probe.poses.items()
                        if st >= start_ns and last_wall[0] < a <= now
                    ]
                    last_wall[0] = now
                    samples.append(
                        {
                            "t_s": round(time.monotonic() - w0, 3),
                            "load_average": list(os.getloadavg()),
                            "rss_mib": {n: proc_rss_mib(pid) for n, pid in pids.items()},
                            "cpu_s": {n: proc_cpu_seconds(pid) for n, pid in pids.items()},
                            "diagnostics": {n: diag_counters(d) for n, d in probe.diag.items()},
                            "frames_sent": len(sent_w),
                            "frames_processed": sum(1 for st in sent_w if st in probe.poses),
                            "latency_ms_median": float(np.median(lat_i)) if lat_i else None,
                        }
                    )

                def stopped():
                    return graph.failed() is not None

                if sample_period_s > 0:
                    sample()
                    while time.monotonic() - w0 < duration_s and not stopped():
                        left = duration_s - (time.monotonic() - w0)
                        spin_for(
                            min(sample_period_s - (time.monotonic() - w0) % sample_period_s, left),
                            stopped,
                        )
                        sample()
                        if (
                            progress
                            and len(samples) % max(1, int(round(60.0 / sample_period_s))) == 1
                        ):
                            s_ = samples[-1]
                            say(
                                f"t={s_['t_s']:.0f} s: {s_['frames_sent']} sent, {s_['frames_processed']} processed, "
                                "RSS MiB "
                                + ", ".join(
                                    f"{n} {v:.0f}"
                                    for n, v in s_["rss_mib"].items()
                                    if v is not None
                                )
                            )
                else:
                    spin_for(duration_s, stopped)
                end_ns = time.time_ns()
                wall = time.monotonic() - w0
                cpu1 = {n: proc_cpu_seconds(pid) for n, pid in pids.items()}
                rss = {n: proc_rss_mib(pid) for n, pid in pids.items()}
                failure = graph.failed()
                if failure and raise_on_exit:
                    raise RuntimeError(failure)
                # frames stamped in the window get 2 s (or 3 periods) more to come back
                if not failure:
                    spin_for(max(2.0, 3.0 / rate_hz))
                    failure = graph.failed()
                if failure and raise_on_exit:
                    raise RuntimeError(failure)
                alive = {n: p.poll() is None for n, p in graph.procs.items()}
                diag = dict(probe.diag)
                graph.stop()
                exit_status = dict(graph.exit_status)
                hung_logs = dict(graph.hung_logs)
        finally:
            ex.shutdown()
            probe.node.destroy_node()
            rclpy.try_shutdown(context=ctx)
    sent = sorted(s for s in probe.sent if start_ns <= s < end_ns)
    back = [s for s in sent if s in probe.poses]
    lat = np.array([(probe.poses[s][0] - s / 1e9) * 1e3 for s in back], float)
    nodes = {}
    for name in N.NODE_NAMES if bringup else pids:
        proc = N.BRINGUP if bringup else name
        c0, c1 = cpu0.get(proc), cpu1.get(proc)
        nodes[name] = {
            "cpu_percent": None if c0 is None or c1 is None else 100.0 * (c1 - c0) / wall,
            "rss_mib": rss.get(proc),
            "diagnostics": diag.get(name, {}),
            "process": proc,
        }
    return {
        "rate_hz": rate_hz,
        "frames": frames,
        "duration_s": wall,
        "frames_sent": len(sent),
        "frames_processed": len(back),
        "frames_dropped": len(sent) - len(back),
        "detections": sum(1 for s in back if probe.poses[s][1] == 2),
        "latency_ms": (
            {
                "median": float(np.median(lat)),
                "p95": float(np.percentile(lat, 95)),
                "max": float(lat.max()),
            }
            if len(lat)
            else None
        ),
        "throughput_hz": len(back) / wall if wall > 0 else 0.0,
        "nodes": nodes,
        "cores": os.cpu_count(),
        "load_average": os.getloadavg(),
        "dds_profile": dds_profile,
        "threads_per_node": threads,
        "max_rate_hz": max_rate_hz,
        "bringup": bool(bringup),
        "alive_at_end": alive,
        "exit_status": exit_status,
        "hung_logs": hung_logs,
        "failure": failure,
        **(
            {"samples": samples, "sample_period_s": sample_period_s} if sample_period_s > 0 else {}
        ),
    }
