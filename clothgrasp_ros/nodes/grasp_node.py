"""grasp_node: the two grasp points from the key-part mask and the wrinkle candidates.

Subscribes (depth 1, reliability matching the publishers')

* ``clothgrasp/keypart/mask`` Image mono8 (label-coded, from keypart_node),
* ``clothgrasp/wrinkles/candidates`` PointCloud2 ``u v x y z nx ny nz score``
  (from wrinkle_node),
* ``clothgrasp/keypart/contour`` PolygonStamped (optional, from
  keypart_node; only drawn),
* ``clothgrasp/garment/mask`` Image mono8 (the garment's outline, from
  keypart_node): the grasp points are kept on it, ``grasp_margin_px``
  inside, as ``clothgrasp detect`` does.  While a node publishes it, a frame
  waits for it as well; with no publisher (an older keypart_node) the pair
  goes without it.

and pairs the mask and the candidates of one frame by their EXACT header
(stamp and frame_id) in a cache of at most ``cache_size`` frames.  A frame
still unpaired ``pair_timeout_s`` after its first half arrived is dropped and
counted (``pairs_expired`` on /diagnostics); when the cache is full the
oldest frame is dropped (``pairs_evicted``); a half arriving for a frame
that was already dropped or published is counted (``late_inputs``) and
ignored.  A pair runs :func:`~clothgrasp_ros.perception.grasp.select_grasps`
(the paper's Algorithm 2 for necks, 3 for the waist; the offline
``clothgrasp detect`` calls the same function on the same data) and publishes,
with the mask's header (RELIABLE):

* ``clothgrasp/grasp_points`` geometry_msgs/PoseArray: two poses, position
  the candidate's point (metres, camera frame), z axis along the surface
  normal into the cloth (x axis the camera's x made orthogonal to it); no
  pose on no detection.
* ``clothgrasp/markers`` visualization_msgs/MarkerArray: a DELETEALL first
  (each frame replaces the last), then the grasp points as spheres
  (ns ``grasp_points``), their approach arrows ending at the point along the
  pose's z axis (ns ``approach``), the key-part contour as a closed line
  strip (ns ``keypart_contour``) and the label as text (ns ``label``).

The contour needs 3D points, which grasp_node cannot make without the cloud,
so it comes from keypart_node's PolygonStamped of the same header: when it
arrived before the pair it is drawn at once; when it arrives after, the
markers of the last published frame are sent again with it.  The PoseArray
never waits for the contour.

Run::

    grasp_node --ros-args --params-file config/clothgrasp.yaml -p pair_timeout_s:=1.0
"""

from __future__ import annotations

import sys
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from geometry_msgs.msg import PolygonStamped, PoseArray
from sensor_msgs.msg import Image, PointCloud2
from visualization_msgs.msg import MarkerArray

import msg_adapters

from ..perception import labels as L
from ..perception.grasp.select import select_grasps
from ..perception.results import GraspResult
from . import names as N
from ._base import DetectorNode
from .common import PUBLISHER_QOS
from .lifecycle import run_node
from .params import GRASP_PARAMS
from .wrinkle_node import CANDIDATE_FIELDS

__all__ = ["GraspNode", "decode_mask", "decode_candidates", "grasp_markers", "main"]

LABEL_RGBA = {
    L.NECK_SHIRT: (1.0, 0.25, 0.25, 1.0),
    L.NECK_TSHIRT: (0.25, 1.0, 0.25, 1.0),
    L.WAIST: (0.25, 0.6, 1.0, 1.0),
}
APPROACH_M = 0.08  # length of the approach arrows (m)


def _mono8(msg: Image, what: str) -> np.ndarray:
    """The (H, W) uint8 array of a mono8 Image; ValueError naming ``what`` otherwise."""
    if msg.encoding not in ("mono8", "8UC1"):
        raise ValueError(f"{what} must be mono8, got encoding {msg.encoding!r}")
    return msg_adapters.image_to_array(msg)


def decode_mask(msg: Image) -> np.ndarray:
    """(H, W) uint8 label-coded mask of a ``clothgrasp/keypart/mask`` message.

    Raises
    ------
    ValueError
        Not mono8, malformed, or a value that is no label code (or two codes).
    """
    mask = _mono8(msg, "key-part mask")
    codes = np.unique(mask)
    bad = [int(c) for c in codes if int(c) not in L.CODE_LABELS]
    if bad:
        raise ValueError(f"key-part mask holds values {bad} that are no label code (0-3)")
    if np.count_nonzero(codes) > 1:
        raise ValueError(f"key-part mask holds several labels {[int(c) for c in codes if c]}")
    return mask


def decode_garment(msg: Image) -> np.ndarray:
    """(H, W) bool garment outline of a ``clothgrasp/garment/mask`` message (mono8, 0 / 255).

    Raises
    ------
    ValueError
        Not mono8, malformed, or a value other than 0 and 255.
    """
    mask = _mono8(msg, "garment mask")
    bad = [int(c) for c in np.unique(mask) if int(c) not in (0, 255)]
    if bad:
        raise ValueError(f"garment mask holds values {bad[:5]} (expected 0 and 255)")
    return mask > 0


def decode_candidates(msg: PointCloud2, shape) -> dict:
    """Arrays of a ``clothgrasp/wrinkles/candidates`` message: rc (N, 2) int, scores, xyz, normals.

    Raises
    ------
    ValueError
        A missing field, a malformed message, a non-finite value or a pixel
        outside the ``shape`` (H, W) of the mask.
    """
    f = msg_adapters.read_fields(msg, CANDIDATE_FIELDS, dtype=np.float32)
    f = {k: v.reshape(-1) for k, v in f.items()}
    stack = np.stack([f[k] for k in CANDIDATE_FIELDS], axis=1)
    if not np.isfinite(stack).all():
        raise ValueError("wrinkle candidates hold NaN or inf")
    rc = np.stack([np.rint(f["v"]), np.rint(f["u"])], axis=1).astype(np.int64)
    h, w = shape
    if len(rc) and ((rc < 0).any() or (rc[:, 0] >= h).any() or (rc[:, 1] >= w).any()):
        raise ValueError(f"wrinkle candidates have pixels outside the {w} x {h} mask")
    return {
        "rc": rc,
        "scores": f["score"],
        "xyz": np.stack([f["x"], f["y"], f["z"]], axis=1),
        "normals": np.stack([f["nx"], f["ny"], f["nz"]], axis=1),
    }


def grasp_markers(header, label: Optional[str], grasp: GraspResult, contour=None) -> MarkerArray:
    """The ``clothgrasp/markers`` MarkerArray of one frame (see the module docstring).

    Parameters
    ----------
    header : std_msgs.msg.Header
    label : str or None
    grasp : GraspResult
        Positions (k, 3) metres and normals (k, 3) toward the camera.
    contour : (M, 3) array, optional
        The key part's contour points (metres).
    """
    markers = []
    colour = LABEL_RGBA.get(label, (1.0, 1.0, 0.0, 1.0))
    pts = np.asarray(grasp.xyz, np.float64).reshape(-1, 3)
    nrm = np.asarray(grasp.normals, np.float64).reshape(-1, 3)
    for i, (p, n) in enumerate(zip(pts, nrm)):
        markers.append(
            msg_adapters.sphere_marker(header, "grasp_points", i, p, diameter=0.02, color=colour)
        )
        unit = n / max(np.linalg.norm(n), 1e-12)
        # the gripper comes from the camera side (along +n) and ends at the point (pose z = -n)
        markers.append(
            msg_adapters.arrow_marker(
                header,
                "approach",
                i,
                p + APPROACH_M * unit,
                p,
                shaft_diameter=0.006,
                color=(1.0, 1.0, 0.0, 1.0),
            )
        )
    c = np.zeros((0, 3)) if contour is None else np.asarray(contour, np.float64).reshape(-1, 3)
    if len(c) >= 2:
        markers.append(
            msg_adapters.line_strip_marker(
                header, "keypart_contour", 0, c, width=0.004, color=colour, closed=True
            )
        )
    if label is not None:
        anchor = c.mean(0) if len(c) else (pts.mean(0) if len(pts) else None)
        if anchor is not None:
            # a little toward the camera (optical frame: -z) so it is not hidden in the cloth
            markers.append(
                msg_adapters.text_marker(
                    header,
                    "label",
                    0,
                    anchor + [0.0, -0.04, -0.03],
                    label,
                    height=0.03,
                    color=(1.0, 1.0, 1.0, 1.0),
                )
            )
    return msg_adapters.make_marker_array(markers, header=header, delete_all=True)


@dataclass
class _Frame:
    t_first: float
    mask: Optional[Image] = None
    candidates: Optional[PointCloud2] = None
    contour: Optional[PolygonStamped] = None
    garment: Optional[np.ndarray] = None
    extra: dict = field(default_factory=dict)


class GraspNode(DetectorNode):
    """Pairs the mask and the candidates by stamp and selects the grasp (see the module docstring).

    Parameters
    ----------
    clock : callable, optional
        Monotonic seconds for the pairing timeout (tests pass a fake one);
        default ``time.monotonic``.
    **kwargs
        Passed to ``rclpy.node.Node`` (``context=``, ``parameter_overrides=``...).
    """

    NODE_NAME = N.GRASP_NODE
    PARAMS = GRASP_PARAMS

    def __init__(self, clock=None, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self._now = clock or time.monotonic
        self._cache: "OrderedDict[tuple, _Frame]" = OrderedDict()
        self._finished = deque(maxlen=256)  # keys published or dropped: late halves are recognised
        self._finished_set = set()
        self.counts = {
            "masks_in": 0,
            "candidates_in": 0,
            "contours_in": 0,
            "garments_in": 0,
            "pairs": 0,
            "pairs_expired": 0,
            "pairs_evicted": 0,
            "late_inputs": 0,
        }
        self.last = None  # (key, label, GraspResult, header) of the last published frame
        self._pub_poses = self.create_publisher(PoseArray, N.POSES_TOPIC, PUBLISHER_QOS)
        self._pub_markers = self.create_publisher(MarkerArray, N.MARKERS_TOPIC, PUBLISHER_QOS)
        self.subscribe(Image, N.MASK_TOPIC, lambda m: self.guarded("mask Image", self.on_mask, m))
        self.subscribe(
            PointCloud2,
            N.CANDIDATES_TOPIC,
            lambda m: self.guarded("candidates PointCloud2", self.on_candidates, m),
        )
        self.subscribe(
            PolygonStamped,
            N.CONTOUR_TOPIC,
            lambda m: self.guarded("contour PolygonStamped", self.on_contour, m),
        )
        self.subscribe(
            Image, N.GARMENT_TOPIC, lambda m: self.guarded("garment Image", self.on_garment, m)
        )
        self._timer = self.create_timer(0.1, self.expire)

    # ------------------------------------------------------------------ cache
    def _finish(self, key):
        if len(self._finished) == self._finished.maxlen:
            self._finished_set.discard(self._finished[0])
        self._finished.append(key)
        self._finished_set.add(key)

    def expire(self) -> int:
        """Drop frames unpaired for longer than ``pair_timeout_s``; returns how many."""
        now = self._now()
        timeout = self.params["pair_timeout_s"]
        n = 0
        for key in [k for k, f in self._cache.items() if now - f.t_first > timeout]:
            frame = self._cache.pop(key)
            self._finish(key)
            if frame.mask is not None or frame.candidates is not None:
                n += 1
                self.counts["pairs_expired"] += 1
                half = "candidates" if frame.mask is not None else "mask"
                self.stats.dropped(f"frame {key[0]}.{key[1]:09d} expired waiting for its {half}")
        return n

    def _frame(self, header, half: bool = True) -> Optional[_Frame]:
        """The cache entry of ``header`` (made when new), or None for a finished frame.

        ``half``: for a mask or candidates (a frame counts as received when
        its first half arrives), not the contour.
        """
        self.expire()
        key = msg_adapters.header_key(header)
        if key in self._finished_set:
            return None
        frame = self._cache.get(key)
        if half and (frame is None or (frame.mask is None and frame.candidates is None)):
            self.stats.received()
        if frame is None:
            frame = self._cache[key] = _Frame(t_first=self._now())
            while len(self._cache) > self.params["cache_size"]:
                old_key, old = self._cache.popitem(last=False)
                self._finish(old_key)
                if old.mask is not None or old.candidates is not None:
                    self.counts["pairs_evicted"] += 1
                    self.stats.dropped(
                        f"frame {old_key[0]}.{old_key[1]:09d} evicted (cache_size full)"
                    )
        return frame

    def _late(self, header, what):
        self.counts["late_inputs"] += 1
        self.warn_throttled(
            "late",
            f"{what} of frame {header.stamp.sec}.{header.stamp.nanosec:09d} arrived after "
            "its frame was published or dropped: ignored",
        )

    # ------------------------------------------------------------------ inputs
    def on_mask(self, msg: Image) -> None:
        self.counts["masks_in"] += 1
        mask = decode_mask(msg)  # refuse a bad message before it takes a cache slot
        frame = self._frame(msg.header)
        if frame is None:
            return self._late(msg.header, "mask")
        frame.mask, frame.extra["mask"] = msg, mask
        self._try_pair(msg_adapters.header_key(msg.header))

    def on_candidates(self, msg: PointCloud2) -> None:
        self.counts["candidates_in"] += 1
        msg_adapters.read_fields(
            msg, CANDIDATE_FIELDS
        )  # refuse a bad message before it takes a cache slot
        frame = self._frame(msg.header)
        if frame is None:
            return self._late(msg.header, "candidates")
        frame.candidates = msg
        self._try_pair(msg_adapters.header_key(msg.header))

    def on_contour(self, msg: PolygonStamped) -> None:
        self.counts["contours_in"] += 1
        pts = np.array([[p.x, p.y, p.z] for p in msg.polygon.points], np.float64).reshape(-1, 3)
        if not np.isfinite(pts).all():
            raise ValueError("contour holds NaN or inf")
        key = msg_adapters.header_key(msg.header)
        if self.last is not None and self.last[0] == key:
            # the frame was published before its contour came: draw it again, with the contour
            _, label, grasp, header = self.last
            self._pub_markers.publish(grasp_markers(header, label, grasp, pts))
            return
        frame = self._frame(msg.header, half=False)
        if frame is not None:
            frame.contour = msg
            frame.extra["contour"] = pts

    def on_garment(self, msg: Image) -> None:
        self.counts["garments_in"] += 1
        garment = decode_garment(msg)  # refuse a bad message before it takes a cache slot
        frame = self._frame(msg.header, half=False)
        if frame is None:
            return self._late(msg.header, "garment mask")
        frame.garment = garment
        self._try_pair(msg_adapters.header_key(msg.header))

    def _garment_expected(self) -> bool:
        """A node publishes the garment mask (keypart_node does): wait for it."""
        return self.count_publishers(N.GARMENT_TOPIC) > 0

    # ------------------------------------------------------------------ pairs
    def _try_pair(self, key) -> None:
        frame = self._cache.get(key)
        if frame is None or frame.mask is None or frame.candidates is None:
            return
        if frame.garment is None and self._garment_expected():
            return
        del self._cache[key]
        self._finish(key)
        self.counts["pairs"] += 1
        header = frame.mask.header
        mask = frame.extra["mask"]
        cand = decode_candidates(frame.candidates, mask.shape)
        garment = frame.garment
        if garment is not None and garment.shape != mask.shape:
            garment = None  # not this frame's size: kept on nothing rather than refused
        grasp = select_grasps(
            mask,
            cand["rc"],
            cand["scores"],
            cand["xyz"],
            cand["normals"],
            ring_px=self.params["ring_px"],
            method=self.params["grasp_method"],
            allowed=garment,
            margin_px=self.params["grasp_margin_px"],
            inside=self.params["grasp_inside"],
        )
        codes = mask[mask > 0]
        label = L.CODE_LABELS[int(codes[0])] if codes.size else None
        self._pub_poses.publish(msg_adapters.make_pose_array(header, grasp.xyz, grasp.normals))
        self._pub_markers.publish(grasp_markers(header, label, grasp, frame.extra.get("contour")))
        self.last = (key, label, grasp, msg_adapters.copy_header(header))
        self.stats.published()

    def extra_diagnostics(self) -> dict:
        return dict(self.counts, cache_len=len(self._cache))


def main(args=None):
    """Entry point of the ``grasp_node`` executable."""
    sys.exit(run_node(GraspNode, args=args))


if __name__ == "__main__":
    main()
