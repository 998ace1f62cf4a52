"""nodes.common and nodes.lifecycle: parameter specs, throttled warnings, diagnostics, run_node."""

import time

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_helpers import ctx  # noqa: E402,F401  (fixture)

from clothgrasp_ros.nodes.common import ClothgraspNode, NodeError, ParamSpec, check_value  # noqa: E402
from clothgrasp_ros.nodes.lifecycle import run_node  # noqa: E402

pytestmark = pytest.mark.ros


SPECS = (
    ParamSpec("radius", 3, "window radius in pixels", range=(1, 50)),
    ParamSpec("sigma", 1.5, "scale in pixels", range=(0.1, 10.0)),
    ParamSpec("method", "snake", "contour method", choices=("snake", "threshold")),
    ParamSpec("enabled", True, "on/off"),
    ParamSpec("topic", "/in", "input topic", read_only=True),
    ParamSpec("odd", 3, "an odd number", check=lambda v: None if v % 2 else "must be odd"),
)


class Demo(ClothgraspNode):
    PARAMS = SPECS

    def __init__(self, **kw):
        self.changes = []
        super().__init__("demo", diagnostics_period_s=0.05, **kw)

    def on_parameters_changed(self, changed):
        self.changes.append(changed)


def test_check_value():
    radius, sigma, method, enabled = SPECS[:4]
    assert check_value(radius, 3) is None and check_value(radius, 50) is None
    assert "out of range" in check_value(radius, 51)
    assert "must be a int" in check_value(radius, 2.0) and "must be a int" in check_value(
        radius, True
    )
    assert "decimal point" in check_value(sigma, 2)
    assert "finite" in check_value(sigma, float("nan"))
    assert "not one of" in check_value(method, "grabcut")
    assert "must be a bool" in check_value(enabled, 1)
    assert "must be odd" in check_value(SPECS[5], 4)


def test_declared_and_validated(ctx):
    node = Demo(context=ctx, parameter_overrides=[Parameter("sigma", value=2.5)])
    try:
        assert node.params == {
            "radius": 3,
            "sigma": 2.5,
            "method": "snake",
            "enabled": True,
            "topic": "/in",
            "odd": 3,
        }
        d = node.describe_parameter("radius")
        assert d.description == "window radius in pixels" and d.integer_range[0].to_value == 50
        assert node.describe_parameter("sigma").floating_point_range[0].from_value == 0.1
        assert "snake" in node.describe_parameter("method").additional_constraints
        assert node.describe_parameter("topic").read_only
        for bad in (
            Parameter("radius", value=0),
            Parameter("radius", value="x"),
            Parameter("method", value="a"),
            Parameter("odd", value=4),
            Parameter("topic", value="/other"),
            Parameter("sigma", value=20.0),
        ):
            (r,) = node.set_parameters([bad])
            assert not r.successful and r.reason, bad.name
        assert (
            node.get_parameter("radius").value == 3
            and node.params["odd"] == 3
            and node.changes == []
        )
        (r,) = node.set_parameters([Parameter("radius", value=7)])
        assert r.successful and node.params["radius"] == 7 and node.changes == [{"radius": 7}]
    finally:
        node.destroy_node()
    with pytest.raises(NodeError, match="method"):
        Demo(context=ctx, parameter_overrides=[Parameter("method", value="grabcut")])
    with pytest.raises(NodeError, match="radius"):
        Demo(context=ctx, parameter_overrides=[Parameter("radius", value=99)])


def test_warn_throttled_per_key(ctx):
    node = Demo(context=ctx)
    try:
        assert node.warn_throttled("bad_cloud", "bad cloud", period_s=60)
        assert not node.warn_throttled("bad_cloud", "bad cloud again", period_s=60)
        assert node.warn_throttled("bad_mask", "bad mask", period_s=60)
        assert node.warn_throttled("bad_cloud", "now", period_s=0.0)
    finally:
        node.destroy_node()


def test_diagnostics_published(ctx):
    node = Demo(context=ctx)
    probe = rclpy.create_node("diag_probe", context=ctx)
    got = []
    probe.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: got.append(m) if m.status and m.status[0].name == "/demo" else None,
        10,
    )
    node.stats.received()
    node.stats.received()
    node.stats.published()
    node.stats.add_time(0.004)
    node.stats.dropped("empty cloud")
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(probe)
    try:
        deadline = time.monotonic() + 20
        while not got and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert got
        (status,) = got[-1].status
        values = {kv.key: kv.value for kv in status.values}
        assert (
            status.name == "/demo"
            and status.level == DiagnosticStatus.WARN
            and "empty cloud" in status.message
        )
        assert (
            values["frames_in"] == "2"
            and values["frames_out"] == "1"
            and values["frames_dropped"] == "1"
        )
        assert values["processing_ms_last"] == "4.000"
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()


class Broken(ClothgraspNode):
    def __init__(self, **kw):
        super().__init__("broken", **kw)
        raise NodeError("no input at all")


class Interrupted(ClothgraspNode):
    def __init__(self, **kw):
        super().__init__("interrupted", **kw)
        self.create_timer(0.01, self._stop)

    def _stop(self):
        raise KeyboardInterrupt


def test_run_node_exit_codes():
    assert run_node(Broken, args=["test"]) == 1
    assert run_node(Interrupted, args=["test"]) == 0
    assert not rclpy.ok()  # cleaned up
