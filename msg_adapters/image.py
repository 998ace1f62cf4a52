"""``sensor_msgs/Image`` <-> numpy arrays.

Channel order
-------------
:func:`image_to_array` returns the pixels in the message's own channel order
(``bgr8`` stays B, G, R) unless ``as_rgb=True``, which returns R, G, B for the
colour encodings (``bgr8`` / ``bgra8`` are reversed; mono images are
unchanged).  Rows may be padded (``step > width * bytes_per_pixel``); the
result is always a C-contiguous copy in native byte order.

Depth follows REP 118: ``16UC1`` / ``mono16`` hold millimetres with 0 =
no reading, ``32FC1`` holds metres with NaN = no reading;
:func:`depth_image_to_metres` turns either into float32 metres with NaN.
"""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Image

from ._util import copy_header, row_buffer, to_byte_array

__all__ = ["image_to_array", "array_to_image", "depth_image_to_metres", "IMAGE_ENCODINGS"]

#: encoding -> (numpy base type, channels)
IMAGE_ENCODINGS = {
    "mono8": ("u1", 1),
    "8UC1": ("u1", 1),
    "rgb8": ("u1", 3),
    "bgr8": ("u1", 3),
    "8UC3": ("u1", 3),
    "rgba8": ("u1", 4),
    "bgra8": ("u1", 4),
    "mono16": ("u2", 1),
    "16UC1": ("u2", 1),
    "32FC1": ("f4", 1),
}
_REVERSED = {"bgr8", "bgra8"}


def _geometry(msg):
    if not isinstance(msg, Image):
        raise TypeError(f"msg must be a sensor_msgs.msg.Image, got {type(msg).__name__}")
    if msg.encoding not in IMAGE_ENCODINGS:
        raise ValueError(
            f"Image.encoding {msg.encoding!r} is not supported "
            f"(supported: {', '.join(IMAGE_ENCODINGS)})"
        )
    base, channels = IMAGE_ENCODINGS[msg.encoding]
    buf = row_buffer(msg, "Image", "step", "bytes per pixel", np.dtype(base).itemsize * channels)
    return base, channels, int(msg.height), int(msg.width), int(msg.step), buf


def image_to_array(msg, as_rgb: bool = False) -> np.ndarray:
    """Convert an Image into an array (a copy).

    Parameters
    ----------
    msg : sensor_msgs.msg.Image
        Encoding one of :data:`IMAGE_ENCODINGS`.
    as_rgb : bool
        Return colour images in R, G, B(, A) order whatever the encoding.

    Returns
    -------
    ndarray
        (H, W) for one channel, else (H, W, C); uint8, uint16 or float32.

    Raises
    ------
    ValueError
        Unknown ``encoding``, ``step`` too small, ``data`` length != height * step.
    """
    base, channels, h, w, step, buf = _geometry(msg)
    order = ">" if msg.is_bigendian else "<"
    dt = np.dtype(order + base)
    if h == 0 or w == 0:
        return np.zeros((h, w) if channels == 1 else (h, w, channels), dtype=np.dtype(base))
    shape = (h, w) if channels == 1 else (h, w, channels)
    strides = (
        (step, dt.itemsize * channels)
        if channels == 1
        else (step, dt.itemsize * channels, dt.itemsize)
    )
    view = np.ndarray(shape, dt, buffer=buf, strides=strides)
    if as_rgb and msg.encoding in _REVERSED:
        view = view[:, :, [2, 1, 0]] if channels == 3 else view[:, :, [2, 1, 0, 3]]
    return np.ascontiguousarray(view.astype(np.dtype(base), copy=True))


def array_to_image(array, encoding: str, header=None) -> Image:
    """Convert an array into an Image (a copy).

    Parameters
    ----------
    array : ndarray
        (H, W) for one-channel encodings, (H, W, C) otherwise, already in the
        encoding's channel order (``bgr8`` expects B, G, R).  uint8 for 8-bit
        encodings, uint16 for ``16UC1``/``mono16``, a float type for
        ``32FC1`` (stored as float32).
    encoding : str
        One of :data:`IMAGE_ENCODINGS`.
    header : std_msgs.msg.Header, optional
        Copied into the message.

    Returns
    -------
    sensor_msgs.msg.Image
        Unpadded (``step = width * bytes per pixel``), little-endian.
    """
    if encoding not in IMAGE_ENCODINGS:
        raise ValueError(
            f"encoding {encoding!r} is not supported (supported: {', '.join(IMAGE_ENCODINGS)})"
        )
    base, channels = IMAGE_ENCODINGS[encoding]
    a = np.asarray(array)
    want = "(H, W)" if channels == 1 else f"(H, W, {channels})"
    if (channels == 1 and a.ndim != 2) or (
        channels > 1 and (a.ndim != 3 or a.shape[2] != channels)
    ):
        raise ValueError(f"array for encoding {encoding} must have shape {want}, got {a.shape}")
    if base == "f4":
        if a.dtype.kind != "f":
            raise TypeError(f"array for encoding {encoding} must be floating point, got {a.dtype}")
    elif a.dtype != np.dtype(base):
        raise TypeError(f"array for encoding {encoding} must be {np.dtype(base)}, got {a.dtype}")
    a = np.ascontiguousarray(a, dtype="<" + base)
    msg = Image()
    msg.header = copy_header(header)
    msg.height, msg.width = int(a.shape[0]), int(a.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(a.shape[1] * a.itemsize * channels)
    msg.data = to_byte_array(a)
    return msg


def depth_image_to_metres(image) -> np.ndarray:
    """Depth image (message or array) -> (H, W) float32 metres, NaN = no reading.

    Parameters
    ----------
    image : sensor_msgs.msg.Image or ndarray
        ``16UC1`` / ``mono16`` (uint16 millimetres, 0 = no reading) or
        ``32FC1`` (float metres, NaN/inf/0 = no reading).  An array: uint16 is
        millimetres, a float array is metres.

    Returns
    -------
    (H, W) float32 ndarray
    """
    if isinstance(image, Image):
        if image.encoding not in ("16UC1", "mono16", "32FC1"):
            raise ValueError(
                f"Image.encoding {image.encoding!r} is not a depth encoding (16UC1, mono16, 32FC1)"
            )
        a = image_to_array(image)
    else:
        a = np.asarray(image)
        if a.ndim != 2:
            raise ValueError(f"image must be a (H, W) array, got shape {a.shape}")
    if a.dtype == np.uint16:
        out = a.astype(np.float32) * np.float32(0.001)
        out[a == 0] = np.nan
        return out
    if a.dtype.kind == "f":
        out = a.astype(np.float32, copy=True)
        out[~np.isfinite(out) | (out <= 0)] = np.nan
        return out
    raise TypeError(f"image must be uint16 millimetres or float metres, got {a.dtype}")
