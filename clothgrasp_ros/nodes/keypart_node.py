"""keypart_node: the garment's key part (neck of a shirt / t-shirt, waist of pants) in each cloud.

Subscribes ``cloud_topic`` (organized sensor_msgs/PointCloud2 with x y z
[rgb], depth 1, reliability matching the publisher's) and runs stages 1-7 of the paper
(:meth:`GraspDetector.prepare` + :meth:`GraspDetector.detect_keypart`:
segmentation, normals, orientation entropy, candidates, active contours,
VFH + k-NN).  Publishes, with the cloud's header (RELIABLE):

* ``clothgrasp/keypart/contour`` geometry_msgs/PolygonStamped: the contour's
  vertices as 3D points (metres, camera frame; a vertex without depth takes
  the median of the valid points within 3 pixels, and is left out when there
  is none); empty on no detection.  Published before the mask, so that
  grasp_node usually holds it when the mask arrives.
* ``clothgrasp/garment/mask`` sensor_msgs/Image mono8 of the cloud's size:
  255 on the garment's outline (height and colour,
  ``perception/scene/outline.py``), else 0; grasp_node keeps the grasp
  points on it.  Published before the key-part mask.
* ``clothgrasp/keypart/mask`` sensor_msgs/Image mono8 of the cloud's size:
  0 background, 1 neck_shirt, 2 neck_tshirt, 3 waist; all zero on no
  detection (also for a cloud the method cannot use: unorganized, smaller
  than 32 pixels a side, no valid point).
* with ``debug:=true``: ``clothgrasp/debug/entropy`` Image 32FC1 (the
  orientation entropy in nats, NaN off the garment) and
  ``clothgrasp/debug/candidates`` Image rgb8 (the colour image with the
  entropy candidates as circles coloured by their k-NN label and the chosen
  contour in yellow).

The detector is the ``keypart_detector`` parameter's (``net``, the default:
the learned net; ``paper``: the paper's chain) and its model the
``model_path`` parameter's file, or the detector's bundled model
(``clothgrasp_ros/data/keypart_net.onnx``, ``keypart_model.npz``) when empty; an
unknown detector or a missing, corrupt or wrong-version model stops the node
at start-up with one line naming the parameter and the file (and a run-time
change to a bad one is refused, the old detector kept).

Run::

    keypart_node --ros-args --params-file config/clothgrasp.yaml
    keypart_node --ros-args -r /camera/depth_registered/points:=/my_camera/points -p debug:=true
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Optional

import cv2
import numpy as np
from geometry_msgs.msg import PolygonStamped
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import Image, PointCloud2

import msg_adapters

from ..perception import labels as L
from ..perception.config import GraspDetectorConfig
from ..perception.keypart.detector import load_detector
from ..perception.pipeline import GraspDetector
from ..perception.results import KeypartResult, empty_keypart
from ..perception.scene.cloud_check import unusable_reason
from . import names as N
from ._base import DetectorNode
from .common import PUBLISHER_QOS, NodeError
from .lifecycle import run_node
from .params import KEYPART_PARAMS

__all__ = [
    "KeypartNode",
    "load_keypart_detector",
    "load_model",
    "contour_points_3d",
    "candidates_overlay",
    "main",
]

#: The parameters that choose the detector and its model: a change loads them again (a bad one
#: is refused, the old detector kept).
_MODEL_PARAMS = {"keypart_detector", "model_path"}
#: ``_pending_model`` when no change of them is pending.
_NOTHING_PENDING = object()

#: Overlay colours (RGB) of the candidates' k-NN labels.
LABEL_COLOURS = {
    L.NECK_SHIRT: (255, 64, 64),
    L.NECK_TSHIRT: (64, 255, 64),
    L.WAIST: (64, 160, 255),
    L.NONE: (160, 160, 160),
}


def load_keypart_detector(config: GraspDetectorConfig):
    """The key-part detector of ``config`` with its model (:func:`load_detector`).

    Raises
    ------
    NodeError
        ``"keypart_detector <name>: <reason>"`` for an unknown detector,
        ``"model_path <file>: <reason>"`` for a missing, corrupt, wrong-version
        or mismatched model file.
    """
    try:
        return load_detector(config)
    except (OSError, ValueError) as exc:
        msg = str(exc)
        if msg.startswith("keypart_detector"):
            raise NodeError(msg) from None
        path = config.model_path
        if path and not msg.startswith(path + ": "):
            msg = f"{path}: {msg}"
        raise NodeError(f"model_path {msg}") from None


def load_model(path: str, config: Optional[GraspDetectorConfig] = None):
    """The model of the key-part detector of ``config`` (default: the paper's) from ``path``
    (empty: its bundled model); see :func:`load_keypart_detector`."""
    base = config if config is not None else GraspDetectorConfig()
    return load_keypart_detector(dataclasses.replace(base, model_path=path)).model


def contour_points_3d(contour_rc, xyz, window: int = 3) -> np.ndarray:
    """3D points of contour vertices, robust to missing depth.

    Parameters
    ----------
    contour_rc : (M, 2) float array of (row, col)
        Rounded to the nearest pixel and clipped to the image.
    xyz : (H, W, 3) float32, metres, NaN where there is no depth
    window : int
        A vertex without depth takes the per-axis median of the valid points
        in the (2 window + 1)^2 square around it.

    Returns
    -------
    (K, 3) float64, K <= M
        In the contour's order; vertices with no valid point around dropped.
    """
    rc = np.asarray(contour_rc, dtype=np.float64).reshape(-1, 2)
    xyz = np.asarray(xyz)
    if xyz.ndim != 3 or xyz.shape[2] != 3:
        raise ValueError(f"xyz must be (H, W, 3), got {xyz.shape}")
    if len(rc) == 0:
        return np.zeros((0, 3))
    h, w = xyz.shape[:2]
    rc = rc[np.isfinite(rc).all(1)]
    pix = np.rint(rc).astype(np.int64)
    pix[:, 0] = np.clip(pix[:, 0], 0, h - 1)
    pix[:, 1] = np.clip(pix[:, 1], 0, w - 1)
    pts = xyz[pix[:, 0], pix[:, 1]].astype(np.float64)
    for k in np.nonzero(~np.isfinite(pts).all(1))[0]:
        r, c = pix[k]
        win = xyz[
            max(r - window, 0) : r + window + 1, max(c - window, 0) : c + window + 1
        ].reshape(-1, 3)
        win = win[np.isfinite(win).all(1)]
        pts[k] = np.median(win, axis=0) if len(win) else np.nan
    return pts[np.isfinite(pts).all(1)]


def candidates_overlay(cloud, result: KeypartResult) -> np.ndarray:
    """(H, W, 3) uint8 RGB: the colour image (or the depth in grey) with candidates and contour."""

    if cloud.rgb is not None:
        img = np.ascontiguousarray(cloud.rgb, dtype=np.uint8).copy()
    else:
        d = cloud.depth
        ok = np.isfinite(d)
        g = np.zeros(d.shape, np.uint8)
        if ok.any():
            lo, hi = float(d[ok].min()), float(d[ok].max())
            g[ok] = (255 * (hi - d[ok]) / max(hi - lo, 1e-6)).astype(np.uint8)
        img = np.repeat(g[..., None], 3, axis=2)
    labels = list(result.candidate_labels) + [L.NONE] * (
        len(result.candidates_rc) - len(result.candidate_labels)
    )
    for (r, c), lab in zip(np.asarray(result.candidates_rc, int).reshape(-1, 2), labels):
        cv2.circle(img, (int(c), int(r)), 6, LABEL_COLOURS.get(lab, LABEL_COLOURS[L.NONE]), 2)
    if len(result.contour_rc) >= 2:
        pts = np.rint(np.asarray(result.contour_rc)[:, ::-1]).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [pts], True, (255, 255, 0), 2)
    return img


class KeypartNode(DetectorNode):
    """Key-part recognition on every cloud (see the module docstring).

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (``context=``, ``parameter_overrides=``...).

    Raises
    ------
    NodeError
        A bad parameter value or model file.
    """

    NODE_NAME = N.KEYPART_NODE
    PARAMS = KEYPART_PARAMS

    def __init__(self, subscribe: bool = True, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self._model = load_keypart_detector(self.config).model
        self._pending_model = _NOTHING_PENDING
        self.detector = GraspDetector(self.config, model=self._model)
        self.add_on_set_parameters_callback(self._check_model)
        self.last_result = None
        self._pub_contour = self.create_publisher(PolygonStamped, N.CONTOUR_TOPIC, PUBLISHER_QOS)
        self._pub_garment = self.create_publisher(Image, N.GARMENT_TOPIC, PUBLISHER_QOS)
        self._pub_mask = self.create_publisher(Image, N.MASK_TOPIC, PUBLISHER_QOS)
        self._pub_entropy = self.create_publisher(Image, N.ENTROPY_TOPIC, PUBLISHER_QOS)
        self._pub_overlay = self.create_publisher(Image, N.OVERLAY_TOPIC, PUBLISHER_QOS)
        self.last_prep = None  # (header key, Frame) of the last frame, for a composed wrinkle_node
        self._sub = self.subscribe_cloud() if subscribe else None
        self.get_logger().info(
            f"key-part detector {self.config.keypart_detector}, model "
            f"{self.params['model_path'] or 'bundled'}"
            + (f"; listening on {self._sub.topic_name}" if self._sub else "")
        )

    # ------------------------------------------------------------------ parameters
    def _check_model(self, params) -> SetParametersResult:
        changed = {p.name: p.value for p in params if p.name in _MODEL_PARAMS}
        if changed:
            try:
                config = dataclasses.replace(self.config, **changed)
                self._pending_model = load_keypart_detector(config).model
            except (NodeError, TypeError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def on_config_changed(self, changed):
        if _MODEL_PARAMS & set(changed) and self._pending_model is not _NOTHING_PENDING:
            # the model the check loaded (None for a detector that needs none)
            self._model, self._pending_model = self._pending_model, _NOTHING_PENDING
        self.detector = GraspDetector(self.config, model=self._model)

    # ------------------------------------------------------------------ frames
    def detect(self, cloud):
        """(KeypartResult, Frame or None) of one cloud; an unusable cloud gives no detection."""
        if unusable_reason(cloud) is not None:
            return empty_keypart(cloud.shape), None
        prep = self.detector.prepare(cloud)
        return self.detector.detect_keypart(prep), prep

    def process(self, msg: PointCloud2) -> None:
        """Decode one cloud (ValueError on a malformed message), detect, publish."""
        if not self.frame_due(msg.header):
            return
        self.stats.received()
        cloud = msg_adapters.from_pointcloud2(msg)
        result, prep = self.detect(cloud)
        self.last_result = result
        self.last_prep = (msg_adapters.header_key(msg.header), prep) if prep is not None else None
        header = msg.header
        contour = (
            contour_points_3d(result.contour_rc, cloud.xyz) if result.label else np.zeros((0, 3))
        )
        self._pub_contour.publish(msg_adapters.make_polygon_stamped(header, contour))
        garment = (
            prep.garment_outline if prep is not None else np.zeros(cloud.shape, bool)
        ).astype(np.uint8) * np.uint8(255)
        self._pub_garment.publish(msg_adapters.array_to_image(garment, "mono8", header))
        self._pub_mask.publish(msg_adapters.array_to_image(result.label_mask, "mono8", header))
        if self.params["debug"]:
            ent = (
                result.entropy
                if result.entropy is not None
                else np.full(cloud.shape, np.nan, np.float32)
            )
            self._pub_entropy.publish(
                msg_adapters.array_to_image(ent.astype(np.float32), "32FC1", header)
            )
            self._pub_overlay.publish(
                msg_adapters.array_to_image(candidates_overlay(cloud, result), "rgb8", header)
            )
        self.stats.published()

    def extra_diagnostics(self) -> dict:
        r = self.last_result
        return dict(
            super().extra_diagnostics(),
            last_label=(r.label or "none") if r is not None else "",
            model=self.params["model_path"] or "bundled",
        )


def main(args=None):
    """Entry point of the ``keypart_node`` executable."""
    sys.exit(run_node(KeypartNode, args=args))


if __name__ == "__main__":
    main()
