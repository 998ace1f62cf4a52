"""The node graph's executables as child processes: start, environment, logs, stop, CPU and memory.

:class:`GraphProcesses` runs each node (or ``clothgrasp_bringup``) as
``sys.executable -m MODULE`` (:data:`~clothgrasp_ros.nodes.names.EXECUTABLES`)
on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) with a given
``ROS_DOMAIN_ID``, and always stops them: SIGINT, then SIGKILL after a
timeout.  Per-process CPU time and resident memory come from ``/proc``
(proc(5)).  Used by ``clothgrasp bench --graph`` (:mod:`.graph`) and the tests.
"""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional

from ..nodes import names as N

__all__ = [
    "PACKAGE_ROOT",
    "DDS_PROFILE",
    "GraphProcesses",
    "loopback_dds_profile",
    "proc_cpu_seconds",
    "proc_rss_mib",
    "private_domain_id",
    "stuck_in_dds_teardown",
]

PACKAGE_ROOT = pathlib.Path(__file__).resolve().parents[2]
#: Fast DDS profile for 4.9 MB clouds between processes (a big shared-memory segment).
DDS_PROFILE = PACKAGE_ROOT / "config" / "fastdds_large_messages.xml"


def loopback_dds_profile(out_dir: str) -> Optional[str]:
    """:data:`DDS_PROFILE` with its UDP transport limited to 127.0.0.1, written in ``out_dir``.

    None when the profile is not there (an installed package without the
    source tree's ``config/``): the children then use Fast DDS's defaults.
    """
    if not DDS_PROFILE.is_file():
        return None
    text = DDS_PROFILE.read_text()
    text = text.replace(
        "<type>UDPv4</type>",
        "<type>UDPv4</type>\n      <interfaceWhiteList><address>127.0.0.1"
        "</address></interfaceWhiteList>",
        1,
    )
    path = os.path.join(out_dir, "fastdds_loopback.xml")
    with open(path, "w") as f:
        f.write(text)
    return path


def proc_cpu_seconds(pid: int) -> Optional[float]:
    """utime + stime of a process (s) from ``/proc/<pid>/stat``; None when it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            data = f.read().decode()
    except OSError:
        return None
    fields = data[data.rindex(")") + 2 :].split()  # after "pid (comm) "; comm may hold spaces
    return (int(fields[11]) + int(fields[12])) / os.sysconf(
        "SC_CLK_TCK"
    )  # fields 14 and 15 of stat(5)


def proc_rss_mib(pid: int) -> Optional[float]:
    """Resident memory of a process (MiB) from ``/proc/<pid>/status``; None when it is gone."""
    try:
        with open(f"/proc/{pid}/status", "r") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


class GraphProcesses:
    """The graph's nodes as child processes; a context manager that always stops them.

    Parameters
    ----------
    frames : str
        replay_node's ``path`` (file, folder or glob).
    rate_hz : float
    domain_id : int
        ``ROS_DOMAIN_ID`` of the children (and of the caller's probe).
    frame_id : str
        replay_node's ``frame_id`` (the caller filters on it).
    params_file : str, optional
        ``--params-file`` of every node (e.g. ``config/clothgrasp.yaml``).
    model_path : str, optional
        keypart_node's model (default: its own default, the bundled model).
    log_dir : str
        Where each child's stdout + stderr go (``<node>.log``).
    extra : dict, optional
        Node name -> more ``--ros-args`` items.
    dds_profile : str or None or "auto"
        Fast DDS XML profile of the children (``FASTDDS_DEFAULT_PROFILES_FILE``).
        "auto" (default): the caller's, when its environment names one, else
        none; None: Fast DDS's defaults (an inherited profile is removed from
        the children's environment).  No profile is needed: the nodes'
        subscriptions are reliable for a reliable publisher (:mod:`..nodes.qos`);
        :func:`loopback_dds_profile` (shared memory) is a performance option.
    threads : int or None
        ``OMP_NUM_THREADS`` / ``NUMBA_NUM_THREADS`` / ``OPENBLAS_NUM_THREADS``
        of each child (default 1: four processes share the cores, and
        spinning worker threads of one slow the others); None leaves the
        environment's.
    """

    def __init__(
        self,
        frames: str,
        rate_hz: float,
        domain_id: int,
        frame_id: str,
        log_dir: str,
        params_file: Optional[str] = None,
        model_path: Optional[str] = None,
        extra: Optional[dict] = None,
        dds_profile: Optional[str] = "auto",
        threads: Optional[int] = 1,
    ):
        self.frames, self.rate_hz, self.domain_id, self.frame_id = (
            frames,
            float(rate_hz),
            int(domain_id),
            frame_id,
        )
        self.params_file, self.model_path, self.log_dir = params_file, model_path, log_dir
        self.extra = extra or {}
        if dds_profile == "auto":
            dds_profile = (
                os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE")
                or os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE")
                or None
            )
        elif dds_profile == "shm":
            dds_profile = loopback_dds_profile(log_dir)
        self.dds_profile = dds_profile
        self.threads = threads
        self.procs: Dict[str, subprocess.Popen] = {}
        self._logs = {}
        #: name -> exit status of the last :meth:`stop` (None: killed after the timeout).
        self.exit_status: Dict[str, Optional[int]] = {}
        #: name -> the end of the log (with its threads' stacks) of each child :meth:`stop` killed.
        self.hung_logs: Dict[str, str] = {}

    def env(self) -> dict:
        env = dict(os.environ)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["ROS_DOMAIN_ID"] = str(self.domain_id)
        env["PYTHONPATH"] = str(PACKAGE_ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
        if self.threads:
            for var in (
                "OMP_NUM_THREADS",
                "NUMBA_NUM_THREADS",
                "OPENBLAS_NUM_THREADS",
                "MKL_NUM_THREADS",
            ):
                env[var] = str(int(self.threads))
        if self.dds_profile:
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(
                self.dds_profile
            )
        else:
            env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
            env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
        return env

    def command(self, name: str) -> List[str]:
        cmd = [sys.executable, "-m", N.EXECUTABLES[name], "--ros-args"]
        if self.params_file:
            cmd += ["--params-file", str(self.params_file)]
        if name in (N.REPLAY_NODE, N.BRINGUP):
            cmd += [
                "-p",
                f"path:={self.frames}",
                "-p",
                f"rate_hz:={self.rate_hz!r}",
                "-p",
                f"frame_id:={self.frame_id}",
                "-p",
                "loop:=true",
            ]
        if name in (N.KEYPART_NODE, N.BRINGUP) and self.model_path:
            cmd += ["-p", f"model_path:={self.model_path}"]
        cmd += list(self.extra.get(name, []))
        return cmd

    def start(self, name: str) -> subprocess.Popen:
        log = open(os.path.join(self.log_dir, f"{name}.log"), "wb")
        self._logs[name] = log
        self.procs[name] = subprocess.Popen(
            self.command(name),
            env=self.env(),
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=self.log_dir,
        )
        return self.procs[name]

    def failed(self) -> Optional[str]:
        """'<node> exited with status N: <last log line>' for the first child that stopped, else None."""
        for name, p in self.procs.items():
            if p.poll() is not None:
                return f"{name} exited with status {p.returncode}: {self.log_tail(name)}"
        return None

    def log_tail(self, name: str, lines: int = 3) -> str:
        """The last ``lines`` lines of a child's log, joined by " | " ("" for an unknown child);
        also after :meth:`stop` has closed the log."""
        try:
            log = self._logs[name]
            if not log.closed:
                log.flush()
            text = (
                pathlib.Path(self.log_dir, f"{name}.log")
                .read_text(errors="replace")
                .strip()
                .splitlines()
            )
        except (OSError, KeyError):
            return ""
        return " | ".join(text[-lines:])

    def stop(self, timeout: float = 10.0) -> Dict[str, Optional[int]]:
        """SIGINT every child, wait up to ``timeout`` s, then SIGKILL; returns name -> exit status.

        A child still running after ``timeout`` is first sent SIGUSR1 (the
        executables print every thread's stack on it, see
        :mod:`~clothgrasp_ros.nodes.lifecycle`); the end of its log is kept in
        :attr:`hung_logs` for the caller's error message.
        """
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    p.send_signal(signal.SIGINT)
                except OSError:
                    pass
        deadline = time.monotonic() + timeout
        status = {}
        self.hung_logs = {}
        for name, p in self.procs.items():
            try:
                status[name] = p.wait(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                status[name] = None
        for name, p in self.procs.items():
            if status[name] is None and p.poll() is None:
                try:
                    p.send_signal(signal.SIGUSR1)
                    p.wait(timeout=2.0)  # the stacks are printed; the child goes on waiting
                except (OSError, subprocess.TimeoutExpired):
                    pass
                self.hung_logs[name] = self.log_tail(name, lines=80)
                if p.poll() is None:
                    p.kill()
                p.wait()
        for log in self._logs.values():
            log.close()
        self.exit_status = dict(status)
        return status

    def stuck_in_dds_teardown(self) -> List[str]:
        """The children the last :meth:`stop` killed while rclpy's ``destroy_node`` ran.

        A node stopped by SIGINT leaves its executor and destroys its node:
        rclpy then deletes the node's DDS participant, and Fast DDS can
        deadlock there while the other processes delete theirs at the same
        moment (its issue tracker has several such deadlocks on destruction,
        e.g. eProsima/Fast-DDS#6193).  Such a child had stopped its work
        cleanly; its stack (:attr:`hung_logs`) ends in ``destroy_node``.
        Nothing else counts: a child stuck anywhere else is not listed.
        """
        return stuck_in_dds_teardown(self.exit_status, self.hung_logs)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False


def stuck_in_dds_teardown(exit_status: dict, hung_logs: dict) -> List[str]:
    """:meth:`GraphProcesses.stuck_in_dds_teardown` of a stop's ``exit_status`` and
    ``hung_logs`` (a graph benchmark's report keeps both)."""
    return [
        name
        for name, s in exit_status.items()
        if s is None and _in_destroy_node(hung_logs.get(name, ""))
    ]


def _in_destroy_node(stacks: str) -> bool:
    """Whether a thread's innermost frame in a faulthandler dump is rclpy's
    ``Node.destroy_node`` (faulthandler prints each thread's most recent call first);
    ``stacks``: lines, or the lines :meth:`GraphProcesses.log_tail` joins with " | "."""
    lines = [line.strip() for line in stacks.replace(" | ", "\n").splitlines()]
    return any(
        "most recent call first" in head
        and "rclpy" in first
        and first.endswith(" in destroy_node")
        for head, first in zip(lines, lines[1:])
    )


def private_domain_id() -> int:
    """A ``ROS_DOMAIN_ID`` of this process among 215-231, apart from the tests' 90-199.

    0-101 and 215-232 are the IDs whose ports stay out of Linux's ephemeral range
    (https://docs.ros.org/en/jazzy/Concepts/Intermediate/About-Domain-ID.html).
    """
    return 215 + os.getpid() % 17
