"""Geometry of a key-part mask: its outer contour, centre, extreme points and opening.

What the grasp rules of :mod:`clothgrasp_ros.perception.grasp` (Algorithms 2
and 3 of Martínez & Ruiz-del-Solar, arXiv 1706.06694, Sec. 3.3, and the
improved method) derive from the mask alone, so that grasp_node (which
receives only the mask) and the offline detector agree; a key-part detector
uses the same functions for the region it reports.  All pixel coordinates are
(row, col) = ``rc``.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..scene.segmentation import bounding_box

__all__ = [
    "as_bool_mask",
    "outer_contour",
    "neck_geometry",
    "contour_extremes",
    "region_contour",
    "mask_holes",
    "opening_frame",
    "region_frame",
    "padded_box",
    "frame_centroids_rc",
]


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


def mask_holes(mask: np.ndarray, min_area: int = 1):
    """Interior holes of a bool mask: background components not touching the image border.

    Parameters
    ----------
    mask : (H, W) bool
    min_area : int >= 1
        Smallest hole kept (pixels).

    Returns
    -------
    labels : (H, W) int32
        0 outside every kept hole, k >= 1 inside the k-th hole.
    areas : (K,) int64
        Area of hole k (index k - 1), pixels.
    centroids_rc : (K, 2) float64
        Centroid (row, col) of hole k.
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must be a 2-D (H, W) array, got shape {m.shape}")
    if m.dtype != bool:
        raise TypeError(f"mask must be a bool array, got dtype {m.dtype}")
    if isinstance(min_area, bool) or not isinstance(min_area, (int, np.integer)) or min_area < 1:
        raise ValueError(f"min_area must be an integer >= 1, got {min_area!r}")
    H, W = m.shape
    labels = np.zeros((H, W), np.int32)
    box = padded_box(m, 1)
    if box is None:  # no mask pixel: the background is one component, on the border
        return labels, np.zeros(0, np.int64), np.zeros((0, 2), np.float64)
    # Labelled on the mask's bounding box grown by one pixel (a key part is a small share of
    # the frame: 4.4 -> 0.3 ms on the real frames' neck regions).  The same holes: every
    # pixel outside the box is background that reaches the image border without entering
    # the box, so a component that touches the crop's border (its one-pixel frame, or the
    # image border where the box is clipped) is the outside in the whole frame too, and the
    # components inside the crop are the whole frame's, in the same raster order.
    r0, c0 = box[0].start, box[1].start
    crop = m[box]
    ch, cw = crop.shape
    n, lab, stats, cen = cv2.connectedComponentsWithStats((~crop).view(np.uint8), connectivity=4)
    x, y, w, h, a = (stats[:, i] for i in range(5))
    keep = (x > 0) & (y > 0) & (x + w < cw) & (y + h < ch) & (a >= int(min_area))
    keep[0] = False  # label 0: the pixels of the mask itself
    idx = np.flatnonzero(keep)
    lut = np.zeros(n, np.int32)
    lut[idx] = np.arange(1, len(idx) + 1, dtype=np.int32)
    labels[box] = lut[lab]
    area = a[idx].astype(np.int64)
    return labels, area, frame_centroids_rc(cen[idx], area, r0, c0)


def frame_centroids_rc(centroids_xy, areas, r0, c0):
    """The frame's (row, col) centroids of components that OpenCV labelled on a crop.

    ``cv2.connectedComponentsWithStats`` divides an integer sum of
    coordinates by the area: the crop's sums (exact integers, recovered from
    its centroids) moved by the crop's origin ``(r0, c0)`` give the bits that
    labelling the whole frame gives.

    Parameters
    ----------
    centroids_xy : (K, 2) float64, (x, y) = (col, row) on the crop, as OpenCV returns them
    areas : (K,) int, pixels
    r0, c0 : int, the crop's first row and column in the frame

    Returns
    -------
    (K, 2) float64 (row, col) in the frame
    """
    area = np.asarray(areas, np.int64)[:, None]
    sums = np.rint(np.asarray(centroids_xy, np.float64) * area) + np.array([c0, r0]) * area
    return (sums / area)[:, ::-1].astype(np.float64)


def padded_box(mask: np.ndarray, pad: int):
    """Slices (rows, cols) of the bounding box of ``mask``'s True pixels grown by ``pad``
    pixels on every side, its first row and column moved back to an even index, and
    clipped to the image; None when ``mask`` has none.

    The even start keeps OpenCV's 8-connected labelling, which scans 2 x 2 blocks from the
    image's corner, numbering a crop's components in the whole frame's order.
    """
    box = bounding_box(mask)
    if box is None:
        return None
    H, W = mask.shape
    r0, c0 = max(box[0] - pad, 0), max(box[2] - pad, 0)
    return (
        slice(r0 - r0 % 2, min(box[1] + pad, H)),
        slice(c0 - c0 % 2, min(box[3] + pad, W)),
    )


def opening_frame(keypart_mask, candidates_rc=None, min_elongation=1.15):
    """The neck opening inside a key-part mask: centre, half width, axes.

    The opening is the largest interior hole of the mask (the neck region is
    the collar band around the opening, the opening itself being off the
    garment).  Its lateral axis ``l`` is the major axis of the hole's pixels
    (a neck opening is wider than high) and its half width ``a`` is
    ``2 sqrt(var along l)`` (the semi-axis for a filled ellipse).  The up
    axis ``u`` is the minor axis, oriented away from the centroid of
    ``candidates_rc`` (wrinkle candidates cover the garment, so their
    centroid lies toward the body, below the neck); with no candidates its
    sign is arbitrary (the +row direction).  When the opening is round
    (``sqrt(lambda_max / lambda_min) < min_elongation``) and candidates are
    given, ``u`` is the direction from their centroid to the opening's centre
    instead (a round opening's axes are noise).

    Returns
    -------
    (centre_rc (2,), a float px, l (2,), u (2,)) float64, or None without a hole of >= 20 pixels.
    """
    m = as_bool_mask(keypart_mask)
    lab, areas, cen = mask_holes(m, 20)
    if len(areas) == 0:
        return None
    k = int(np.argmax(areas))
    box = padded_box(m, 1)  # the holes lie in the mask's bounding box
    pts = (np.argwhere(lab[box] == k + 1) + [box[0].start, box[1].start]).astype(np.float64)
    centre, cov, w, l_ax, u_ax, body = _pixel_axes(pts, candidates_rc)
    elong = float(np.sqrt(w[1] / w[0])) if w[0] > 0 else np.inf
    if body is not None and elong < min_elongation and np.linalg.norm(centre - body) > 0:
        # A round opening's axes are noise: "up" is then the direction from
        # the candidates' centroid to the opening.
        u_ax = (centre - body) / np.linalg.norm(centre - body)
        l_ax = np.array([-u_ax[1], u_ax[0]])
    a = 2.0 * float(np.sqrt(max(float(l_ax @ cov @ l_ax), 0.0)))
    return centre, a, l_ax, u_ax


def region_frame(keypart_mask, candidates_rc=None):
    """The key-part region's own frame: centre, half width, axes (a neck without its opening).

    The region's pixels as :func:`opening_frame` takes the opening's: the
    centre is their mean, the lateral axis ``l`` their major axis, the half
    width ``a = 2 sqrt(var along l)``, and the up axis ``u`` the minor axis,
    oriented away from the centroid of ``candidates_rc`` (toward the neck's
    edge, away from the body; the +row direction without candidates).  What
    the neck's grasp points are placed from where the region has no opening
    large enough (a net's neck region is often the collar band with the
    opening filled, or with a gap in it; :func:`..grasp.improved.neck_targets`).

    Returns
    -------
    (centre_rc (2,), a float px, l (2,), u (2,)) float64, or None for a region of fewer
    than 3 pixels.
    """
    m = as_bool_mask(keypart_mask)
    box = padded_box(m, 0)
    if box is None:
        return None
    pts = (np.argwhere(m[box]) + [box[0].start, box[1].start]).astype(np.float64)
    if len(pts) < 3:
        return None
    centre, _, w, l_ax, u_ax, _ = _pixel_axes(pts, candidates_rc)
    return centre, 2.0 * float(np.sqrt(max(float(w[1]), 0.0))), l_ax, u_ax


def _pixel_axes(pts, candidates_rc):
    """Centre, covariance, its eigenvalues (ascending), major axis ``l`` and minor axis ``u``
    of (N, 2) (row, col) pixels, and the candidates' centroid (None without any).

    ``u`` points away from the centroid (toward the neck's edge, away from the body), or
    along +row without candidates.
    """
    centre = pts.mean(axis=0)
    cov = np.cov((pts - centre).T)
    w, v = np.linalg.eigh(cov)
    l_ax, u_ax = v[:, 1], v[:, 0]
    body = None
    if candidates_rc is not None and len(candidates_rc):
        body = np.asarray(candidates_rc, np.float64).reshape(-1, 2).mean(axis=0)
        if float((centre - body) @ u_ax) < 0:
            u_ax = -u_ax
    elif u_ax[0] < 0:
        u_ax = -u_ax
    return centre, cov, w, l_ax, u_ax, body
