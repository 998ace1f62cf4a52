"""Garment segmentation from height above the table and colour against it.

The paper (Martínez & Ruiz-del-Solar, arXiv 1706.06694, Sec. 3) removes the
table plane and keeps what stands above it.  On real Kinect-class frames that
loses thin single layers (2-5 mm above the table, the sensor's noise) and
dark garments (little or no depth), and takes depth artefacts at the image
border for garment.  :func:`segment_garment_rgbd` therefore combines two
kinds of evidence, each a pixel mask:

* **height**: the smoothed height above the RANSAC table plane
  (:func:`.segmentation.fit_table_plane`), median 5 x 5 then mean 5 x 5;
* **colour**: :func:`.table_colour.colour_evidence` against the table's
  colour field (:func:`.table_colour.table_colour_model`).

A pixel is a *seed* when its colour evidence is >= ``colour_strong`` or it
stands higher than ``seed_height``; it is *garment-like* when its evidence is
>= ``colour_weak``, or it stands higher than ``min_height`` and its colour is
not plainly the table's (evidence >= ``colour_support``: depth and colour of
a re-projected frame are offset by a few pixels, so height alone must not
widen the mask beyond the cloth; unless most raised pixels lack garment
colour, ``LOW_CONTRAST``: then colour cannot tell the garment from the table
and height alone decides).  The garment is the union of the
garment-like components (8-connected, after an opening) that hold seeds and
at least ``min_tall_fraction`` of their area (and 100 pixels) standing
higher than ``seed_height``, away from the image border where depth is least
reliable: a patch of table that only *looks* different (a shading band, a
stain) stands nowhere above the table, and is dropped.  Components smaller
than ``min_area`` or than ``min_fraction`` of the largest are dropped.

Holes of the mask are filled when they are small, hold no valid depth, are
not table-coloured, or stand above the table on average (a shaded crease of
a light garment); a hole that shows the table (a neck opening, the gap
between the legs of pants) stays open, as in :func:`.segmentation.segment_garment`.

All masks are (H, W), pixels (row, col).
"""

from __future__ import annotations

import cv2
import numpy as np

from .segmentation import (
    _valid,
    _xyz_of,
    bounding_box,
    fit_table_plane,
    height_above_plane,
    label_components,
)
from .table_colour import colour_evidence, rgb_to_lab, table_colour_model

__all__ = ["table_plane", "segment_garment_rgbd", "components_within", "inner_mask"]

#: Pixels from the image border in which no height seed is taken (depth
#: edge artefacts of structured-light sensors).
BORDER_PX = 16

#: When more than this fraction of the pixels standing above ``seed_height``
#: are not garment-coloured, the garment has the table's colour and height
#: alone decides (``colour_support`` 0).  Real frames: at most 0.49 (a
#: re-projected frame's depth lies 5-25 px beside its colour); synthetic
#: grey-on-grey scenes: 0.6-0.97.
LOW_CONTRAST = 0.55


def table_plane(
    cloud, distance=0.012, seed=0, below=0.004, reach=0.03, min_fraction=0.1, ransac=None
):
    """The table plane: the RANSAC plane, moved down onto the table when it lies on the garment.

    A flat garment covering most of the view is itself the dominant plane, and
    RANSAC's inlier band (``distance``) takes a thin garment in: the plane then
    lies on the garment's top or a few millimetres above the table.  When at
    least ``min_fraction`` of the valid points lie between ``below`` and
    ``reach`` metres under it (the floor, a metre down, is out of reach), the
    plane is refitted by least squares (PCA) to those points alone, twice at
    most.

    Parameters
    ----------
    cloud : OrganizedCloud or (H, W, 3) float ndarray
    distance : float
        RANSAC inlier distance, metres.
    seed : int
    below, reach : float
        Metres under the plane between which points count as a lower table.
    min_fraction : float
        Fraction of the valid points that must lie there.
    ransac : (4,) array_like or None
        The RANSAC plane when already fitted (:func:`.segmentation.fit_table_plane`
        with ``distance`` and ``seed``); None: fitted here.

    Returns
    -------
    (4,) float64 ndarray
        ``[a, b, c, d]``, unit normal towards the camera.

    Raises
    ------
    ValueError
        As :func:`.segmentation.fit_table_plane` (too few points, no plane).
    """
    p = _xyz_of(cloud)
    if ransac is None:
        ransac, _ = fit_table_plane(p, distance=distance, seed=seed, _inliers=False)
    plane = np.asarray(ransac, np.float64)
    # a regular subsample is plenty for a least-squares plane (and 16x cheaper)
    sub = p[::4, ::4].reshape(-1, 3)
    sub = sub[_valid(p[::4, ::4]).ravel()].astype(np.float64)
    for _ in range(2):
        h = sub @ plane[:3] + plane[3]
        if plane[3] < 0:
            h = -h
        low = sub[(h < -below) & (h > -reach)]
        if len(low) < max(min_fraction * len(sub), 3):
            break
        c = low.mean(axis=0)
        _, vec = np.linalg.eigh((low - c).T @ (low - c))
        n = vec[:, 0]
        plane = np.concatenate([n, [-n @ c]])
        if plane[3] < 0:
            plane = -plane
    return plane


def _smooth_height(h, valid, k=5):
    hz = np.where(valid, h, 0).astype(np.float32)
    hs = cv2.blur(cv2.medianBlur(hz, k), (k, k))
    support = cv2.blur(valid.astype(np.float32), (k, k)) > 0.5
    return hs, support


def segment_garment_rgbd(
    cloud,
    rgb,
    min_height=0.0035,
    seed_height=0.006,
    colour_weak=0.7,
    colour_strong=1.5,
    colour_support=0.6,
    min_tall_fraction=0.01,
    plane=None,
    distance=0.012,
    min_area=1500,
    min_fraction=0.2,
    max_hole_area=64,
    seed=0,
    scale=2,
):
    """The garment's pixels from height above the table and colour against it.

    Parameters
    ----------
    cloud : OrganizedCloud or (H, W, 3) float ndarray
        Metres, camera frame; NaN where invalid.
    rgb : (H, W, 3) uint8 ndarray
        The colour image registered to the cloud.
    min_height : float
        Metres above the table from which height supports a garment pixel.
    seed_height : float
        Metres above the table from which a pixel seeds the garment.
    colour_weak, colour_strong, colour_support : float
        Colour-evidence levels (:func:`.table_colour.colour_evidence`): a
        garment-like pixel, a seed, and the least evidence under which a
        raised pixel still counts.
    min_tall_fraction : float
        Fraction of a component's area that must stand above ``seed_height``.
    plane : (4,) array_like or None
        The table plane; None: :func:`table_plane` (``distance``, ``seed``).
    distance : float
        RANSAC inlier distance, metres.
    min_area : int
        Smallest component kept, pixels.
    min_fraction : float
        Components smaller than this fraction of the largest are dropped.
    max_hole_area : int
        Holes up to this many pixels are always filled.
    seed : int
        RANSAC and subsampling seed.
    scale : int
        The colour and mask work runs on an image this many times smaller
        (every ``scale``-th point; the colour averaged), the mask is then
        resized back: 4x fewer pixels at 2 (33 -> 11 ms per 640 x 480
        frame), the outline within a pixel (IoU with the labels 0.981 at full
        resolution, 0.982 at 2).
        1: full resolution.  Frames smaller than 32 x ``scale`` a side run
        at full resolution.

    Returns
    -------
    (H, W) bool ndarray
        All False when there is no table plane or nothing on it.
    """
    p = _xyz_of(cloud)
    rgb = np.asarray(rgb)
    if rgb.shape != p.shape:
        raise ValueError(f"rgb must have shape {p.shape} like the cloud, got {rgb.shape}")
    for name, v in (
        ("min_height", min_height),
        ("seed_height", seed_height),
        ("colour_weak", colour_weak),
        ("colour_strong", colour_strong),
        ("colour_support", colour_support),
        ("min_tall_fraction", min_tall_fraction),
        ("min_fraction", min_fraction),
    ):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a non-negative number, got {v!r}")
    for name, v in (("min_area", min_area), ("max_hole_area", max_hole_area)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {v!r}")
    hgt, wid, _ = p.shape
    empty = np.zeros((hgt, wid), bool)
    if isinstance(scale, bool) or not isinstance(scale, (int, np.integer)) or scale < 1:
        raise ValueError(f"scale must be a positive integer, got {scale!r}")
    if plane is None:
        try:
            plane = table_plane(p, distance=distance, seed=seed)
        except ValueError:
            return empty
    opts = dict(
        min_height=min_height,
        seed_height=seed_height,
        colour_weak=colour_weak,
        colour_strong=colour_strong,
        colour_support=colour_support,
        min_tall_fraction=min_tall_fraction,
        min_fraction=min_fraction,
    )
    if scale > 1 and min(hgt, wid) >= 32 * scale:
        ps = p[::scale, ::scale]
        rgbs = cv2.resize(
            np.ascontiguousarray(rgb), (ps.shape[1], ps.shape[0]), interpolation=cv2.INTER_AREA
        )
        small = _segment(
            ps, rgbs, plane, min_area // scale**2, max_hole_area // scale**2, scale, **opts
        )
        if not small.any():
            return empty
        up = cv2.resize(
            small.view(np.uint8) * np.uint8(255), (wid, hgt), interpolation=cv2.INTER_LINEAR
        )
        # 210 / 255: the area-averaged colour of the small image widens its mask by about half
        # a (small) pixel; the higher cut takes it back (synthetic IoU 0.978 -> 0.988 at 127)
        return up > 210
    return _segment(p, rgb, plane, min_area, max_hole_area, 1, **opts)


def _odd(n):
    n = max(1, int(round(n)))
    return n if n % 2 else n + 1


def _segment(
    p,
    rgb,
    plane,
    min_area,
    max_hole_area,
    scale,
    *,
    min_height,
    seed_height,
    colour_weak,
    colour_strong,
    colour_support,
    min_tall_fraction,
    min_fraction,
):
    """:func:`segment_garment_rgbd` on an image ``scale`` times smaller than the original
    (its pixel sizes divided by ``scale``)."""
    hgt, wid, _ = p.shape
    empty = np.zeros((hgt, wid), bool)
    valid = _valid(p)
    hs, support = _smooth_height(height_above_plane(p, plane), valid, _odd(5 / scale))
    lab = cv2.blur(rgb_to_lab(rgb), (3, 3))
    model = table_colour_model(lab, valid & (np.abs(hs) < 0.5 * seed_height), height=hs)
    if model is None:
        return empty
    ev = colour_evidence(lab, model)
    tall = support & (hs > seed_height)
    b = max(1, BORDER_PX // scale)
    tall[:b] = tall[-b:] = False
    tall[:, :b] = tall[:, -b:] = False
    seeds = (ev >= colour_strong) | tall
    coloured = ev >= colour_weak
    n_tall = np.count_nonzero(tall)
    if n_tall and np.count_nonzero(tall & ~coloured) > LOW_CONTRAST * n_tall:
        # Most of what stands clearly above the table has the table's colour: colour cannot
        # tell this garment from the table (grey on grey), and height alone decides.
        colour_support = 0.0
    raised = support & (hs > min_height) & (ev >= colour_support) & ~coloured
    # Raised pixels without garment colour are kept only in blobs at least 9 px across: the
    # few-pixel strips along a garment's edge where a re-projected frame's depth and colour
    # are offset, or its shadow, go.
    k9 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (_odd(9 / scale),) * 2)
    raised = cv2.morphologyEx(raised.view(np.uint8), cv2.MORPH_OPEN, k9).view(bool)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (_odd(5 / scale),) * 2)
    like = cv2.morphologyEx((coloured | raised).view(np.uint8), cv2.MORPH_OPEN, k)
    n, lab_ids, area = label_components(like, 8)
    if n <= 1:
        return empty
    on = like > 0
    keep = np.bincount(lab_ids[seeds & on], minlength=n) > 0
    n_tall = np.bincount(lab_ids[tall & on], minlength=n)
    keep &= n_tall >= np.maximum(100, min_tall_fraction * area)
    keep &= area >= min_area
    keep[0] = False
    if not keep.any():
        return empty
    keep &= area >= min_fraction * area[keep].max()
    mask = keep[lab_ids]
    mask = cv2.morphologyEx(mask.view(np.uint8), cv2.MORPH_CLOSE, k).astype(bool)
    # holes (4-connected background components not reaching the image border)
    nh, hl, harea = label_components(~mask, 4)
    if nh > 1:
        border = np.unique(np.concatenate([hl[0], hl[-1], hl[:, 0], hl[:, -1]]))
        bg = ~mask
        n_valid = np.bincount(hl[valid & bg], minlength=nh)
        ev_sum = np.bincount(hl[bg], weights=ev[bg], minlength=nh)
        table_coloured = ev_sum < colour_support * harea
        # a hole standing above the table is cloth (a shaded crease), not an opening
        h_sum = np.bincount(hl[valid & bg], weights=hs[valid & bg], minlength=nh)
        raised_hole = h_sum > min_height * np.maximum(n_valid, 1)
        fill = (harea <= max_hole_area) | (n_valid == 0) | ~table_coloured | raised_hole
        fill[border] = False
        fill[0] = False  # label 0 of the inverted mask is the mask itself
        if fill.any():
            mask |= fill[hl] & bg
    return mask


def components_within(mask, outline, min_inside=0.5):
    """The 8-connected components of ``mask`` that lie mostly inside ``outline``.

    Parameters
    ----------
    mask, outline : (H, W) bool ndarray
    min_inside : float
        Fraction of a component's pixels that must be in ``outline`` for it to stay.

    Returns
    -------
    (H, W) bool ndarray
        The kept components, whole (their pixels outside ``outline`` included).
    """
    mask = np.asarray(mask, bool)
    outline = np.asarray(outline, bool)
    if mask.shape != outline.shape:
        raise ValueError(
            f"mask and outline must have one shape, got {mask.shape} and {outline.shape}"
        )
    bbox = bounding_box(mask)
    if bbox is None:
        return mask.copy()
    # Every component lies in the mask's bounding box: label that box only.
    box = (slice(bbox[0], bbox[1]), slice(bbox[2], bbox[3]))
    n, ids, total = label_components(mask[box], 8)
    inside = np.bincount(ids[outline[box]], minlength=n)
    keep = inside >= min_inside * np.maximum(total, 1)
    keep[0] = False
    out = np.zeros_like(mask)
    out[box] = keep[ids]
    return out


def inner_mask(mask, margin_px):
    """The pixels of ``mask`` at least ``margin_px`` pixels inside its outer boundary.

    Distances are taken from the outside of the mask with its holes filled: a
    hole (a neck opening) keeps its rim, where a neck's grasp points belong.

    Parameters
    ----------
    mask : (H, W) bool ndarray
    margin_px : int
        0 returns ``mask`` itself.

    Returns
    -------
    (H, W) bool ndarray
        A subset of ``mask``.
    """
    if (
        isinstance(margin_px, bool)
        or not isinstance(margin_px, (int, np.integer))
        or margin_px < 0
    ):
        raise ValueError(f"margin_px must be a non-negative integer, got {margin_px!r}")
    mask = np.asarray(mask, bool)
    if margin_px == 0 or not mask.any():
        return mask
    filled = np.zeros(mask.shape, np.uint8)
    contours, _ = cv2.findContours(mask.view(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1, 2 * margin_px + 1))
    return cv2.erode(filled, k, borderType=cv2.BORDER_REPLICATE).view(bool) & mask
