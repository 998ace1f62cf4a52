"""Local maxima of an image: ``skimage.feature.peak_local_max`` rebuilt on ``cv2.dilate``.

Both kinds of candidates of the method are such maxima: the key-part
candidates (entropy maxima, stage 4) and the wrinkle candidates (vesselness
maxima, stage 9).  ``cv2.dilate`` replaces scipy's maximum filter.
The peaks and their order are those of scikit-image 0.26 (tested against it).
"""

from __future__ import annotations

import cv2
import numpy as np
from numba import njit

__all__ = ["peak_local_max"]


def peak_local_max(img, min_distance, threshold, num_peaks=None, exclude_border=0):
    """Peaks of ``img`` as ``skimage.feature.peak_local_max(img, min_distance,
    threshold_abs=threshold, exclude_border=exclude_border, num_peaks=num_peaks)``.

    Parameters
    ----------
    img : (H, W) float32 or float64 ndarray
        Finite values (put masked-out pixels below every value first).
    min_distance : int >= 1
        Peaks are maxima of a ``(2 min_distance + 1)`` square window and at
        least ``min_distance`` pixels apart (Chebyshev), the highest kept first.
    threshold : float
        A peak is strictly above it (compared in float64).
    num_peaks : int or None
        At most this many peaks; None: no cap.
    exclude_border : int
        Width (pixels) of the border where no peak is reported; 0: none.

    Returns
    -------
    (N, 2) int64 ndarray
        (row, col) of the peaks, highest first (ties in row-major order).
    """
    size = 2 * int(min_distance) + 1
    if img.size == 1:
        peak = img > np.float64(threshold)
    else:
        # A square footprint; BORDER_REPLICATE is scipy's mode 'nearest'.
        imax = cv2.dilate(img, np.ones((size, size), np.uint8), borderType=cv2.BORDER_REPLICATE)
        peak = img == imax
        if peak.all():  # skimage: a trivial (constant) image has no peak
            return np.zeros((0, 2), np.int64)
        peak &= img > np.float64(threshold)
    bw = int(exclude_border)
    if bw > 0:
        peak[:bw] = False
        peak[-bw:] = False
        peak[:, :bw] = False
        peak[:, -bw:] = False
    coords = np.argwhere(peak)
    if coords.size == 0:
        return np.zeros((0, 2), np.int64)
    order = np.argsort(-img[coords[:, 0], coords[:, 1]], kind="stable")
    coords = np.ascontiguousarray(coords[order], dtype=np.int64)
    max_out = len(coords) if num_peaks is None else int(num_peaks)
    return coords[_greedy_spacing(coords, int(min_distance), max_out)]


@njit(cache=True)
def _greedy_spacing(coords, spacing, max_out):
    """skimage's ``_ensure_spacing`` with the Chebyshev norm: in order, a point
    is kept unless a kept point lies at distance < spacing; at most ``max_out``."""
    n = coords.shape[0]
    keep = np.zeros(n, np.bool_)
    kept = np.empty(max(max_out, 1), np.int64)
    nk = 0
    for i in range(n):
        if nk >= max_out:
            break
        ok = True
        for t in range(nk):
            k = kept[t]
            if max(abs(coords[i, 0] - coords[k, 0]), abs(coords[i, 1] - coords[k, 1])) < spacing:
                ok = False
                break
        if ok:
            keep[i] = True
            kept[nk] = i
            nk += 1
    return keep
