"""A second key-part detector for the tests: the labelled key part of a known sample.

Its "model" is a JSON file (:func:`write_oracle_model`) that maps the SHA-256
of a frame's colour image to the sample's key-part label and polygon; on a
frame it knows it answers the label with the polygon's pixels on the garment,
on any other frame (and on a textile or a hidden key part) no detection.
It shows the key-part seam: a detector of one's own, named
``"oracle_detector:OracleDetector"`` in the config (or registered under a
name), runs through ``GraspDetector.detect``, the node graph and
``clothgrasp evaluate`` without any change to the package.
"""

from __future__ import annotations

import hashlib
import json
import os

import cv2
import numpy as np

from clothgrasp_ros.io.dataset import iter_dataset
from clothgrasp_ros.perception import labels as L
from clothgrasp_ros.perception.keypart.geometry import region_contour
from clothgrasp_ros.perception.results import KeypartResult, empty_keypart


def frame_key(rgb) -> str:
    """The SHA-256 (hex) of an (H, W, 3) uint8 colour image."""
    return hashlib.sha256(np.ascontiguousarray(rgb, np.uint8).tobytes()).hexdigest()


def write_oracle_model(dataset, out) -> str:
    """The oracle's model file of a labelled dataset folder: ``{frame_key: keypart}``."""
    table = {}
    for s in iter_dataset(dataset):
        table[frame_key(s.cloud.rgb)] = s.meta.get("keypart") or {}
    with open(out, "w", encoding="utf-8") as fh:
        json.dump(table, fh)
    return os.fspath(out)


class OracleDetector:
    """The labelled key part of the frames its model knows (see the module docstring)."""

    name = "oracle"

    def __init__(self, config, table):
        self.config, self.model = config, table

    @classmethod
    def from_config(cls, config, model=None):
        path = model if model is not None else config.model_path
        if isinstance(path, dict):
            return cls(config, path)
        if not path:
            raise ValueError("the oracle detector has no bundled model: set model_path")
        try:
            with open(path, encoding="utf-8") as fh:
                return cls(config, json.load(fh))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not an oracle model ({exc.msg})") from None

    def detect(self, frame, pool=None) -> KeypartResult:
        keypart = self.model.get(frame_key(frame.cloud.rgb), {})
        label = keypart.get("label")
        if label not in L.KEYPART_LABELS or not keypart.get("visible", True):
            return empty_keypart(frame.shape)
        poly = np.zeros(frame.shape, np.uint8)
        pts = np.rint(np.asarray(keypart["polygon_uv"], float)).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(poly, [pts], 1)
        region = poly.astype(bool) & frame.garment_outline
        if not region.any():
            return empty_keypart(frame.shape)
        return KeypartResult(
            label=label,
            mask=region,
            contour_rc=region_contour(region, np.zeros((0, 2))),
            candidates_rc=np.zeros((0, 2), int),
            candidate_labels=[],
            score=0.0,
        )

    @classmethod
    def train(cls, samples, config, *, loader, base=None, jobs=1, progress=False):
        """The table of the training samples (``module:Class`` detectors train with ``train``)."""
        table = {}
        for s in samples:
            s = loader(s) if isinstance(s, str) else s
            table[frame_key(s.cloud.rgb)] = s.meta.get("keypart") or {}
        return _Table(table)


class _Table:
    def __init__(self, table):
        self.model = table

    def save(self, path):
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(self.model, fh)

    def summary(self):
        return f"oracle: {len(self.model)} frames"


class NothingDetector:
    """A detector that needs no model and never detects anything."""

    name = "nothing"
    model = None

    def __init__(self, config):
        self.config = config

    @classmethod
    def from_config(cls, config, model=None):
        if model is not None:  # another detector's model handed on by mistake
            raise ValueError(f"the nothing detector takes no model, got {type(model).__name__}")
        return cls(config)

    def detect(self, frame, pool=None) -> KeypartResult:
        return empty_keypart(frame.shape)
