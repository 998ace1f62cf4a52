"""The part-label image of a physics scene: which part of the garment each pixel shows.

An optional file of the dataset, ``NAME_parts.png`` beside ``NAME_mask.png``
(8-bit, one code a pixel, :data:`PART_LABELS`), read from the triangle each
ray hits and the hit's place on the pattern, as the other labels: a part
under a fold or the collar drops out of it. The collar band (stand and
fall) and the placket have their own codes, so that a learner can tell
them from the neck band around the opening they belong to.

Codes, in the order a pixel takes them (the first that applies): the collar
band; the placket (front layer, within the placket's strip on the pattern);
the neck band (the key part's band of a shirt or t-shirt: a t-shirt's rib
neck, the neckline under a shirt's collar); the waistband of pants; a hem
or cuff band (:data:`~.mesh.HEM_BAND` wide); the rest of the cloth (body,
and the whole of a textile). 0 is no cloth (the table).
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from .mesh import LAYER_CODES, pixel_hem, pixel_key
from .raycast import CLOTH, Hits

__all__ = ["PART_LABELS", "PART_CODES_OUT", "part_image", "parts_path", "load_parts"]

#: Code -> name of the part-label image's values.
PART_LABELS = {
    0: "none",
    1: "body",
    2: "collar",
    3: "placket",
    4: "neckband",
    5: "waistband",
    6: "hem",
}
#: Name -> code.
PART_CODES_OUT = {v: k for k, v in PART_LABELS.items()}


def part_image(kind: str, mesh, hits: Hits, pattern) -> np.ndarray:
    """The part code of every pixel.

    Parameters
    ----------
    kind : str
        Garment or textile kind (:data:`~.patterns.PHYSICS_KINDS`).
    mesh : ClothMesh
        The rendered (subdivided) mesh.
    hits : Hits
        From :func:`~.raycast.cast`.
    pattern : Pattern
        Its placket strip.

    Returns
    -------
    (H, W) uint8
        :data:`PART_LABELS` codes.
    """
    cloth = hits.geometry == CLOTH
    tri = np.where(cloth, hits.triangle, 0)
    layer = mesh.tri_layer[tri]
    out = np.where(cloth, PART_CODES_OUT["body"], PART_CODES_OUT["none"]).astype(np.uint8)
    if kind in ("towel", "napkin", "blanket"):
        return out
    hem = pixel_hem(mesh, hits.triangle, hits.bary) & cloth
    out[hem] = PART_CODES_OUT["hem"]
    key = pixel_key(mesh, hits.triangle, hits.bary) & cloth & (layer != LAYER_CODES["collar"])
    out[key] = PART_CODES_OUT["waistband" if kind == "pants" else "neckband"]
    if pattern.placket is not None:
        hw, y0, y1 = pattern.placket
        rest = (mesh.rest_xy[mesh.tris[tri]] * hits.bary[..., None]).sum(-2)
        x, y = rest[..., 0], rest[..., 1]
        plk = cloth & (layer == LAYER_CODES["front"]) & (np.abs(x) < hw) & (y > y0) & (y < y1)
        out[plk] = PART_CODES_OUT["placket"]
    out[cloth & (layer == LAYER_CODES["collar"])] = PART_CODES_OUT["collar"]
    return out


def parts_path(folder, name: str) -> str:
    """Where a sample's part-label image lies: ``FOLDER/NAME_parts.png``."""
    return os.path.join(os.fspath(folder), f"{name}_parts.png")


def load_parts(folder, name: str):
    """A sample's part-label image, (H, W) uint8 codes, or None when the dataset has none.

    Raises
    ------
    ValueError
        The file is there but not a one-channel 8-bit image.
    """
    path = parts_path(folder, name)
    if not os.path.isfile(path):
        return None
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 2 or img.dtype != np.uint8:
        raise ValueError(f"{path}: not a one-channel 8-bit part-label image")
    return img
