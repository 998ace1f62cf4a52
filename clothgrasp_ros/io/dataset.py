"""Labelled dataset folders: ``NAME.pcd`` + ``NAME.json`` (+ optional ``NAME_mask.png``).

The JSON schema (``"format": "clothgrasp-sample/1"``, docs/design.md "Files")::

    {"format": "clothgrasp-sample/1",
     "class": "shirt" | "tshirt" | "pants" | "none",
     "keypart": {"label": "neck_shirt" | "neck_tshirt" | "waist" | "none",
                 "polygon_uv": [[u, v], ...], "visible": bool},
     "grasp_points": [{"uv": [u, v], "xyz": [x, y, z] | null, "visible": bool}, ...],
     "camera": {"fx", "fy", "cx", "cy", "width", "height"},
     "generator": {"seed": ..., ...}}          # optional for real data

* ``class`` ``"none"``: a textile with no key part (towel, blanket,
  dishcloth); its ``keypart`` is ``{"label": "none", "polygon_uv": [],
  "visible": false}`` (or omitted) and it has no grasp points.  The correct
  answer on it is no detection.
* A garment whose key part is hidden has ``keypart.visible`` false and
  may have an empty polygon.
* ``grasp_points`` holds 0, 1 or 2 points (hand labels: only those a person
  would pick); ``xyz`` is null where the frame has no depth at ``uv``.
  Synthetic samples always give two.

A missing ``format`` key is read as version 1 (hand-made annotations).

Labels may live apart from the frames (a real set in the project, its PCDs
in another folder, never written to): :func:`load_sample`,
:func:`list_samples` and :func:`iter_dataset` take ``labels=DIR``, and
:func:`save_labels` writes only ``NAME.json`` and ``NAME_mask.png``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Iterator, Optional

import cv2
import numpy as np

from ..types import CameraIntrinsics, OrganizedCloud
from .pcd import read_pcd, write_pcd

__all__ = [
    "FORMAT",
    "Sample",
    "validate_meta",
    "load_sample",
    "list_samples",
    "iter_dataset",
    "save_sample",
    "save_labels",
    "label_paths",
    "CLASSES",
]

FORMAT = "clothgrasp-sample/1"
_CLASS_LABEL = {"shirt": "neck_shirt", "tshirt": "neck_tshirt", "pants": "waist", "none": "none"}
#: The garment classes a sample may carry, ``none`` last.
CLASSES = ("shirt", "tshirt", "pants", "none")


@dataclass
class Sample:
    """One labelled frame.

    Attributes
    ----------
    name : str
    cloud : OrganizedCloud
    meta : dict
        The validated JSON.
    mask : (H, W) bool ndarray or None
        Garment foreground, when ``NAME_mask.png`` exists.
    paths : dict
        ``{"pcd": ..., "json": ..., "mask": ... or None}``.
    """

    name: str
    cloud: OrganizedCloud
    meta: dict
    mask: Optional[np.ndarray] = None
    paths: dict = field(default_factory=dict)

    @property
    def pcd_path(self) -> Optional[str]:
        """The sample's PCD file, when it was read from one."""
        return self.paths.get("pcd")

    @property
    def camera(self) -> CameraIntrinsics:
        c = self.meta["camera"]
        return CameraIntrinsics(
            fx=c["fx"], fy=c["fy"], cx=c["cx"], cy=c["cy"], width=c["width"], height=c["height"]
        )


def _num(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _vec(x, n):
    return isinstance(x, list) and len(x) == n and all(_num(v) for v in x)


def validate_meta(meta, path="<meta>") -> dict:
    """Check a sample's JSON against the schema.

    Parameters
    ----------
    meta : dict
    path : str
        Named in the error messages.

    Returns
    -------
    dict
        ``meta`` itself.

    Raises
    ------
    ValueError
        ``"<path>: <what is wrong>"``.
    """

    def bad(msg):
        raise ValueError(f"{path}: {msg}")

    if not isinstance(meta, dict):
        bad(f"expected a JSON object, got {type(meta).__name__}")
    fmt = meta.get("format", FORMAT)
    if fmt != FORMAT:
        bad(f"unsupported format {fmt!r} (expected {FORMAT!r})")
    cls = meta.get("class")
    if cls not in _CLASS_LABEL:
        bad(f"'class' must be one of {sorted(_CLASS_LABEL)}, got {cls!r}")
    kp = meta.get("keypart")
    if kp is None and cls == "none":
        kp = {"label": "none", "polygon_uv": [], "visible": False}
    if not isinstance(kp, dict):
        bad("missing object 'keypart'")
    if kp.get("label") != _CLASS_LABEL[cls]:
        bad(
            f"keypart.label must be {_CLASS_LABEL[cls]!r} for class {cls!r}, got {kp.get('label')!r}"
        )
    if not isinstance(kp.get("visible"), bool):
        bad("keypart.visible must be true or false")
    if cls == "none" and kp["visible"]:
        bad("keypart.visible must be false for class 'none' (no key part)")
    poly = kp.get("polygon_uv")
    need = 3 if kp["visible"] else 0
    if not isinstance(poly, list) or not all(_vec(p, 2) for p in poly) or 0 < len(poly) < 3:
        bad("keypart.polygon_uv must be a list of [u, v] number pairs, none or at least 3")
    if len(poly) < need:
        bad("keypart.polygon_uv needs at least 3 [u, v] pairs when the key part is visible")
    gps = meta.get("grasp_points", [])
    if not isinstance(gps, list) or len(gps) > 2:
        bad("grasp_points must be a list of at most two points")
    if cls == "none" and gps:
        bad("grasp_points must be empty for class 'none' (nothing to grasp for unfolding)")
    for i, gp in enumerate(gps):
        if not isinstance(gp, dict):
            bad(f"grasp_points[{i}] must be an object")
        if not _vec(gp.get("uv"), 2):
            bad(f"grasp_points[{i}].uv must be [u, v] numbers")
        if gp.get("xyz") is not None and not _vec(gp.get("xyz"), 3):
            bad(f"grasp_points[{i}].xyz must be [x, y, z] numbers or null")
        if not isinstance(gp.get("visible"), bool):
            bad(f"grasp_points[{i}].visible must be true or false")
    cam = meta.get("camera")
    if not isinstance(cam, dict):
        bad("missing object 'camera'")
    for k in ("fx", "fy", "cx", "cy", "width", "height"):
        if not _num(cam.get(k)):
            bad(f"camera.{k} must be a number, got {cam.get(k)!r}")
    if cam["fx"] <= 0 or cam["fy"] <= 0 or cam["width"] < 1 or cam["height"] < 1:
        bad("camera fx, fy, width, height must be positive")
    if "generator" in meta and not isinstance(meta["generator"], dict):
        bad("'generator' must be an object")
    return meta


def _paths(pcd_path, labels=None):
    pcd_path = os.fspath(pcd_path)
    stem = pcd_path[:-4] if pcd_path.endswith(".pcd") else pcd_path
    lstem = stem if labels is None else os.path.join(os.fspath(labels), os.path.basename(stem))
    return {"pcd": stem + ".pcd", "json": lstem + ".json", "mask": lstem + "_mask.png"}


def label_paths(pcd_path, labels=None) -> dict:
    """``{"pcd", "json", "mask"}`` of a frame: its labels beside it, or in the folder ``labels``."""
    return _paths(pcd_path, labels)


def load_sample(pcd_path, labels=None) -> Sample:
    """Read ``NAME.pcd`` with its ``NAME.json`` (validated) and, when present, ``NAME_mask.png``.

    ``labels`` (a folder) holds the JSON and mask instead of the PCD's folder.

    Raises
    ------
    ValueError
        A missing or malformed file (the message names it), a mask of the wrong size.
    """
    p = _paths(pcd_path, labels)
    name = os.path.basename(p["pcd"])[:-4]
    if not os.path.isfile(p["pcd"]):
        raise ValueError(f"{p['pcd']}: missing point cloud")
    if not os.path.isfile(p["json"]):
        raise ValueError(f"{p['json']}: missing annotation file")
    try:
        with open(p["json"], encoding="utf-8") as f:
            meta = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p['json']}: malformed JSON ({exc})") from None
    validate_meta(meta, p["json"])
    cloud = read_pcd(p["pcd"])
    cam = meta["camera"]
    if cloud.shape != (int(cam["height"]), int(cam["width"])):
        raise ValueError(
            f"{p['pcd']}: cloud is {cloud.shape[1]}x{cloud.shape[0]} but the camera in "
            f"{p['json']} is {cam['width']}x{cam['height']}"
        )
    mask = None
    if os.path.isfile(p["mask"]):
        img = cv2.imread(p["mask"], cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise ValueError(f"{p['mask']}: not a readable image")
        if img.shape != cloud.shape:
            raise ValueError(
                f"{p['mask']}: mask is {img.shape[1]}x{img.shape[0]}, cloud is "
                f"{cloud.shape[1]}x{cloud.shape[0]}"
            )
        mask = img > 127
    else:
        p["mask"] = None
    return Sample(name=name, cloud=cloud, meta=meta, mask=mask, paths=p)


def list_samples(folder, labels=None) -> list:
    """Sorted names of the samples (``NAME.pcd`` or ``NAME.json``) in ``folder``.

    With ``labels`` (a folder of ``NAME.json`` files), the labelled names: those
    with a ``NAME.json`` in ``labels``.
    """
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise ValueError(f"{folder}: not a dataset folder")
    names = set()
    if labels is not None:
        labels = os.fspath(labels)
        if not os.path.isdir(labels):
            raise ValueError(f"{labels}: not a labels folder")
        for f in os.listdir(labels):
            if f.endswith(".json") and not f.startswith("."):
                names.add(f[:-5])
        return sorted(names)
    for f in os.listdir(folder):
        if f.endswith(".pcd") or (f.endswith(".json") and not f.startswith(".")):
            names.add(f.rsplit(".", 1)[0])
    return sorted(names)


def iter_dataset(folder, labels=None) -> Iterator[Sample]:
    """Yield the samples of ``folder`` in name order, each validated (see :func:`load_sample`).

    ``labels``: the folder of their JSON and mask files, when not ``folder`` itself.
    """
    folder = os.fspath(folder)
    for name in list_samples(folder, labels):
        yield load_sample(os.path.join(folder, name + ".pcd"), labels)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def save_sample(folder, name: str, cloud: OrganizedCloud, meta: dict, mask=None) -> dict:
    """Write ``NAME.pcd`` (binary_compressed), ``NAME.json`` (validated) and ``NAME_mask.png`` (0/255).

    Returns
    -------
    dict
        The written paths.
    """
    if not isinstance(name, str) or not name or os.sep in name:
        raise ValueError(f"name must be a plain file name, got {name!r}")
    p = _paths(os.path.join(os.fspath(folder), name))
    validate_meta(json.loads(json.dumps(meta, default=_json_default)), p["json"])
    os.makedirs(os.fspath(folder), exist_ok=True)
    write_pcd(p["pcd"], cloud, "binary_compressed")
    with open(p["json"], "w", encoding="utf-8") as f:
        json.dump(meta, f, indent=1, sort_keys=True, default=_json_default)
        f.write("\n")
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != cloud.shape:
            raise ValueError(f"mask must have shape {cloud.shape}, got {mask.shape}")
        cv2.imwrite(p["mask"], np.where(mask, 255, 0).astype(np.uint8))
    else:
        p["mask"] = None
    return p


def save_labels(labels, name: str, meta: dict, mask=None, shape=None) -> dict:
    """Write a frame's labels only: ``NAME.json`` (validated) and ``NAME_mask.png`` (0/255).

    The PCD is never written (labelling a real frame leaves it as it is).
    Each file is written to a temporary name and renamed, so a crash never
    leaves half a label.

    Parameters
    ----------
    labels : path
        Folder of the label files (made when missing).
    name : str
        The frame's name (its PCD without ``.pcd``).
    meta : dict
        The sample JSON (module docstring).
    mask : (H, W) bool ndarray or None
        The garment mask; None leaves no mask file (an old one is removed).
    shape : (int, int) or None
        (H, W) the mask must have; default the camera's.

    Returns
    -------
    dict
        The written paths (``"mask"`` None when no mask was written).
    """
    if not isinstance(name, str) or not name or os.sep in name or name.startswith("."):
        raise ValueError(f"name must be a plain file name, got {name!r}")
    meta = json.loads(json.dumps(meta, default=_json_default))
    p = _paths(os.path.join(os.fspath(labels), name))
    validate_meta(meta, p["json"])
    if shape is None:
        shape = (int(meta["camera"]["height"]), int(meta["camera"]["width"]))
    os.makedirs(os.fspath(labels), exist_ok=True)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != tuple(shape):
            raise ValueError(f"mask must have shape {tuple(shape)}, got {mask.shape}")
        tmp = p["mask"][:-4] + ".tmp.png"
        if not cv2.imwrite(tmp, np.where(mask, 255, 0).astype(np.uint8)):
            raise ValueError(f"{p['mask']}: could not be written")
        os.replace(tmp, p["mask"])
    else:
        if os.path.isfile(p["mask"]):
            os.remove(p["mask"])
        p["mask"] = None
    tmp = p["json"] + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(meta, f, indent=1, sort_keys=True)
        f.write("\n")
    os.replace(tmp, p["json"])
    p["pcd"] = None
    return p
