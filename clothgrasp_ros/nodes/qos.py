"""QoS of the clothgrasp nodes, and subscriptions that match the publishers' reliability.

* :data:`PUBLISHER_QOS`: RELIABLE, KEEP_LAST 5, VOLATILE (every output).
* :data:`DIAGNOSTICS_QOS`: RELIABLE, KEEP_LAST 10 (``/diagnostics``).
* :class:`MatchedSubscription`: KEEP_LAST 1 (a slow node takes the newest
  frame, never a queue of old ones) with the reliability of the topic's
  publishers, as ``rosbag2`` and ``ros2 topic echo`` choose it: RELIABLE when
  every publisher is reliable, BEST_EFFORT when one is best effort.

Not always BEST_EFFORT (REP 2003's subscriber profile, which matches every
publisher): a best-effort reader loses a whole cloud when one of its many UDP
fragments is lost, a reliable one gets it sent again; see
https://docs.ros.org/en/jazzy/Concepts/Intermediate/About-Quality-of-Service-Settings.html.

The choice is made again whenever the topic's publishers change (the ROS
graph is looked at twice a second), and can be fixed with ROS 2's standard
override parameter (declared read-only, set at start-up; see
https://docs.ros.org/en/jazzy/How-To-Guides/Overriding-QoS-Policies-For-Recording-And-Playback.html)::

    qos_overrides./camera/depth_registered/points.subscription.reliability: reliable | best_effort
    | auto

``auto`` (the default) is the matching above.  The ``history`` and ``depth``
overrides of rclpy's :class:`~rclpy.qos_overriding_options.QoSOverridingOptions`
are honoured too.  Messages the middleware reports lost (rclpy's
*message lost* event) are counted for ``/diagnostics`` and warned about once,
with the remedy.
"""

from __future__ import annotations

from typing import Callable

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSPolicyKind,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.qos_overriding_options import QoSOverridingOptions

__all__ = [
    "PUBLISHER_QOS",
    "DIAGNOSTICS_QOS",
    "subscriber_qos",
    "RELIABILITY_CHOICES",
    "reliability_parameter",
    "matching_reliability",
    "MatchedSubscription",
    "LOST_MESSAGES_REMEDY",
]


def _keep_last(reliability: ReliabilityPolicy, depth: int) -> QoSProfile:
    return QoSProfile(
        reliability=reliability,
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        durability=DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.AUTOMATIC,
    )


PUBLISHER_QOS = _keep_last(ReliabilityPolicy.RELIABLE, 5)
DIAGNOSTICS_QOS = _keep_last(ReliabilityPolicy.RELIABLE, 10)

#: Values of the ``qos_overrides.<topic>.subscription.reliability`` parameter.
RELIABILITY_CHOICES = ("auto", "reliable", "best_effort")

#: What the lost-messages warning tells the user to do.
LOST_MESSAGES_REMEDY = (
    "a best-effort subscription loses a whole cloud when one UDP fragment is lost: make the "
    "camera driver publish RELIABLE, or use the shared-memory Fast DDS profile "
    "(config/fastdds_large_messages.xml, exported in every process as "
    "FASTDDS_DEFAULT_PROFILES_FILE)"
)


def subscriber_qos(
    reliability: ReliabilityPolicy = ReliabilityPolicy.RELIABLE, depth: int = 1
) -> QoSProfile:
    """KEEP_LAST ``depth`` (1: stale frames dropped, never queued), VOLATILE, the given reliability."""
    return _keep_last(reliability, depth)


def reliability_parameter(topic: str) -> str:
    """The standard override parameter of a subscription's reliability (``topic`` fully resolved)."""
    return f"qos_overrides.{topic}.subscription.reliability"


def matching_reliability(publisher_profiles, current: ReliabilityPolicy) -> ReliabilityPolicy:
    """The reliability that receives from every publisher, preferring RELIABLE (what rosbag2 does).

    Parameters
    ----------
    publisher_profiles : iterable of QoSProfile
        The QoS of the topic's publishers (``Node.get_publishers_info_by_topic``).
    current : ReliabilityPolicy
        Kept when there is no publisher, so a subscription does not flip
        while its publisher restarts.

    Returns
    -------
    ReliabilityPolicy
        BEST_EFFORT when any publisher is best effort (a reliable reader
        does not match it), else RELIABLE; ``current`` when there is none.
    """
    profiles = list(publisher_profiles)
    if not profiles:
        return current
    if any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in profiles):
        return ReliabilityPolicy.BEST_EFFORT
    return ReliabilityPolicy.RELIABLE


class MatchedSubscription:
    """A KEEP_LAST 1 subscription whose reliability follows the topic's publishers.

    Parameters
    ----------
    node : rclpy.node.Node
        Needs ``warn_throttled(key, message)`` (a :class:`~.common.ClothgraspNode`)
        for the lost-messages warning, else ``get_logger().warning`` is used.
    msg_type : type
    topic : str
        As given to ``create_subscription`` (remapped and expanded like it).
    callback : callable(msg)
    check_period_s : float
        How often the graph is looked at for publishers that came or went.

    Attributes
    ----------
    reliability : ReliabilityPolicy
        Of the current subscription.
    fixed : bool
        The override parameter fixed it (no matching).
    messages_lost : int
        Total the middleware reported lost (message-lost event).
    changes : int
        How often the subscription was made again with another reliability.
    """

    def __init__(
        self, node, msg_type, topic: str, callback: Callable, check_period_s: float = 0.5
    ):
        self._node = node
        self._msg_type = msg_type
        self._callback = callback
        self.topic = node.resolve_topic_name(topic)
        name = reliability_parameter(self.topic)
        if node.has_parameter(name):
            value = node.get_parameter(name).value
        else:
            value = node.declare_parameter(
                name,
                "auto",
                ParameterDescriptor(
                    name=name,
                    read_only=True,
                    description=f"Reliability of the subscription to {self.topic}: auto (match the publishers: "
                    "reliable unless one is best effort), reliable or best_effort",
                    additional_constraints="one of: " + ", ".join(RELIABILITY_CHOICES),
                ),
            ).value
        value = str(value).lower()
        if value not in RELIABILITY_CHOICES:
            raise ValueError(
                f"parameter {name!r} = {value!r} is not one of {', '.join(RELIABILITY_CHOICES)}"
            )
        self.fixed = value != "auto"
        self.reliability = (
            ReliabilityPolicy.BEST_EFFORT if value == "best_effort" else ReliabilityPolicy.RELIABLE
        )
        self.messages_lost = 0
        self.changes = 0
        self._lost_warned = False
        self.subscription = None
        if not self.fixed:
            self.reliability = matching_reliability(self._publisher_profiles(), self.reliability)
        self._subscribe()
        self._timer = None if self.fixed else node.create_timer(check_period_s, self.update)

    @property
    def topic_name(self) -> str:
        """The fully resolved topic (as ``Subscription.topic_name``)."""
        return self.topic

    # ------------------------------------------------------------------ graph
    def _publisher_profiles(self):
        return [info.qos_profile for info in self._node.get_publishers_info_by_topic(self.topic)]

    def _subscribe(self):
        events = SubscriptionEventCallbacks(
            message_lost=self._on_lost, incompatible_qos=self._on_incompatible
        )
        self.subscription = self._node.create_subscription(
            self._msg_type,
            self.topic,
            self._callback,
            subscriber_qos(self.reliability),
            event_callbacks=events,
            qos_overriding_options=QoSOverridingOptions(
                [QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH]
            ),
        )

    def update(self) -> bool:
        """Make the subscription again when the publishers need another reliability; returns whether it did."""
        if self.fixed:
            return False
        want = matching_reliability(self._publisher_profiles(), self.reliability)
        if want == self.reliability:
            return False
        old = self.subscription
        self.reliability = want
        self._subscribe()  # the new one first: no moment without a subscription
        self._node.destroy_subscription(old)
        self.changes += 1
        self._node.get_logger().info(
            f"{self.topic}: subscription now {want.name} (matching its publishers)"
        )
        return True

    # ------------------------------------------------------------------ events
    def _on_incompatible(self, info) -> None:
        # In auto mode a best-effort publisher that does not match the reliable reader
        # is seen by the next update(), which switches; a fixed reliability stays.
        if self.fixed:
            self._warn(
                "incompatible",
                f"{self.topic}: a publisher's QoS is incompatible with the fixed "
                f"{self.reliability.name} subscription (policy {getattr(info, 'last_policy_kind', '?')}); "
                f"set {reliability_parameter(self.topic)} to auto",
            )

    def _on_lost(self, info) -> None:
        # total_count is per reader and starts again when update() makes a new one: add the changes
        self.messages_lost += int(info.total_count_change)
        if not self._lost_warned and self.messages_lost > 0:
            self._lost_warned = True
            self._node.get_logger().warning(
                f"{self.topic}: {self.messages_lost} message(s) lost by the middleware "
                f"({self.reliability.name} subscription); {LOST_MESSAGES_REMEDY}"
            )

    def _warn(self, key: str, message: str) -> None:
        warn = getattr(self._node, "warn_throttled", None)
        if warn is not None:
            warn(f"qos:{self.topic}:{key}", message)
        else:
            self._node.get_logger().warning(message)

    def diagnostics(self) -> dict:
        """name -> value for ``/diagnostics`` (reliability in use, messages lost)."""
        return {
            "reliability": self.reliability.name.lower() + (" (fixed)" if self.fixed else ""),
            "messages_lost": self.messages_lost,
        }

    def destroy(self) -> None:
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
        if self.subscription is not None:
            self._node.destroy_subscription(self.subscription)
            self.subscription = None
