"""Wrinkle candidates and the garment roughness index (stages 9 and 10).

Martínez & Ruiz-del-Solar (arXiv 1706.06694), Sec. 3.2: the multiscale Frangi
vesselness of the depth image highlights wrinkles; its local maxima on the
garment are the wrinkle candidates (the points Algorithms 2 and 3 choose the
grasp points from), and a roughness index of the garment is either the entropy
or the mean of the vesselness over the garment area.

``wrinkle_candidates`` returns exactly the peaks of
``skimage.feature.peak_local_max(v, min_distance, threshold_rel=...,
num_peaks=max_candidates, exclude_border=...)`` on ``v`` = the vesselness
inside the garment and 0 outside, but uses ``cv2.dilate`` as the maximum filter
and a greedy spacing step on the few non-maximum-suppressed peaks
(``test/test_wrinkles.py`` checks equality with ``peak_local_max`` on random images).
"""

from __future__ import annotations

import math

import numpy as np

from ..peaks import peak_local_max

__all__ = ["wrinkle_candidates", "roughness"]


def _check_pair(vesselness, garment_mask):
    v = np.asarray(vesselness)
    if v.ndim != 2:
        raise ValueError(f"vesselness must be a 2-D (H, W) array, got shape {v.shape}")
    if not np.issubdtype(v.dtype, np.number) or np.issubdtype(v.dtype, np.complexfloating):
        raise TypeError(f"vesselness must be a real numeric array, got dtype {v.dtype}")
    if garment_mask is None:
        m = np.ones(v.shape, dtype=bool)
    else:
        m = np.asarray(garment_mask)
        if m.shape != v.shape:
            raise ValueError(
                f"garment_mask must have the shape of vesselness {v.shape}, got {m.shape}"
            )
        if m.dtype != bool:
            raise TypeError(f"garment_mask must be a bool array, got dtype {m.dtype}")
    return v, m


def wrinkle_candidates(
    vesselness,
    garment_mask,
    min_distance=5,
    max_candidates=50,
    threshold_rel=0.1,
    exclude_border=False,
):
    """Local maxima of the vesselness on the garment (stage 9).

    Parameters
    ----------
    vesselness : (H, W) float array
        Frangi vesselness (>= 0); NaN is treated as 0.
    garment_mask : (H, W) bool array or None
        Garment pixels; None means the whole image.  Outside it the vesselness
        is set to 0, so no candidate lies outside the garment.
    min_distance : int, >= 1
        Peaks are maxima of a (2 min_distance + 1)^2 window and at least
        ``min_distance`` pixels apart (Chebyshev), as ``peak_local_max``.
    max_candidates : int, >= 1, or None
        At most that many peaks (the highest); None: no cap.
    threshold_rel : float in [0, 1]
        A peak is strictly above ``threshold_rel * max`` (and above the minimum).
    exclude_border : bool or int
        As ``peak_local_max`` (True: ``min_distance``; False: keep border peaks).

    Returns
    -------
    rc : (N, 2) int64
        (row, col) of the peaks, sorted by decreasing score (ties: row-major).
    scores : (N,) float64
        Vesselness at the peaks.
    """
    v, m = _check_pair(vesselness, garment_mask)
    if (
        isinstance(min_distance, bool)
        or not isinstance(min_distance, (int, np.integer))
        or min_distance < 1
    ):
        raise ValueError(f"min_distance must be an integer >= 1, got {min_distance!r}")
    if max_candidates is not None and (
        not isinstance(max_candidates, (int, np.integer)) or max_candidates < 1
    ):
        raise ValueError(f"max_candidates must be an integer >= 1 or None, got {max_candidates!r}")
    if not (0.0 <= float(threshold_rel) <= 1.0):
        raise ValueError(f"threshold_rel must be in [0, 1], got {threshold_rel!r}")
    dtype = np.float32 if v.dtype == np.float32 else np.float64
    img = np.where(m & np.isfinite(v), v, 0).astype(dtype, copy=False)
    empty = (np.empty((0, 2), dtype=np.int64), np.empty(0, dtype=np.float64))
    if img.size == 0:
        return empty
    # Threshold exactly as skimage.feature.peak._get_threshold.
    threshold = max(img.min(), float(threshold_rel) * img.max())
    if exclude_border is True:
        bw = int(min_distance)
    elif exclude_border is False:
        bw = 0
    else:
        bw = int(exclude_border)
    off = np.zeros(2, np.int64)
    if bw == 0 and threshold >= 0:
        # The peaks lie on the mask (outside it the image is 0, never above a threshold >= 0):
        # its bounding box grown by one pixel (whose rim is 0 too, so the replicated border adds
        # nothing) has the same peaks, order and ties as the whole image.
        rows = np.flatnonzero(m.any(axis=1))
        if rows.size == 0:
            return empty
        cols = np.flatnonzero(m[rows[0] : rows[-1] + 1].any(axis=0))
        r0, c0 = max(int(rows[0]) - 1, 0), max(int(cols[0]) - 1, 0)
        img = img[r0 : int(rows[-1]) + 2, c0 : int(cols[-1]) + 2]
        off[:] = (r0, c0)
    coords = peak_local_max(img, int(min_distance), threshold, max_candidates, exclude_border=bw)
    if len(coords) == 0:
        return empty
    return coords + off, img[coords[:, 0], coords[:, 1]].astype(np.float64)


def roughness(vesselness, garment_mask, bins=64, value_range=(0.0, 1.0)):
    """Roughness index of the garment, both variants of the paper (stage 10).

    - ``entropy``: Shannon entropy, in nats, of the histogram of the
      vesselness values over the garment area: ``bins`` equal bins over
      ``value_range``; bin index ``floor((v - lo) / (hi - lo) * bins)``
      clipped to [0, bins - 1] (values outside the range go to the end bins);
      ``-sum p log p`` over non-empty bins.  The default range (0, 1) is the
      range of the Frangi vesselness, so the index is comparable across
      frames; ``value_range=None`` uses [min, max] of the garment's values.
    - ``mean``: the mean vesselness over the garment area.

    Parameters
    ----------
    vesselness : (H, W) float array
        Vesselness image; NaN pixels are left out.
    garment_mask : (H, W) bool array or None
        Garment area; None: the whole image.
    bins : int, >= 1
    value_range : (lo, hi) with hi > lo, or None

    Returns
    -------
    dict
        ``{"entropy": float, "mean": float, "count": int}``; entropy and mean
        are NaN when the garment area holds no finite value.
    """
    v, m = _check_pair(vesselness, garment_mask)
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise ValueError(f"bins must be an integer >= 1, got {bins!r}")
    vals = v[m].astype(np.float64)
    vals = vals[np.isfinite(vals)]
    n = int(vals.size)
    if n == 0:
        return {"entropy": math.nan, "mean": math.nan, "count": 0}
    if value_range is None:
        lo, hi = float(vals.min()), float(vals.max())
    else:
        if len(value_range) != 2:
            raise ValueError(f"value_range must be (lo, hi) or None, got {value_range!r}")
        lo, hi = float(value_range[0]), float(value_range[1])
        if not hi > lo:
            raise ValueError(f"value_range must have hi > lo, got {value_range!r}")
    if hi > lo:
        idx = np.floor((vals - lo) / (hi - lo) * bins).astype(np.int64)
        idx = np.clip(idx, 0, bins - 1)
        counts = np.bincount(idx, minlength=bins)
    else:  # value_range=None on a constant garment: one bin
        counts = np.array([n])
    p = counts[counts > 0] / n
    entropy = float(-(p * np.log(p)).sum()) + 0.0  # + 0.0: no -0.0
    return {"entropy": entropy, "mean": float(vals.mean()), "count": n}
