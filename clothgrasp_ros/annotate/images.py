"""Images of ``clothgrasp annotate``: PNG encoding, the depth colour map, masks, polygons."""

from __future__ import annotations

import base64

import cv2
import numpy as np

__all__ = ["MAX_VERTICES", "simplify_polygon", "decode_mask", "png", "mask_png", "depth_colour"]

#: The detector's contour is simplified to at most this many vertices for the page.
MAX_VERTICES = 20


def simplify_polygon(uv, max_vertices: int = MAX_VERTICES) -> list:
    """A closed contour ``(M, 2)`` (u, v) simplified to at most ``max_vertices`` vertices.

    Douglas-Peucker (``cv2.approxPolyDP``) with a growing tolerance; ``[]``
    for fewer than three points.
    """
    pts = np.asarray(uv, dtype=np.float32).reshape(-1, 2)
    if len(pts) < 3:
        return []
    eps, out = 0.5, pts
    while len(out) > max_vertices:
        out = cv2.approxPolyDP(pts.reshape(-1, 1, 2), eps, True).reshape(-1, 2)
        eps *= 1.5
    if len(out) < 3:
        return []
    return [[round(float(u), 1), round(float(v), 1)] for u, v in out]


def decode_mask(data, shape, field: str = "mask_png"):
    """The (H, W) bool mask of a base64 PNG (optionally a ``data:`` URL).

    A pixel is on where its alpha (RGBA), its brightest channel (RGB) or its
    grey value is above 127.

    Raises
    ------
    ValueError
        Not base64, not a PNG, or not of ``shape`` (the message names ``field``).
    """
    if not isinstance(data, str):
        raise ValueError(f"{field} must be a base64 PNG string, got {type(data).__name__}")
    if data.startswith("data:"):
        data = data.split(",", 1)[-1]
    try:
        raw = base64.b64decode(data, validate=True)
    except ValueError:
        raise ValueError(f"{field}: not valid base64") from None
    img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED) if raw else None
    if img is None or not raw.startswith(b"\x89PNG"):
        raise ValueError(f"{field}: not a PNG image")
    if img.shape[:2] != tuple(shape):
        raise ValueError(
            f"{field}: mask is {img.shape[1]}x{img.shape[0]}, the frame is {shape[1]}x{shape[0]}"
        )
    if img.ndim == 3 and img.shape[2] == 4:
        return img[:, :, 3] > 127
    if img.ndim == 3:
        return img.max(axis=2) > 127
    return img > 127


def png(img) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise ValueError("could not encode a PNG")
    return buf.tobytes()


def mask_png(mask) -> str:
    return base64.b64encode(png(np.where(mask, 255, 0).astype(np.uint8))).decode("ascii")


def depth_colour(depth) -> np.ndarray:
    """(H, W, 3) BGR uint8: depth colour-mapped (near warm, far cool), black where NaN."""
    d = np.asarray(depth, np.float32)
    ok = np.isfinite(d) & (d > 0)
    out = np.zeros(d.shape + (3,), np.uint8)
    if ok.any():
        lo, hi = np.percentile(d[ok], [2, 98])
        scale = max(float(hi - lo), 1e-6)
        g = np.clip((d - lo) / scale, 0, 1)
        g = np.where(ok, 255 - g * 255, 0).astype(np.uint8)
        out = cv2.applyColorMap(g, cv2.COLORMAP_TURBO)
        out[~ok] = 0
    return out
