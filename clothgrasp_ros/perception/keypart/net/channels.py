"""The net's input channels and per-pixel labels, at its training resolution.

The channels are what a Kinect gives robustly, all computed from the
:class:`~clothgrasp_ros.perception.results.Frame` of the scene stages:

* ``height``: metres above the table plane (``Frame.plane``; without a plane,
  above the median depth of the pixels off the garment), 0 where no depth;
* ``nx``, ``ny``, ``nz``: the garment's unit normals, 0 off the garment outline;
* ``dr``, ``dg``, ``db``: the colour less the table's (the median colour off the
  garment outline), in [-1, 1];
* ``outline``: 1 on the garment outline, 0 elsewhere.

Each is averaged over the pixels of a block where it is defined
(``cv2.INTER_AREA`` of value and validity), so dropouts do not pull a block
toward 0.  The labels are :data:`CLASSES` codes: the filled key-part polygon
(when visible), the garment, the table.  A frame of another aspect ratio
than the net's 4:3 is seen at the scale of a 4:3 frame, its longer side
longer (:func:`content_box`; the net is fully convolutional), not squeezed.
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import cv2
import numpy as np

from ... import labels as L
from ...results import Frame
from ...scene.segmentation import bounding_box

__all__ = [
    "CHANNELS",
    "CLASSES",
    "GARMENTS",
    "KEYPART_CLASSES",
    "RESOLUTION",
    "content_box",
    "fit_size",
    "frame_channels",
    "frame_part",
    "label_image",
    "resize_valid",
]

#: Input channel names, in the net's input order.
CHANNELS = ("height", "nx", "ny", "nz", "dr", "dg", "db", "outline")
#: Output class names, in the net's output order (the code of a pixel is its index).
CLASSES = ("table", "garment", L.NECK_SHIRT, L.NECK_TSHIRT, L.WAIST)
#: The classes that are key parts (codes 2, 3, 4).
KEYPART_CLASSES = CLASSES[2:]
#: The garment head's classes (a net with one, :mod:`.unet`), in its output order: what
#: lies on the table, a sample's ``class`` (``none``: a textile, no key part at all).
GARMENTS = (L.NONE,) + tuple(L.GARMENT_OF_LABEL[k] for k in L.KEYPART_LABELS)
#: Default training resolution (width, height): a quarter of the Kinect's 640 x 480.
RESOLUTION = (160, 120)
#: Heights above this (m) are clipped: a garment on a table stands a few cm at most.
MAX_HEIGHT_M = 0.15


def resize_valid(values: np.ndarray, valid: np.ndarray, size: Tuple[int, int]) -> np.ndarray:
    """Block mean of ``values`` over its ``valid`` pixels, at ``size``.

    Parameters
    ----------
    values : (H, W) or (H, W, K) float32
        Any value where ``valid`` is False (it is ignored).
    valid : (H, W) bool
    size : (width, height) int

    Returns
    -------
    (h, w) or (h, w, K) float32
        0 in blocks without a valid pixel.
    """
    w, h = size
    H, W = valid.shape
    if H % h == 0 and W % w == 0 and (H, W) != (h, w):
        # Whole blocks (a 640 x 480 frame at 160 x 120): INTER_AREA is each block's mean, so
        # only the blocks over the valid pixels' bounding box need it (the normals: the
        # garment's box), the others are 0; bit for bit the full frame's, measured.
        box = bounding_box(valid)
        if box is None:
            return np.zeros((h, w) + values.shape[2:], np.float32)
        by, bx = H // h, W // w
        r0, r1 = box[0] // by, -(-box[1] // by)
        c0, c1 = box[2] // bx, -(-box[3] // bx)
        if (r1 - r0) * (c1 - c0) < h * w:
            out = np.zeros((h, w) + values.shape[2:], np.float32)
            rows, cols = slice(r0 * by, r1 * by), slice(c0 * bx, c1 * bx)
            out[r0:r1, c0:c1] = _block_mean(
                values[rows, cols], valid[rows, cols], (c1 - c0, r1 - r0)
            )
            return out
    return _block_mean(values, valid, size)


def _block_mean(values: np.ndarray, valid: np.ndarray, size: Tuple[int, int]) -> np.ndarray:
    """:func:`resize_valid` over the whole of ``values``."""
    # cv2.copyTo: the same values as np.where(valid, values, 0), 10 times faster on
    # (480, 640, 3) (0.25 against 2.6 ms, measured)
    v = np.zeros(values.shape, np.float32)
    cv2.copyTo(np.ascontiguousarray(values, np.float32), valid.view(np.uint8), v)
    w = valid.astype(np.float32)
    num = cv2.resize(v, size, interpolation=cv2.INTER_AREA)
    den = cv2.resize(w, size, interpolation=cv2.INTER_AREA)
    if num.ndim == 3:
        den = den[..., None]
    return np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0).astype(np.float32)


def _height(frame: Frame, outline: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """(H, W) float32 height above the table (m) and (H, W) bool where it is defined."""
    xyz = frame.cloud.xyz
    # a point with depth but a NaN x or y has no height either (it would spread NaN through
    # the net); the cloud's cached validity, 0.26 ms a frame less than isfinite(z) here
    valid = frame.cloud.valid
    if frame.plane is not None:
        # a x + b y + c z + d per pixel: cv2.transform, 0.35 ms on 640 x 480 where numpy's
        # (N, 3) @ (3,) took 1-9 ms (measured); within 5e-7 m of it
        m = np.asarray(frame.plane, np.float32).reshape(1, 4)
        h = cv2.transform(np.ascontiguousarray(xyz, np.float32), m)
    else:
        z = xyz[..., 2].ravel()
        off = (valid & ~outline).ravel()
        ref = float(np.median(z[off])) if off.any() else float(np.max(z[valid.ravel()], initial=0))
        h = np.float32(ref) - z
    # NaN where there is no depth (resize_valid leaves those pixels out)
    h = np.clip(h.reshape(valid.shape), 0.0, MAX_HEIGHT_M).astype(np.float32, copy=False)
    return h, valid


def _relative_colour(frame: Frame, outline_small: np.ndarray, size: Tuple[int, int]) -> np.ndarray:
    """(h, w, 3) float32 block-mean colour less the table's median colour, in [-1, 1].

    The table's colour: the median of the blocks that lie wholly off the
    outline (``outline_small`` 0; of all blocks when fewer than 16 do); 0
    without colour.  The blocks are averaged on the uint8 image (rounded to
    whole levels, 0.002 at most from the float mean) and the median is taken
    over blocks, not pixels: 5.8 -> 0.4 ms on a 640 x 480 frame, measured.
    """
    rgb = frame.cloud.rgb
    if rgb is None:
        return np.zeros((size[1], size[0], 3), np.float32)
    small = cv2.resize(np.ascontiguousarray(rgb, np.uint8), size, interpolation=cv2.INTER_AREA)
    off = outline_small.ravel() <= 0.0
    flat = small.reshape(-1, 3)
    table = _median_levels(flat[off] if np.count_nonzero(off) >= 16 else flat)
    return (small.astype(np.float32) * _LEVEL - table).astype(np.float32)


_LEVEL = np.float32(1.0 / 255.0)


def _median_levels(levels: np.ndarray) -> np.ndarray:
    """(3,) float32 median of (N, 3) uint8 levels, as ``np.median(levels * (1/255), axis=0)``.

    From each channel's histogram instead of a sort: the same float32 values (the
    two middle levels' scaled mean for an even N; checked against ``np.median``
    on random sets), 0.8 -> 0.35 ms on 19,200 blocks, measured.
    """
    n = len(levels)
    out = np.empty(3, np.float32)
    for c in range(3):
        cdf = np.cumsum(np.bincount(levels[:, c], minlength=256))
        lo = int(np.searchsorted(cdf, (n - 1) // 2, side="right"))
        hi = int(np.searchsorted(cdf, n // 2, side="right"))
        a = np.float32(lo) * _LEVEL
        # np.median's mean of the two middle values, in float32 as it takes it
        out[c] = a if lo == hi else np.mean(np.array([a, np.float32(hi) * _LEVEL], np.float32))
    return out


def content_box(shape: Tuple[int, int], size: Tuple[int, int] = RESOLUTION):
    """Where a frame lies in the net's input: at the scale of a 4:3 frame, its proportions kept.

    The net was trained on 4:3 frames (the Kinect's 640 x 480) at ``size``
    (160 x 120: 4 frame pixels a net pixel).  A frame of another aspect
    ratio (a 16:9 camera's 848 x 480 or 1280 x 720, a Kinect v2's 512 x 424)
    is scaled as a 4:3 frame of its height (a wider frame) or of its width
    (a taller one) would be, whichever is the larger scale: that side fills
    the net's, and the input grows along the other (rounded up to a multiple of 8, the
    net's three levels, with empty rows or columns on both sides: all
    channels 0, as a block without a valid pixel).  Measured on the tuning
    tenths made 16:9 by empty columns (docs/accuracy.md): this located 77 of
    83 procedural and 45 of 89 physics key parts (78 and 48 at 4:3), where
    squeezing the frame into 160 x 120 located 73 and 38.

    Parameters
    ----------
    shape : (int, int)
        (H, W) of the frame, pixels.
    size : (width, height) int
        The net's resolution (a multiple of 8 each).

    Returns
    -------
    (top, left, rows, cols, input_rows, input_cols) int
        The frame's rows ``top:top + rows`` and columns ``left:left + cols``
        of an input ``input_rows`` x ``input_cols``; a 4:3 frame fills ``size``.
    """
    H, W = (int(v) for v in shape)
    w, h = (int(v) for v in size)
    if H * w == W * h:
        return 0, 0, h, w, h, w
    if W * h > H * w:  # wider than the net: its rows at the net's
        rows, cols = h, max(1, int(round(W * h / H)))
    else:  # taller: its columns at the net's
        rows, cols = max(1, int(round(H * w / W))), w
    in_rows, in_cols = 8 * -(-rows // 8), 8 * -(-cols // 8)
    return (in_rows - rows) // 2, (in_cols - cols) // 2, rows, cols, in_rows, in_cols


def _placed(shape, size, make, fill=0):
    """``make((cols, rows))`` placed where :func:`content_box` puts the frame."""
    top, left, rows, cols, in_rows, in_cols = content_box(shape, size)
    inner = make((cols, rows))
    if (rows, cols) == (in_rows, in_cols):
        return inner
    out = np.full(inner.shape[:-2] + (in_rows, in_cols), fill, inner.dtype)
    out[..., top : top + rows, left : left + cols] = inner
    return out


def frame_part(a: np.ndarray, shape, size: Tuple[int, int] = RESOLUTION) -> np.ndarray:
    """The frame's part of a net-sized array (:func:`_placed`'s inverse; ``a`` itself at 4:3).

    ``a``: (..., input_rows, input_cols), e.g. the net's (K, h, w) output for
    a frame of (H, W) ``shape``.
    """
    top, left, rows, cols, in_rows, in_cols = content_box(shape, size)
    if (rows, cols) == (in_rows, in_cols):
        return a
    return np.ascontiguousarray(a[..., top : top + rows, left : left + cols])


def fit_size(x: np.ndarray, y: np.ndarray, size: Tuple[int, int]):
    """An example of another size cut or padded to the training examples', for training.

    Parameters
    ----------
    x : (C, h', w') float32
        :func:`frame_channels` of a frame of another aspect ratio.
    y : (h', w') uint8
        Its :func:`label_image`.
    size : (width, height) int
        The training examples' size (the net's resolution).

    Returns
    -------
    (C, h, w) float32, (h, w) uint8
        Along a longer side, the ``w`` (or ``h``) pixels centred on the labelled
        garment (code > 0; the middle without one), kept within the example;
        along a shorter side, centred with empty pixels (0, the table) on both
        sides.
    """
    for axis, n in ((-1, int(size[0])), (-2, int(size[1]))):
        m = x.shape[axis]
        if m < n:
            pad = [(0, 0)] * y.ndim
            pad[axis] = ((n - m) // 2, n - m - (n - m) // 2)
            x, y = np.pad(x, [(0, 0)] + pad), np.pad(y, pad)
        elif m > n:
            along = np.flatnonzero((y > 0).any(axis=1 if axis == -2 else 0))
            centre = (along[0] + along[-1] + 1) / 2.0 if len(along) else m / 2.0
            a = int(np.clip(round(centre - n / 2.0), 0, m - n))
            x, y = np.take(x, range(a, a + n), axis=axis), np.take(y, range(a, a + n), axis=axis)
    return np.ascontiguousarray(x), np.ascontiguousarray(y)


def frame_channels(
    frame: Frame, size: Tuple[int, int] = RESOLUTION, channels: Sequence[str] = CHANNELS
) -> np.ndarray:
    """The net's input of one frame, before normalisation.

    Parameters
    ----------
    frame : Frame
        The scene stages' output (any resolution, e.g. 640 x 480).
    size : (width, height) int
        The net's resolution.
    channels : sequence of str
        Names from :data:`CHANNELS`, in the order wanted (a net trained on some of
        them: only those are computed).

    Returns
    -------
    (len(channels), h, w) float32
        Height in metres, normals and colour unitless, outline 0-1; (h, w)
        :func:`content_box`'s input size (``size`` for a 4:3 frame).

    Raises
    ------
    ValueError
        ``channels`` names one that is not in :data:`CHANNELS`.
    """
    unknown = [c for c in channels if c not in CHANNELS]
    if unknown:
        raise ValueError(f"channels: unknown {unknown}, known {list(CHANNELS)}")
    return _placed(frame.shape, size, lambda fit: _channels(frame, fit, channels))


def _channels(frame: Frame, size: Tuple[int, int], channels: Sequence[str]) -> np.ndarray:
    """:func:`frame_channels` of a frame resized to ``size`` whole."""
    want = set(channels)
    outline = np.asarray(frame.garment_outline, bool)
    outline_small = cv2.resize(outline.astype(np.float32), size, interpolation=cv2.INTER_AREA)
    have = {"outline": outline_small}
    if "height" in want:
        height, valid = _height(frame, outline)
        have["height"] = resize_valid(height, valid, size)
    if want & {"nx", "ny", "nz"}:
        normals = np.asarray(frame.normals, np.float32)
        n_ok = np.isfinite(normals[..., 2]) & outline
        n = resize_valid(normals, n_ok, size)
        have.update(nx=n[..., 0], ny=n[..., 1], nz=n[..., 2])
    if want & {"dr", "dg", "db"}:
        c = _relative_colour(frame, outline_small, size)
        have.update(dr=c[..., 0], dg=c[..., 1], db=c[..., 2])
    out = np.empty((len(channels), size[1], size[0]), np.float32)
    for i, name in enumerate(channels):
        out[i] = have[name]
    return out


def label_image(
    keypart: Optional[dict],
    garment: np.ndarray,
    size: Tuple[int, int] = RESOLUTION,
) -> np.ndarray:
    """Per-pixel class codes of one labelled frame, at the net's resolution.

    Parameters
    ----------
    keypart : dict or None
        The sample JSON's ``keypart`` (``label``, ``polygon_uv``, ``visible``).
    garment : (H, W) bool
        The garment's pixels (the dataset's ``NAME_mask.png``, or the outline).
    size : (width, height) int

    Returns
    -------
    (h, w) uint8
        Codes into :data:`CLASSES`: 0 table, 1 garment, 2-4 the key part
        (its whole filled polygon, the neck's opening included); of
        :func:`frame_channels`' input size, the table in its empty pixels.
    """
    full = garment.astype(np.uint8)
    keypart = keypart or {}
    label = keypart.get("label")
    if label in KEYPART_CLASSES and keypart.get("visible", True):
        pts = np.rint(np.asarray(keypart.get("polygon_uv", []), np.float64)).astype(np.int32)
        if len(pts) >= 3:
            poly = np.zeros_like(full)
            cv2.fillPoly(poly, [pts.reshape(-1, 1, 2)], 1)
            full[poly.astype(bool)] = CLASSES.index(label)
    return _placed(
        full.shape, size, lambda fit: cv2.resize(full, fit, interpolation=cv2.INTER_NEAREST)
    )
