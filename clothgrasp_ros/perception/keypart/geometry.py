"""Geometry of a key-part mask: its outer contour, centre and extreme points.

What the grasp rules of :mod:`.grasp` (Algorithms 2 and 3 of Martínez &
Ruiz-del-Solar, arXiv 1706.06694, Sec. 3.3) and :mod:`.grasp_improved` derive
from the mask alone, so that grasp_node (which receives only the mask) and
the offline detector agree.  All pixel coordinates are (row, col) = ``rc``.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["as_bool_mask", "outer_contour", "neck_geometry", "contour_extremes", "region_contour"]


def as_bool_mask(keypart_mask, name="keypart_mask"):
    """``keypart_mask != 0`` as (H, W) bool.

    Raises
    ------
    ValueError
        Not 2-D.
    TypeError
        Neither bool nor integer.
    """
    m = np.asarray(keypart_mask)
    if m.ndim != 2:
        raise ValueError(f"{name} must be a 2-D (H, W) array, got shape {m.shape}")
    if m.dtype != bool and not np.issubdtype(m.dtype, np.integer):
        raise TypeError(
            f"{name} must be bool or an integer label-coded image, got dtype {m.dtype}"
        )
    return m != 0


def outer_contour(m):
    """Largest outer contour of a bool mask, (M, 2) int64 (row, col), or None."""
    cs, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return None
    # Largest by enclosed area; ties (e.g. single pixels) by the number of points.
    best = max(cs, key=lambda c: (cv2.contourArea(c), len(c)))
    return best.reshape(-1, 2)[:, ::-1].astype(np.int64)  # OpenCV (x, y) -> (row, col)


def neck_geometry(keypart_mask):
    """Outer contour of the key part and its centre.

    Parameters
    ----------
    keypart_mask : (H, W) bool or integer (non-zero = key part)

    Returns
    -------
    contour_rc : (M, 2) int64
        The outer boundary (``cv2.findContours``, ``RETR_EXTERNAL``, every
        boundary pixel) of the largest connected part, in (row, col), in
        OpenCV's order; M = 0 for an empty mask.
    centre_rc : (2,) float64
        The area centroid of the polygon the outer contour encloses (its
        moments m10/m00, m01/m00): for a collar band around the neck opening
        this is the opening's centre even though the band itself has a hole
        there, and for a partly visible (C-shaped) band it stays inside the
        opening.  A degenerate contour (zero area: a line or a pixel) gives
        the mean of its points; an empty mask gives (NaN, NaN).
    """
    m = as_bool_mask(keypart_mask)
    contour = outer_contour(m)
    if contour is None:
        return np.empty((0, 2), np.int64), np.full(2, np.nan)
    mom = cv2.moments(contour[:, ::-1].astype(np.float32).reshape(-1, 1, 2))
    if abs(mom["m00"]) > 1e-9:
        centre = np.array([mom["m01"] / mom["m00"], mom["m10"] / mom["m00"]])
    else:
        centre = contour.mean(axis=0).astype(np.float64)
    return contour, centre


def contour_extremes(keypart_mask, end_tol=1.5):
    """The two extreme points of the key part's outer contour (the waistband ends).

    The principal (major) axis of the mask's pixels (PCA of their (row, col));
    the outer contour points are projected on it, and each extreme is the mean
    of the contour points within ``end_tol`` pixels of the smallest / largest
    projection, i.e. the middle of each end of the band rather than one of its
    corners.  Ordered by column, then row (the left end first).

    Parameters
    ----------
    keypart_mask : (H, W) bool or integer
    end_tol : float >= 0, pixels

    Returns
    -------
    (2, 2) float64 (row, col), or None for an empty mask.
    """
    m = as_bool_mask(keypart_mask)
    if float(end_tol) < 0:
        raise ValueError(f"end_tol must be >= 0, got {end_tol!r}")
    contour = outer_contour(m)
    if contour is None:
        return None
    pts = np.argwhere(m).astype(np.float64)
    mean = pts.mean(axis=0)
    cov = np.cov((pts - mean).T) if len(pts) > 1 else np.eye(2)
    w, v = np.linalg.eigh(cov)
    axis = v[:, np.argmax(w)]
    proj = (contour - mean) @ axis
    lo = contour[proj <= proj.min() + end_tol].mean(axis=0)
    hi = contour[proj >= proj.max() - end_tol].mean(axis=0)
    ends = np.array([lo, hi])
    order = np.lexsort((ends[:, 0], ends[:, 1]))
    return ends[order]


def region_contour(region, fallback):
    """Outer contour of a region (its largest part) as (M, 2) float64 (row, col), or ``fallback``.

    Parameters
    ----------
    region : (H, W) bool
    fallback : (K, 2) float64
        Returned when the region's contour has fewer than 3 points.
    """
    contour, _ = neck_geometry(region)
    return contour.astype(np.float64) if len(contour) >= 3 else fallback
