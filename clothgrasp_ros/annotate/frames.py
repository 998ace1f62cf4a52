"""The frames ``clothgrasp annotate`` serves: listing, images, the detector's prefill, labels.

A :class:`FrameStore` lists a folder once, at start: every ``NAME.pcd`` that
reads is a frame, every file that does not (and every rosbag2 bag, not yet
supported) is listed with its reason.  Frames are looked up by name in that
listing only, never by a path built from a request.  Labels go to
``labels/NAME.json`` and ``labels/NAME_mask.png`` through
:func:`clothgrasp_ros.io.dataset.save_labels`; the PCD is never written.
Skipped frames are kept in ``labels/.annotate_state.json`` (hidden, so that
``list_samples`` does not take it for a sample).
"""

from __future__ import annotations

import json
import math
import os
import threading
from collections import OrderedDict

import cv2
import numpy as np

from .. import __version__
from ..io.bag import is_bag
from ..io.dataset import CLASSES, label_paths, save_labels, validate_meta
from ..io.pcd import read_pcd
from ..perception.pipeline import GraspDetector
from .images import decode_mask, depth_colour, mask_png, png, simplify_polygon

__all__ = ["FrameStore", "KEYPART_OF", "STATE_FILE", "simplify_polygon", "decode_mask"]

#: The key-part label of each class (the dataset schema's rule).
KEYPART_OF = {"shirt": "neck_shirt", "tshirt": "neck_tshirt", "pants": "waist", "none": "none"}
CLASS_OF = {v: k for k, v in KEYPART_OF.items() if k != "none"}
# hidden: list_samples and iter_dataset take every other NAME.json of the folder for a sample
STATE_FILE = ".annotate_state.json"
_CLOUD_CACHE = 4


class FrameStore:
    """A folder of frames and their labels.

    Parameters
    ----------
    folder : path
        The frames (``NAME.pcd``); read only.
    labels : path or None
        Where the labels go; default ``folder``.
    detector_factory : callable or None
        ``() -> GraspDetector``, called once, on the first prefill; default
        the bundled defaults.
    """

    def __init__(self, folder, labels=None, detector_factory=None):
        folder = os.fspath(folder)
        if not os.path.isdir(folder):
            raise ValueError(f"{folder}: not a directory")
        self.folder = folder
        self.labels = os.fspath(labels) if labels is not None else folder
        if os.path.exists(self.labels) and not os.path.isdir(self.labels):
            raise ValueError(f"{self.labels}: --labels is not a directory")
        self._factory = detector_factory
        self._detector = None
        self._lock = threading.RLock()
        self._detect_lock = threading.Lock()
        self._clouds: OrderedDict = OrderedDict()
        self._prefill: dict = {}
        self.frames: "OrderedDict[str, dict]" = OrderedDict()
        self.unreadable: list = []
        self._scan()
        self.skipped = set(self._read_state().get("skipped", [])) & set(self.frames)

    # ---- listing -------------------------------------------------------------------------
    def _scan(self):
        for entry in sorted(os.listdir(self.folder)):
            path = os.path.join(self.folder, entry)
            if entry.startswith("."):
                continue
            if is_bag(path):
                self.unreadable.append(
                    {
                        "file": entry,
                        "reason": "rosbag2 bag: annotate reads PCD files only for now "
                        "(export the bag's clouds to PCD, see docs/annotate.md)",
                    }
                )
                continue
            if not entry.endswith(".pcd") or not os.path.isfile(path):
                continue
            try:
                cloud = read_pcd(path)
                if not cloud.is_organized:
                    raise ValueError(f"{path}: not an organized cloud (HEIGHT is 1)")
            except (ValueError, TypeError, OSError) as exc:
                self.unreadable.append({"file": entry, "reason": str(exc)})
                continue
            h, w = cloud.shape
            self.frames[entry[:-4]] = {"file": entry, "path": path, "width": w, "height": h}
            self._remember(entry[:-4], cloud)

    def _remember(self, name, cloud):
        self._clouds[name] = cloud
        self._clouds.move_to_end(name)
        while len(self._clouds) > _CLOUD_CACHE:
            self._clouds.popitem(last=False)

    def frame(self, name):
        """The listing entry of ``name``; KeyError for a name not in the listing."""
        return self.frames[name]

    def cloud(self, name):
        """The frame's cloud (a few kept in memory)."""
        info = self.frames[name]
        with self._lock:
            if name in self._clouds:
                self._clouds.move_to_end(name)
                return self._clouds[name]
        cloud = read_pcd(info["path"])
        with self._lock:
            self._remember(name, cloud)
        return cloud

    def is_labelled(self, name) -> bool:
        return os.path.isfile(label_paths(self.frames[name]["path"], self.labels)["json"])

    def progress(self) -> dict:
        labelled = sum(self.is_labelled(n) for n in self.frames)
        skipped = sum(1 for n in self.skipped if not self.is_labelled(n))
        return {"total": len(self.frames), "labelled": labelled, "skipped": skipped}

    def listing(self) -> dict:
        """The ``/api/frames`` answer."""
        frames = [
            {
                "name": n,
                "file": f["file"],
                "width": f["width"],
                "height": f["height"],
                "labelled": self.is_labelled(n),
                "skipped": n in self.skipped,
            }
            for n, f in self.frames.items()
        ]
        return {
            "folder": os.path.abspath(self.folder),
            "labels": os.path.abspath(self.labels),
            "frames": frames,
            "unreadable": list(self.unreadable),
            "progress": self.progress(),
        }

    # ---- images --------------------------------------------------------------------------
    def rgb_png(self, name) -> bytes:
        """The colour image (grey when the cloud has no colour)."""
        cloud = self.cloud(name)
        if cloud.rgb is None:
            return png(np.full(cloud.shape, 128, np.uint8))
        return png(cv2.cvtColor(cloud.rgb, cv2.COLOR_RGB2BGR))

    def depth_png(self, name) -> bytes:
        """The depth image, colour-mapped (black where there is no depth)."""
        return png(depth_colour(self.cloud(name).depth))

    # ---- detector prefill ----------------------------------------------------------------
    def _get_detector(self):
        if self._detector is None:
            if self._factory is None:
                self._detector = GraspDetector()
            else:
                self._detector = self._factory()
        return self._detector

    def prefill(self, name) -> dict:
        """The detector's answer as a label proposal, computed once per frame."""
        with self._lock:
            if name in self._prefill:
                return self._prefill[name]
        cloud = self.cloud(name)
        with self._detect_lock:
            if name in self._prefill:
                return self._prefill[name]
            det = self._get_detector().detect(cloud)
            j = det.to_json_dict()
            label = j["label"]
            out = {
                "class": CLASS_OF.get(label),
                "label": label,
                "reason": j.get("reason"),
                "polygon_uv": simplify_polygon(j["contour_uv"]) if label else [],
                "contour_uv": j["contour_uv"],
                "grasp_points": [{"uv": gp["uv"]} for gp in j["grasp_points"]],
                "mask_png": mask_png(np.asarray(det.garment, bool)),
            }
            with self._lock:
                self._prefill[name] = out
        return out

    # ---- labels --------------------------------------------------------------------------
    def get_labels(self, name):
        """The saved labels of ``name`` in the page's form, or None when there are none."""
        p = label_paths(self.frames[name]["path"], self.labels)
        if not os.path.isfile(p["json"]):
            return None
        try:
            with open(p["json"], encoding="utf-8") as f:
                meta = validate_meta(json.load(f), p["json"])
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{p['json']}: malformed JSON ({exc})") from None
        out = {
            "class": meta["class"],
            "keypart": {
                "polygon_uv": meta.get("keypart", {}).get("polygon_uv", []),
                "visible": bool(meta.get("keypart", {}).get("visible", False)),
            },
            "grasp_points": [{"uv": gp["uv"]} for gp in meta.get("grasp_points", [])],
            "mask_png": None,
        }
        img = cv2.imread(p["mask"], cv2.IMREAD_GRAYSCALE) if os.path.isfile(p["mask"]) else None
        if img is not None:
            out["mask_png"] = mask_png(img > 127)
        return out

    def build_meta(self, name, body) -> dict:
        """The dataset JSON of the page's labels ``body`` (see docs/annotate.md)."""

        if not isinstance(body, dict):
            raise ValueError(f"labels must be a JSON object, got {type(body).__name__}")
        cls = body.get("class")
        if cls not in CLASSES:
            raise ValueError(f"'class' must be one of {list(CLASSES)}, got {cls!r}")
        cloud = self.cloud(name)
        h, w = cloud.shape
        cam = cloud.camera()
        meta = {
            "format": "clothgrasp-sample/1",
            "class": cls,
            "camera": {
                "fx": float(cam.fx),
                "fy": float(cam.fy),
                "cx": float(cam.cx),
                "cy": float(cam.cy),
                "width": int(w),
                "height": int(h),
            },
            "annotator": {"tool": "clothgrasp annotate", "version": __version__},
        }
        if cls == "none":
            meta["keypart"] = {"label": "none", "polygon_uv": [], "visible": False}
            meta["grasp_points"] = []
            return meta
        kp = body.get("keypart") or {}
        if not isinstance(kp, dict):
            raise ValueError("'keypart' must be an object")
        visible = kp.get("visible", True)
        if not isinstance(visible, bool):
            raise ValueError("keypart.visible must be true or false")
        poly = [self._uv(p, w, h, "keypart.polygon_uv") for p in kp.get("polygon_uv") or []]
        meta["keypart"] = {
            "label": KEYPART_OF[cls],
            "polygon_uv": poly if visible else [],
            "visible": visible,
        }
        gps = body.get("grasp_points") or []
        if not isinstance(gps, list) or len(gps) > 2:
            raise ValueError("grasp_points must be a list of at most two points")
        meta["grasp_points"] = []
        for i, gp in enumerate(gps):
            uv = self._uv(gp.get("uv") if isinstance(gp, dict) else gp, w, h, f"grasp_points[{i}]")
            col, row = min(int(round(uv[0])), w - 1), min(int(round(uv[1])), h - 1)
            p = cloud.xyz[row, col]
            xyz = [round(float(v), 5) for v in p] if np.isfinite(p).all() else None
            meta["grasp_points"].append({"uv": uv, "xyz": xyz, "visible": True})
        return meta

    @staticmethod
    def _uv(p, w, h, field):
        ok = isinstance(p, (list, tuple)) and len(p) == 2
        ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p)
        if not ok or not all(math.isfinite(v) for v in p):
            raise ValueError(f"{field}: expected [u, v] numbers, got {p!r}")
        if not (0 <= p[0] <= w - 1 and 0 <= p[1] <= h - 1):
            raise ValueError(f"{field}: [u, v] = {list(p)} is outside the {w}x{h} frame")
        return [round(float(p[0]), 2), round(float(p[1]), 2)]

    def save(self, name, body) -> dict:
        """Write the labels of ``name`` (validated); the answer of ``PUT .../labels``."""
        meta = self.build_meta(name, body)
        info = self.frames[name]
        mask = None
        if body.get("mask_png") is not None:
            mask = decode_mask(body["mask_png"], (info["height"], info["width"]))
        with self._lock:
            paths = save_labels(self.labels, name, meta, mask)
            if name in self.skipped:
                self.skipped.discard(name)
                self._write_state()
        return {
            "saved": {k: os.path.basename(v) for k, v in paths.items() if v},
            "meta": meta,
            "progress": self.progress(),
        }

    def set_skipped(self, name, skipped: bool) -> dict:
        """Mark ``name`` skipped (or not) in ``annotate_state.json``."""
        if not isinstance(skipped, bool):
            raise ValueError("'skipped' must be true or false")
        self.frames[name]
        with self._lock:
            (self.skipped.add if skipped else self.skipped.discard)(name)
            self._write_state()
        return {"name": name, "skipped": skipped, "progress": self.progress()}

    def _state_path(self):
        return os.path.join(self.labels, STATE_FILE)

    def _read_state(self) -> dict:
        path = self._state_path()
        if not os.path.isfile(path):
            return {}
        try:
            with open(path, encoding="utf-8") as f:
                state = json.load(f)
        except (OSError, ValueError):
            return {}
        if not isinstance(state, dict) or not isinstance(state.get("skipped", []), list):
            return {}
        return state

    def _write_state(self):
        os.makedirs(self.labels, exist_ok=True)
        path = self._state_path()
        tmp = path + ".tmp"
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump({"skipped": sorted(self.skipped)}, f, indent=1)
            f.write("\n")
        os.replace(tmp, path)
