"""Utilities shared by every clothgrasp_ros node.

* QoS (:mod:`.qos`): publishers RELIABLE, KEEP_LAST 5; subscriptions
  KEEP_LAST 1 with the reliability of the topic's publishers
  (:meth:`ClothgraspNode.subscribe`), overridable with the standard
  ``qos_overrides.<topic>.subscription.reliability`` parameter.
* Parameters from a compact table of :class:`ParamSpec`: declared with a
  ``ParameterDescriptor`` (description, range, read-only), checked at start-up
  and on every later ``set_parameters`` (a refused value keeps the old one and
  the reason goes back to the caller).
* :class:`ClothgraspNode`: a ``Node`` with the above, per-key throttled
  warnings for bad messages, frame counters and a ``/diagnostics`` publisher
  (REP 107).

The ``main()`` of the executables is in :mod:`.lifecycle`.
"""

from __future__ import annotations

import math
import time
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Optional

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node

from . import names
from .qos import DIAGNOSTICS_QOS, PUBLISHER_QOS, MatchedSubscription

__all__ = [
    "PUBLISHER_QOS",
    "DIAGNOSTICS_QOS",
    "ParamSpec",
    "declare_parameters",
    "make_parameter_validator",
    "check_value",
    "FrameStats",
    "ClothgraspNode",
    "NodeError",
]


class NodeError(RuntimeError):
    """A fatal, expected error (bad configuration, no input): :func:`.lifecycle.run_nodes` logs it and exits 1."""


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    Parameters
    ----------
    name : str
    default : bool, int, float, str or list
        Also fixes the parameter's type (``5`` is an integer, ``5.0`` a double).
    description : str
    range : (low, high) or (low, high, step), optional
        Inclusive bounds for int / float parameters.
    read_only : bool
        Only settable at start-up (e.g. topic names).
    choices : tuple, optional
        The allowed values.
    check : callable(value) -> str or None, optional
        Extra validation: returns the reason a value is refused, or None.
    """

    name: str
    default: Any
    description: str
    range: Optional[tuple] = None
    read_only: bool = False
    choices: Optional[tuple] = None
    check: Optional[Callable[[Any], Optional[str]]] = None

    @property
    def type(self) -> int:
        d = self.default
        if isinstance(d, bool):
            return ParameterType.PARAMETER_BOOL
        if isinstance(d, int):
            return ParameterType.PARAMETER_INTEGER
        if isinstance(d, float):
            return ParameterType.PARAMETER_DOUBLE
        if isinstance(d, str):
            return ParameterType.PARAMETER_STRING
        if isinstance(d, (list, tuple)) and d and all(isinstance(v, str) for v in d):
            return ParameterType.PARAMETER_STRING_ARRAY
        if isinstance(d, (list, tuple)) and d and all(isinstance(v, float) for v in d):
            return ParameterType.PARAMETER_DOUBLE_ARRAY
        if (
            isinstance(d, (list, tuple))
            and d
            and all(isinstance(v, int) and not isinstance(v, bool) for v in d)
        ):
            return ParameterType.PARAMETER_INTEGER_ARRAY
        raise TypeError(f"ParamSpec {self.name!r}: unsupported default {d!r}")

    def descriptor(self) -> ParameterDescriptor:
        """The ``ParameterDescriptor`` declared for this parameter."""
        desc = ParameterDescriptor(
            name=self.name, type=self.type, description=self.description, read_only=self.read_only
        )
        if self.range is not None:
            lo, hi, *step = self.range
            if self.type == ParameterType.PARAMETER_INTEGER:
                desc.integer_range = [
                    IntegerRange(
                        from_value=int(lo), to_value=int(hi), step=int(step[0]) if step else 1
                    )
                ]
            elif self.type == ParameterType.PARAMETER_DOUBLE:
                desc.floating_point_range = [
                    FloatingPointRange(
                        from_value=float(lo),
                        to_value=float(hi),
                        step=float(step[0]) if step else 0.0,
                    )
                ]
            else:
                raise TypeError(f"ParamSpec {self.name!r}: a range needs an int or float default")
        notes = []
        if self.choices is not None:
            notes.append("one of: " + ", ".join(map(str, self.choices)))
        if self.range is not None:
            notes.append(f"{self.range[0]} <= value <= {self.range[1]}")
        desc.additional_constraints = "; ".join(notes)
        return desc


_PY_TYPES = {
    ParameterType.PARAMETER_BOOL: (bool,),
    ParameterType.PARAMETER_INTEGER: (int,),
    ParameterType.PARAMETER_DOUBLE: (float,),
    ParameterType.PARAMETER_STRING: (str,),
}
_ARRAY_ITEM_TYPES = {
    ParameterType.PARAMETER_DOUBLE_ARRAY: float,
    ParameterType.PARAMETER_INTEGER_ARRAY: int,
    ParameterType.PARAMETER_STRING_ARRAY: str,
}


def check_value(spec: ParamSpec, value) -> Optional[str]:
    """The reason ``value`` is not acceptable for ``spec``, or None when it is."""
    types = _PY_TYPES.get(spec.type)
    item = _ARRAY_ITEM_TYPES.get(spec.type)
    if item is not None:
        if isinstance(value, tuple):
            value = list(value)
        if not isinstance(value, list) or not all(
            isinstance(v, item) and not isinstance(v, bool) for v in value
        ):
            return f"parameter {spec.name!r} must be a list of {item.__name__}s, got {value!r}" + (
                " (write doubles with a decimal point, e.g. [2.0, 3.0])" if item is float else ""
            )
    if types is not None:
        if not isinstance(value, types) or (
            spec.type == ParameterType.PARAMETER_INTEGER and isinstance(value, bool)
        ):
            return (
                f"parameter {spec.name!r} must be a {types[0].__name__}, got {type(value).__name__} {value!r}"
                + (
                    " (write a double with a decimal point, e.g. 5.0)"
                    if spec.type == ParameterType.PARAMETER_DOUBLE and isinstance(value, int)
                    else ""
                )
            )
    if spec.range is not None:
        lo, hi = spec.range[0], spec.range[1]
        if isinstance(value, float) and not math.isfinite(value):
            return f"parameter {spec.name!r} must be finite, got {value!r}"
        if not lo <= value <= hi:
            return f"parameter {spec.name!r} = {value!r} is out of range [{lo}, {hi}]"
    if spec.choices is not None and value not in spec.choices:
        return f"parameter {spec.name!r} = {value!r} is not one of {', '.join(map(repr, spec.choices))}"
    if spec.check is not None:
        reason = spec.check(value)
        if reason:
            return f"parameter {spec.name!r} = {value!r}: {reason}"
    return None


def declare_parameters(node: Node, specs) -> dict:
    """Declare every parameter of ``specs`` on ``node`` and return name -> value.

    Values come from the node's overrides (``--params-file``, ``-p``,
    ``parameter_overrides=``) or the spec's default.

    Raises
    ------
    NodeError
        When a start-up value is of the wrong type or refused by its spec.
    """
    values = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except rclpy.exceptions.InvalidParameterTypeException as exc:
            raise NodeError(f"parameter {spec.name!r} has the wrong type: {exc}") from None
        except rclpy.exceptions.InvalidParameterValueException as exc:
            raise NodeError(f"parameter {spec.name!r}: {exc}") from None
        reason = check_value(spec, param.value)
        if reason:
            raise NodeError(reason)
        values[spec.name] = param.value
    return values


def make_parameter_validator(specs) -> Callable:
    """An ``add_on_set_parameters_callback`` callback enforcing ``specs``.

    Parameters not in ``specs`` are left to rclpy.  The first refused value
    makes the whole ``set_parameters`` call fail with its reason; the old
    values stay.
    """
    table = {s.name: s for s in specs}

    def validate(params) -> SetParametersResult:
        for p in params:
            spec = table.get(p.name)
            if spec is None:
                continue
            reason = check_value(spec, p.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    return validate


class FrameStats:
    """Frames in / out / dropped and processing time per frame (last ``window`` frames)."""

    def __init__(self, window: int = 100):
        self.frames_in = 0
        self.frames_out = 0
        self.frames_dropped = 0
        self.last_drop_reason = ""
        self._times = deque(maxlen=window)

    def received(self):
        self.frames_in += 1

    def published(self):
        self.frames_out += 1

    def dropped(self, reason: str = ""):
        self.frames_dropped += 1
        self.last_drop_reason = reason

    def add_time(self, seconds: float):
        self._times.append(float(seconds))

    @contextmanager
    def timed(self):
        """Context manager adding the block's wall time to the processing times."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add_time(time.perf_counter() - t0)

    def summary(self) -> dict:
        """name -> value of the counters and processing times (ms)."""
        t = list(self._times)
        out = {
            "frames_in": self.frames_in,
            "frames_out": self.frames_out,
            "frames_dropped": self.frames_dropped,
        }
        if t:
            out.update(
                processing_ms_last=1e3 * t[-1],
                processing_ms_mean=1e3 * sum(t) / len(t),
                processing_ms_max=1e3 * max(t),
            )
        return out


class ClothgraspNode(Node):
    """Base of the clothgrasp nodes.

    Subclasses set ``PARAMS`` (a tuple of :class:`ParamSpec`) and may override
    :meth:`on_parameters_changed`.  ``self.params`` always holds the current
    values.  Keyword arguments go to ``rclpy.node.Node`` (``context=``,
    ``parameter_overrides=``, ``namespace=``...).

    Parameters
    ----------
    node_name : str
    diagnostics_period_s : float
        Period of the ``/diagnostics`` message; 0 disables it.
    """

    PARAMS: tuple = ()

    def __init__(self, node_name: str, diagnostics_period_s: float = 1.0, **kwargs):
        super().__init__(node_name, **kwargs)
        self.params = declare_parameters(self, self.PARAMS)
        self.add_on_set_parameters_callback(make_parameter_validator(self.PARAMS))
        self.add_post_set_parameters_callback(self._after_set)
        self.stats = FrameStats()
        self.inputs = []  # MatchedSubscription of every input topic
        self._warned = {}
        self._diag_pub = None
        if diagnostics_period_s > 0:
            self._diag_pub = self.create_publisher(
                DiagnosticArray, names.DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS
            )
            self.create_timer(diagnostics_period_s, self.publish_diagnostics)

    def _after_set(self, params):
        changed = {p.name: p.value for p in params if p.name in self.params}
        self.params.update(changed)
        if changed:
            self.on_parameters_changed(changed)

    def on_parameters_changed(self, changed: dict) -> None:
        """Hook called after accepted parameter changes (name -> new value)."""

    def subscribe(self, msg_type, topic: str, callback) -> MatchedSubscription:
        """Subscribe to an input topic: KEEP_LAST 1, reliability matching its publishers (see :mod:`.qos`)."""
        try:
            sub = MatchedSubscription(self, msg_type, topic, callback)
        except ValueError as exc:
            raise NodeError(str(exc)) from None
        self.inputs.append(sub)
        return sub

    def warn_throttled(self, key: str, message: str, period_s: float = 5.0) -> bool:
        """Log ``message`` as a warning at most once per ``period_s`` for each ``key``.

        rclpy's ``throttle_duration_sec`` throttles per call site, so every bad
        message reported through one helper would share a single throttle;
        this keeps one per reason.  Returns True when the message was logged.
        """
        now = time.monotonic()
        last = self._warned.get(key)
        if last is not None and now - last < period_s:
            return False
        self._warned[key] = now
        self.get_logger().warning(message)
        return True

    def diagnostic_status(self) -> DiagnosticStatus:
        """This node's status: OK, or WARN with the last drop reason when frames were dropped."""
        s = self.stats.summary()
        level = DiagnosticStatus.OK
        message = "ok"
        if self.stats.frames_dropped:
            level = DiagnosticStatus.WARN
            message = (
                f"{self.stats.frames_dropped} frames dropped; last: {self.stats.last_drop_reason}"[
                    :200
                ]
            )
        for sub in self.inputs:
            prefix = "" if len(self.inputs) == 1 else sub.topic.rsplit("/", 1)[-1] + "."
            s.update({prefix + k: v for k, v in sub.diagnostics().items()})
        lost = sum(sub.messages_lost for sub in self.inputs)
        if lost and level == DiagnosticStatus.OK:
            level = DiagnosticStatus.WARN
            message = f"{lost} input messages lost by the middleware"
        s.update(self.extra_diagnostics())
        values = [
            KeyValue(key=k, value=(f"{v:.3f}" if isinstance(v, float) else str(v)))
            for k, v in s.items()
        ]
        return DiagnosticStatus(
            level=level,
            name=self.get_fully_qualified_name(),
            message=message,
            hardware_id=self.get_name(),
            values=values,
        )

    def extra_diagnostics(self) -> dict:
        """More name -> value pairs for this node's diagnostic status (override)."""
        return {}

    def publish_diagnostics(self) -> None:
        if self._diag_pub is None:
            return
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostic_status()]
        self._diag_pub.publish(msg)
