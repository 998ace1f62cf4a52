"""Base of the nodes that run detector stages: config from parameters, guarded callbacks."""

from __future__ import annotations

import math
import re
import time

from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import PointCloud2

from ..perception.config import GraspDetectorConfig
from .common import ClothgraspNode
from .params import detector_config, detector_field_names

__all__ = ["DetectorNode"]


class DetectorNode(ClothgraspNode):
    """A :class:`ClothgraspNode` whose detector parameters make a :class:`GraspDetectorConfig`.

    ``self.config`` is rebuilt whenever a detector parameter is accepted at
    run time (the set-parameters callback first checks that the whole config
    is valid, so a refused change keeps the old config), and
    :meth:`on_config_changed` is called.
    """

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self._detector_names = set(detector_field_names()) & set(self.params)
        self.config: GraspDetectorConfig = detector_config(self.params)
        self.add_on_set_parameters_callback(self._check_config)
        self.frames_skipped = 0
        self._last_bucket = None

    def _check_config(self, params) -> SetParametersResult:
        changed = {p.name: p.value for p in params if p.name in self._detector_names}
        if not changed:
            return SetParametersResult(successful=True)
        try:
            detector_config(changed, base=self.config)
        except (TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def on_parameters_changed(self, changed: dict) -> None:
        det = {k: v for k, v in changed.items() if k in self._detector_names}
        if det:
            self.config = detector_config(det, base=self.config)
            self.on_config_changed(det)

    def on_config_changed(self, changed: dict) -> None:
        """Hook: detector parameters changed (``self.config`` is already the new one)."""

    # ------------------------------------------------------------------ callbacks
    def subscribe_cloud(self):
        """Subscribe ``cloud_topic``; each cloud goes to ``self.process`` through :meth:`guarded`."""
        return self.subscribe(
            PointCloud2,
            self.params["cloud_topic"],
            lambda msg: self.guarded("PointCloud2", self.process, msg),
        )

    def frame_due(self, header) -> bool:
        """Whether a frame is to be processed under the ``max_rate_hz`` parameter (if the node has one).

        With rate r > 0 the time line is cut into slots of 1 / r seconds and a
        frame is processed when its stamp falls in a later slot than the last
        processed frame's (a stamp going back, e.g. a replay restarting, starts
        again).  The decision depends on the stamps only, so keypart_node and
        wrinkle_node with the same rate pick the same frames even in separate
        processes, and grasp_node can pair them.  Skipped frames are counted
        (``frames_skipped``), not dropped.
        """
        rate = self.params.get("max_rate_hz", 0.0)
        if not rate or rate <= 0:
            return True
        t = int(header.stamp.sec) + int(header.stamp.nanosec) * 1e-9
        bucket = math.floor(t * rate)
        if (
            self._last_bucket is not None
            and self._last_bucket[0] >= bucket
            and t >= self._last_bucket[1]
        ):
            self.frames_skipped += 1
            return False
        self._last_bucket = (bucket, t)
        return True

    def extra_diagnostics(self) -> dict:
        return {"frames_skipped": self.frames_skipped} if "max_rate_hz" in self.params else {}

    def guarded(self, kind: str, fn, msg) -> bool:
        """Run ``fn(msg)``; a bad message or a failure is logged (throttled), counted and dropped.

        ``ValueError``/``TypeError`` (what the adapters raise on a malformed
        message) count as a bad message; any other exception as a processing
        failure.  Either way the node keeps running and the next message is
        processed.  The processing time of successful calls goes to
        ``/diagnostics``.  Returns True on success.
        """
        t0 = time.perf_counter()
        try:
            fn(msg)
        except (ValueError, TypeError) as exc:
            self._drop(kind, "bad", exc)
            return False
        except Exception as exc:  # noqa: BLE001 - a perception failure must not kill the node
            self._drop(kind, "failed", exc)
            return False
        self.stats.add_time(time.perf_counter() - t0)
        return True

    def _drop(self, kind, what, exc):
        reason = (
            f"{what} {kind}: {type(exc).__name__}: {exc}"
            if what == "failed"
            else f"bad {kind}: {exc}"
        )
        self.stats.dropped(reason)
        # one throttle per kind of reason (numbers stripped), so different faults each get logged
        key = f"{kind}:{what}:{type(exc).__name__}:{re.sub(r'[0-9]+', '#', str(exc))[:80]}"
        self.warn_throttled(key, f"dropped a frame ({reason})")
