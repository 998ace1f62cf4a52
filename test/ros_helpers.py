"""Helpers of the tests that start rclpy: a private Context per test, a spin with a deadline, a child's environment."""

import os
import pathlib
import time
import warnings

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture
def ctx():
    """A private rclpy Context, initialised for one test and shut down after it."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


def child_env() -> dict:
    """The environment of a node process started by a test: loopback only, this checkout first on PYTHONPATH.

    Its ROS_DOMAIN_ID is this test process's own (set in conftest).
    """
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def spin_until(executor, condition, timeout=30.0, step=0.02):
    """``spin_once`` until ``condition()`` holds or ``timeout`` seconds pass; returns whether it held."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=step)
        if condition():
            return True
    return False


def only_dds_teardown_hangs(exit_status, hung_logs):
    """The children of a stop that hung in Fast DDS's participant deletion
    (:func:`~clothgrasp_ros.benchmark.processes.stuck_in_dds_teardown`) when every other child
    exited 0, else []: a graph test runs such a stop's graph once more."""
    from clothgrasp_ros.benchmark.processes import stuck_in_dds_teardown

    stuck = stuck_in_dds_teardown(exit_status, hung_logs)
    others_clean = all(s == 0 for n, s in exit_status.items() if n not in stuck)
    return stuck if others_clean else []


class DdsTeardownHang(AssertionError):
    """The run passed, but a node stopped cleanly and then hung in rclpy's ``destroy_node``
    (:func:`only_dds_teardown_hangs`)."""


def check_clean_exit(exit_status, hung_logs, nodes, passed):
    """After a graph's stop: every node in ``nodes`` exited 0, else an AssertionError naming the
    hung children's stacks; a run that ``passed`` and whose exit only Fast DDS teardown hangs
    spoiled (:func:`only_dds_teardown_hangs`) raises :class:`DdsTeardownHang` instead (for
    :func:`once_more_after_dds_teardown_hang`)."""
    stuck = only_dds_teardown_hangs(exit_status, hung_logs)
    if passed and stuck:
        raise DdsTeardownHang(f"{stuck} stuck in destroy_node: {hung_logs}")
    assert exit_status == {n: 0 for n in nodes}, (exit_status, hung_logs)


def once_more_after_dds_teardown_hang(run):
    """``run()``, and once more when it raised :class:`DdsTeardownHang`.

    A graph run that passed but whose teardown hung in Fast DDS's participant deletion (a
    deadlock of the middleware when the processes stop together;
    :meth:`~clothgrasp_ros.benchmark.processes.GraphProcesses.stuck_in_dds_teardown`) is run
    once more, with a warning: a second such hang, or any other failure, fails the test.
    """
    try:
        return run()
    except DdsTeardownHang as exc:
        warnings.warn(f"the graph is run once more: {exc}", stacklevel=2)
        return run()
