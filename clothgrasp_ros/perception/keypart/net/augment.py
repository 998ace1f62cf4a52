"""Augmentation of cached training examples, with numpy and OpenCV only.

What the sensor and the table justify: a rotation about the image centre
(any angle) with a zoom (the camera 0.7-1.3 m above the table: 1 / 1.3 to
1 / 0.7 of the scene's size at 1 m, kept to 0.8-1.25), horizontal and
vertical flips, the normals turned and flipped with the image, Kinect-like
depth noise (a few mm, growing with the zoom-out) and dropout (blocks of
missing height and normals), colour jitter (brightness, contrast and
a per-channel offset of the colour relative to the table's), and the colour
shifted sideways against the depth: on the real re-projected frames the
depth lies 5-25 px (of 640) left of the colour (``data/realdata_labels/README.md``),
where every synthetic scene has them in register.
"""

from __future__ import annotations

import cv2
import numpy as np

from .channels import CHANNELS

__all__ = ["augment"]

_H, _NX, _NY = CHANNELS.index("height"), CHANNELS.index("nx"), CHANNELS.index("ny")
_NZ, _C0, _OUT = CHANNELS.index("nz"), CHANNELS.index("dr"), CHANNELS.index("outline")
#: Largest sideways shift of the colour against the depth, as a share of the width (25 / 640).
MAX_COLOUR_SHIFT = 25.0 / 640.0


def augment(x: np.ndarray, y: np.ndarray, rng: np.random.Generator):
    """One random augmentation of an example.

    Parameters
    ----------
    x : (C, h, w) float32
        Raw channels (:data:`.channels.CHANNELS`).
    y : (h, w) uint8
        Class codes.
    rng : numpy.random.Generator

    Returns
    -------
    (C, h, w) float32, (h, w) uint8
        New arrays.
    """
    C, h, w = x.shape
    # the colour against the depth, in the camera's rows (before the rotation): up to
    # 25 px of 640 either way (flips turn one side into the other)
    dx = rng.uniform(-1.0, 1.0) * MAX_COLOUR_SHIFT * w
    if abs(dx) >= 0.5:
        shift_m = np.float32([[1, 0, dx], [0, 1, 0]])
        colour = np.ascontiguousarray(x[_C0 : _C0 + 3].transpose(1, 2, 0))
        moved = cv2.warpAffine(colour, shift_m, (w, h), borderMode=cv2.BORDER_REPLICATE)
        x = x.copy()
        x[_C0 : _C0 + 3] = moved.transpose(2, 0, 1)
    angle = rng.uniform(-180.0, 180.0)
    zoom = rng.uniform(0.8, 1.25)
    shift = rng.uniform(-0.08, 0.08, 2) * (w, h)
    M = cv2.getRotationMatrix2D((w / 2.0, h / 2.0), angle, zoom)
    M[:, 2] += shift
    img = np.ascontiguousarray(x.transpose(1, 2, 0))
    out = np.empty_like(img)
    for c0 in range(0, C, 4):  # warpAffine takes at most 4 channels
        c1 = min(C, c0 + 4)
        out[..., c0:c1] = cv2.warpAffine(
            img[..., c0:c1], M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        ).reshape(h, w, c1 - c0)
    lab = cv2.warpAffine(y, M, (w, h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    # the image turned by +angle (counter-clockwise on screen, rows down): turn (nx, ny) alike
    t = np.deg2rad(angle)
    nx, ny = out[..., _NX].copy(), out[..., _NY].copy()
    out[..., _NX] = np.cos(t) * nx + np.sin(t) * ny
    out[..., _NY] = -np.sin(t) * nx + np.cos(t) * ny
    if rng.random() < 0.5:
        out, lab = out[:, ::-1], lab[:, ::-1]
        out[..., _NX] *= -1
    if rng.random() < 0.5:
        out, lab = out[::-1], lab[::-1]
        out[..., _NY] *= -1
    out = np.ascontiguousarray(out)
    lab = np.ascontiguousarray(lab)
    # depth noise: the Kinect's error grows with the square of the distance
    sigma = 0.0015 / zoom**2
    on = out[..., _OUT] > 0.5
    out[..., _H] = np.clip(out[..., _H] + rng.normal(0, sigma, (h, w)).astype(np.float32), 0, None)
    out[..., _NX : _NZ + 1] += rng.normal(0, 0.03, (h, w, 3)).astype(np.float32) * on[..., None]
    # dropout: a few blocks without depth (and so without normals)
    for _ in range(rng.integers(0, 4)):
        bh, bw = rng.integers(2, 8, 2)
        r, c = rng.integers(0, h - bh), rng.integers(0, w - bw)
        out[r : r + bh, c : c + bw, _H : _NZ + 1] = 0
    # colour jitter: brightness/contrast of the relative colour and an offset per channel
    gain = rng.uniform(0.6, 1.4)
    offset = rng.uniform(-0.06, 0.06, 3).astype(np.float32)
    out[..., _C0 : _C0 + 3] = out[..., _C0 : _C0 + 3] * gain + offset
    return np.ascontiguousarray(out.transpose(2, 0, 1)), lab
