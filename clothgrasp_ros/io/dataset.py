"""Labelled dataset folders: ``NAME.pcd`` + ``NAME.json`` (+ optional ``NAME_mask.png``).

The JSON schema (``"format": "clothgrasp-sample/1"``, see INTERFACES.md)::

    {"format": "clothgrasp-sample/1", "class": "shirt" | "tshirt" | "pants",
     "keypart": {"label": "neck_shirt" | "neck_tshirt" | "waist",
                 "polygon_uv": [[u, v], ...], "visible": bool},
     "grasp_points": [{"uv": [u, v], "xyz": [x, y, z], "visible": bool}, {...}],
     "camera": {"fx", "fy", "cx", "cy", "width", "height"},
     "generator": {"seed": ..., ...}}          # optional for real data

A missing ``format`` key is read as version 1 (hand-made annotations).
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
]

FORMAT = "clothgrasp-sample/1"
_CLASS_LABEL = {"shirt": "neck_shirt", "tshirt": "neck_tshirt", "pants": "waist"}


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
    if not isinstance(kp, dict):
        bad("missing object 'keypart'")
    if kp.get("label") != _CLASS_LABEL[cls]:
        bad(
            f"keypart.label must be {_CLASS_LABEL[cls]!r} for class {cls!r}, got {kp.get('label')!r}"
        )
    poly = kp.get("polygon_uv")
    if not isinstance(poly, list) or len(poly) < 3 or not all(_vec(p, 2) for p in poly):
        bad("keypart.polygon_uv must be a list of at least 3 [u, v] number pairs")
    if not isinstance(kp.get("visible"), bool):
        bad("keypart.visible must be true or false")
    gps = meta.get("grasp_points")
    if not isinstance(gps, list) or len(gps) != 2:
        bad("grasp_points must be a list of two points")
    for i, gp in enumerate(gps):
        if not isinstance(gp, dict):
            bad(f"grasp_points[{i}] must be an object")
        if not _vec(gp.get("uv"), 2):
            bad(f"grasp_points[{i}].uv must be [u, v] numbers")
        if not _vec(gp.get("xyz"), 3):
            bad(f"grasp_points[{i}].xyz must be [x, y, z] numbers")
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


def _paths(pcd_path):
    pcd_path = os.fspath(pcd_path)
    stem = pcd_path[:-4] if pcd_path.endswith(".pcd") else pcd_path
    return {"pcd": stem + ".pcd", "json": stem + ".json", "mask": stem + "_mask.png"}


def load_sample(pcd_path) -> Sample:
    """Read ``NAME.pcd`` with its ``NAME.json`` (validated) and, when present, ``NAME_mask.png``.

    Raises
    ------
    ValueError
        A missing or malformed file (the message names it), a mask of the wrong size.
    """
    p = _paths(pcd_path)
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


def list_samples(folder) -> list:
    """Sorted names of the samples (``NAME.pcd`` or ``NAME.json``) in ``folder``."""
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise ValueError(f"{folder}: not a dataset folder")
    names = set()
    for f in os.listdir(folder):
        if f.endswith(".pcd") or (f.endswith(".json") and not f.startswith(".")):
            names.add(f.rsplit(".", 1)[0])
    return sorted(names)


def iter_dataset(folder) -> Iterator[Sample]:
    """Yield the samples of ``folder`` in name order, each validated (see :func:`load_sample`)."""
    folder = os.fspath(folder)
    for name in list_samples(folder):
        yield load_sample(os.path.join(folder, name + ".pcd"))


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
