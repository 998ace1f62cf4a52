"""NaN filling of a depth image before filtering (normalized convolution on a pyramid).

:func:`fill_nan` gives the Frangi filter (:mod:`.vesselness`) and the key-part
descriptors a NaN-free depth image: holes take a blend of the nearby valid
depth, valid pixels are kept.  Per pyramid level: 3 x 3 normalized box
averages (``cv2.blur`` of the zero-filled values and of the 0/1 weights, their
ratio); where the 3 x 3 window holds no valid pixel, the level below
(``cv2.resize`` INTER_AREA to half size, same rule, INTER_LINEAR back up)
fills in.

The per-pixel steps (ratio, selection, the weights of the next level) run in
numba loops, one pass each, in float32 with the same operations as the
numpy expressions they replace (``num / max(den, 1e-12)`` where ``den > 0``,
else 0), so the result is bit for bit the earlier numpy version's (tested);
the values are not multiplied by the weights before filtering because the
values are already 0 where the weight is 0 and the weights are 0 or 1.
"""

from __future__ import annotations

import cv2
import numpy as np
from numba import njit

__all__ = ["fill_nan"]

_EPS = np.float32(1e-12)


@njit(cache=True, nogil=True)
def _split(d, missing, value, weight):
    """value = d where valid else 0, weight = 1 / 0; returns (any valid, all valid).

    Valid: finite and not ``missing`` (None: no extra missing pixels).
    """
    h, w = d.shape
    zero = np.float32(0.0)
    one = np.float32(1.0)
    anyv = False
    allv = True
    for i in range(h):
        for j in range(w):
            x = d[i, j]
            if np.isfinite(x) and (missing is None or not missing[i, j]):
                value[i, j] = x
                weight[i, j] = one
                anyv = True
            else:
                value[i, j] = zero
                weight[i, j] = zero
                allv = False
    return anyv, allv


@njit(cache=True, nogil=True)
def _ratio(num, den, out, out_weight):
    """out = num / max(den, 1e-12) where den > 0 else 0; out_weight = (den > 0) as 1 / 0."""
    h, w = num.shape
    zero = np.float32(0.0)
    one = np.float32(1.0)
    for i in range(h):
        for j in range(w):
            dn = den[i, j]
            if dn > 0:
                out[i, j] = num[i, j] / max(dn, _EPS)
                out_weight[i, j] = one
            else:
                out[i, j] = zero
                out_weight[i, j] = zero


@njit(cache=True, nogil=True)
def _fill_holes(value, weight, num, den, out):
    """out = value where weight > 0; at holes num / max(den, 1e-12), 0 where den is 0.

    Returns True when no hole has ``den == 0`` (a valid pixel always has
    ``den > 0``: its own weight is in its window).  The division is done at
    the holes only, the only pixels where its result is used.
    """
    h, w = value.shape
    full = True
    for i in range(h):
        for j in range(w):
            if weight[i, j] > 0:
                out[i, j] = value[i, j]
            else:
                dn = den[i, j]
                if dn > 0:
                    out[i, j] = num[i, j] / max(dn, _EPS)
                else:
                    out[i, j] = np.float32(0.0)
                    full = False
    return full


@njit(cache=True, nogil=True)
def _patch(out, den, up):
    """out = up where den == 0 (holes with no valid pixel in their 3 x 3 window)."""
    h, w = out.shape
    for i in range(h):
        for j in range(w):
            if not den[i, j] > 0:
                out[i, j] = up[i, j]


def fill_nan(depth, mask=None, max_iterations=64):
    """NaN-free copy of a depth image for filtering (normalized-convolution fill).

    Holes are filled from the valid neighbourhood by repeated normalized 3 x 3
    box averages on a pyramid (downscale until holes vanish, upsample the
    coarse fill back): a cheap inpainting that keeps valid pixels unchanged.

    Parameters
    ----------
    depth : (H, W) float ndarray
        Depth (any unit); NaN / inf where missing.
    mask : (H, W) bool ndarray or None
        Optional: pixels where the depth must be treated as missing as well
        (e.g. outside the garment).  None: only non-finite pixels are missing.
    max_iterations : int
        Cap of pyramid levels.

    Returns
    -------
    (H, W) float32 ndarray
        Equal to ``depth`` at valid pixels; holes hold a smooth blend of the
        nearby valid depth.  All-missing input gives all zeros.
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise ValueError(f"depth must be 2-D (H, W), got shape {d.shape}")
    if not np.issubdtype(d.dtype, np.floating):
        raise TypeError(f"depth must be floating point, got {d.dtype}")
    d = np.ascontiguousarray(d, dtype=np.float32)
    missing = None
    if mask is not None:
        missing = np.asarray(mask, dtype=bool)
        if missing.shape != d.shape:
            raise ValueError(f"mask must have shape {d.shape}, got {missing.shape}")
    value = np.empty_like(d)
    weight = np.empty_like(d)
    anyv, allv = _split(d, missing, value, weight)
    if allv:
        return np.array(d, dtype=np.float32)  # a copy, as for the other cases
    if not anyv:
        return np.zeros(d.shape, np.float32)
    return _fill_level(value, weight, max_iterations)


def _fill_level(value, weight, levels):
    """Normalized convolution on a pyramid: the blurred values over the blurred weights fill holes.

    ``value`` is 0 where ``weight`` (0 or 1) is 0; returns ``value`` where
    ``weight`` is 1 and the fill elsewhere, (H, W) float32.
    """
    num = cv2.blur(value, (3, 3), borderType=cv2.BORDER_REFLECT)
    den = cv2.blur(weight, (3, 3), borderType=cv2.BORDER_REFLECT)
    h, w = value.shape
    out = np.empty_like(value)
    if _fill_holes(value, weight, num, den, out) or levels <= 0 or min(h, w) < 2:
        return out
    # coarse level: average of valid values (area-weighted)
    sh, sw = (h + 1) // 2, (w + 1) // 2
    cnum = cv2.resize(value, (sw, sh), interpolation=cv2.INTER_AREA)
    cden = cv2.resize(weight, (sw, sh), interpolation=cv2.INTER_AREA)
    cval = np.empty_like(cnum)
    cweight = np.empty_like(cnum)
    _ratio(cnum, cden, cval, cweight)
    coarse = _fill_level(cval, cweight, levels - 1)
    _patch(out, den, cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR))
    return out
