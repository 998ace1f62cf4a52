"""nodes.qos: subscriptions take the reliability of their publishers, overrides fix it, losses are counted."""

import time

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSCompatibility, QoSProfile, ReliabilityPolicy, qos_check_compatible  # noqa: E402
from ros_helpers import ctx, spin_until  # noqa: E402,F401  (fixture)
from std_msgs.msg import String  # noqa: E402

from clothgrasp_ros.nodes.common import ClothgraspNode, NodeError  # noqa: E402
from clothgrasp_ros.nodes.params import known_node_specs  # noqa: E402
from clothgrasp_ros.nodes.qos import (
    LOST_MESSAGES_REMEDY,
    PUBLISHER_QOS,
    matching_reliability,
    reliability_parameter,
    subscriber_qos,
)
from clothgrasp_ros.nodes.ros_args import check_ros_args  # noqa: E402

pytestmark = pytest.mark.ros

BE = ReliabilityPolicy.BEST_EFFORT
REL = ReliabilityPolicy.RELIABLE
TOPIC = "/qos_test/in"


def _profile(rel):
    return QoSProfile(depth=5, reliability=rel)


def test_matching_reliability_rule():
    assert (
        matching_reliability([], REL) == REL and matching_reliability([], BE) == BE
    )  # no publisher: keep
    assert matching_reliability([_profile(REL), _profile(REL)], BE) == REL
    assert matching_reliability([_profile(REL), _profile(BE)], REL) == BE
    assert matching_reliability([_profile(BE)], REL) == BE
    # what the rule is for: the chosen subscriber is compatible with every publisher
    for pubs in ([REL], [BE], [REL, BE]):
        sub = subscriber_qos(matching_reliability([_profile(p) for p in pubs], REL))
        assert sub.depth == 1
        assert all(qos_check_compatible(_profile(p), sub)[0] == QoSCompatibility.OK for p in pubs)
    # and a reliable subscriber would miss a best-effort publisher
    assert qos_check_compatible(_profile(BE), subscriber_qos(REL))[0] == QoSCompatibility.ERROR
    assert PUBLISHER_QOS.reliability == REL


class Listener(ClothgraspNode):
    def __init__(self, **kw):
        super().__init__("qos_listener", diagnostics_period_s=0.0, **kw)
        self.got = []
        self.input = self.subscribe(String, TOPIC, lambda m: self.got.append(m.data))


def _talker(context, rel):
    node = rclpy.create_node("qos_talker", context=context)
    return node, node.create_publisher(String, TOPIC, _profile(rel))


def _receives(ex, listener, pub, text, timeout=10.0):
    def cond():
        pub.publish(String(data=text))
        return text in listener.got

    return spin_until(ex, cond, timeout=timeout, step=0.05)


def test_subscription_follows_publishers(ctx):
    listener = Listener(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(listener)
    assert (
        listener.input.reliability == REL and not listener.input.fixed
    )  # no publisher yet: reliable
    talker, pub = _talker(ctx, BE)  # a camera driver with the sensor-data profile
    ex.add_node(talker)
    try:
        assert spin_until(ex, lambda: listener.input.reliability == BE, timeout=10)
        assert _receives(ex, listener, pub, "best effort")
        assert listener.input.changes == 1
        # the best-effort publisher goes, a reliable one comes: back to reliable
        talker.destroy_publisher(pub)
        pub = talker.create_publisher(String, TOPIC, _profile(REL))
        assert spin_until(ex, lambda: listener.input.reliability == REL, timeout=10)
        assert _receives(ex, listener, pub, "reliable")
        assert listener.input.changes == 2
        assert listener.input.subscription.qos_profile.depth == 1
        assert (
            len([s for s in listener.subscriptions if s.topic_name == TOPIC]) == 1
        )  # the old one destroyed
        d = {v.key: v.value for v in listener.diagnostic_status().values}
        assert d["reliability"] == "reliable" and d["messages_lost"] == "0"
    finally:
        ex.shutdown()
        talker.destroy_node()
        listener.destroy_node()


def test_override_parameter_fixes_reliability(ctx):
    name = reliability_parameter(TOPIC)
    listener = Listener(context=ctx, parameter_overrides=[Parameter(name, value="best_effort")])
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(listener)
    talker, pub = _talker(ctx, REL)
    ex.add_node(talker)
    try:
        assert listener.input.fixed and listener.input.reliability == BE
        assert _receives(
            ex, listener, pub, "fixed"
        )  # a best-effort reader still hears a reliable writer
        assert listener.input.changes == 0 and listener.input.reliability == BE
        assert listener.get_parameter(name).value == "best_effort"
        assert listener.describe_parameter(name).read_only
        d = {v.key: v.value for v in listener.diagnostic_status().values}
        assert d["reliability"] == "best_effort (fixed)"
    finally:
        ex.shutdown()
        talker.destroy_node()
        listener.destroy_node()
    # the history / depth overrides of rclpy's QoSOverridingOptions apply as well
    depth = Listener(
        context=ctx,
        parameter_overrides=[Parameter(f"qos_overrides.{TOPIC}.subscription.depth", value=3)],
    )
    try:
        assert depth.input.subscription.qos_profile.depth == 3
    finally:
        depth.destroy_node()
    with pytest.raises(
        NodeError, match="reliability.*'sometimes' is not one of auto, reliable, best_effort"
    ):
        Listener(context=ctx, parameter_overrides=[Parameter(name, value="sometimes")])


def _lost_info(total, change):
    # rclpy's QoSMessageLostInfo (rmw_message_lost_status_t) has read-only fields: one like it
    from types import SimpleNamespace

    return SimpleNamespace(total_count=total, total_count_change=change)


def test_lost_messages_counted_and_warned_once(ctx, monkeypatch):
    listener = Listener(context=ctx)
    warnings = []
    monkeypatch.setattr(
        listener,
        "get_logger",
        lambda: type(
            "L",
            (),
            {"warning": staticmethod(warnings.append), "info": staticmethod(lambda m: None)},
        )(),
    )
    try:
        assert listener.diagnostic_status().level == DiagnosticStatus.OK
        lost = listener.input._on_lost  # what the middleware's message-lost event calls
        lost(_lost_info(3, 3))
        lost(_lost_info(5, 2))
        assert listener.input.messages_lost == 5
        status = listener.diagnostic_status()
        assert status.level == DiagnosticStatus.WARN and "5 input messages lost" in status.message
        assert {v.key: v.value for v in status.values}["messages_lost"] == "5"
        assert len(warnings) == 1 and TOPIC in warnings[0] and LOST_MESSAGES_REMEDY in warnings[0]
    finally:
        listener.destroy_node()


def test_command_line_accepts_qos_overrides(tmp_path):
    specs = known_node_specs()
    name = reliability_parameter("/camera/depth_registered/points")
    check_ros_args(
        ["x", "--ros-args", "-p", f"{name}:=reliable"],
        {"keypart_node": specs["keypart_node"]},
        specs,
    )
    nested = tmp_path / "qos.yaml"
    nested.write_text(
        "keypart_node:\n  ros__parameters:\n    qos_overrides:\n      /camera/depth_registered/points:\n"
        "        subscription:\n          reliability: best_effort\n"
    )
    check_ros_args(
        ["x", "--ros-args", "--params-file", str(nested)],
        {"keypart_node": specs["keypart_node"]},
        specs,
    )
    with pytest.raises(NodeError, match="unknown parameter 'qos_override'"):
        check_ros_args(
            ["x", "--ros-args", "-p", "qos_override:=x"],
            {"keypart_node": specs["keypart_node"]},
            specs,
        )


def test_reliable_subscription_keeps_only_the_newest(ctx):
    """A node that was busy gets the newest message, not a queue of old ones (reliable, depth 1)."""
    listener = Listener(context=ctx)
    talker, pub = _talker(ctx, REL)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(listener)
    ex.add_node(talker)
    try:
        assert _receives(ex, listener, pub, "hello")  # matched
        listener.got.clear()
        for i in range(10):  # while the listener does not spin (busy with a frame)
            pub.publish(String(data=str(i)))
        time.sleep(0.5)  # all ten delivered to the reader's history, which keeps one
        assert spin_until(ex, lambda: listener.got, timeout=5)
        spin_until(ex, lambda: False, timeout=0.5)
        assert listener.got == ["9"]
    finally:
        ex.shutdown()
        talker.destroy_node()
        listener.destroy_node()
