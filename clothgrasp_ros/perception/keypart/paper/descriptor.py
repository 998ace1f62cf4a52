"""The key-part descriptor: points inside a region -> voxel grid -> normals -> VFH.

Step 6 of the method: "the points inside [the contour] (voxel-grid filtered)
get normals and a VFH descriptor" (Martinez & Ruiz-del-Solar, Sec. 3.1).

The region, shape and context features work on bounding-box crops (of the region, of an
opening and the band around it) rather than on full (H, W) masks, visiting the same pixels
in the same order with the same arithmetic, so they are bit for bit the full-frame
formulation (``test/test_descriptor_fast.py`` keeps that formulation as the reference).
"""

from __future__ import annotations

from typing import Optional

import cv2
import numpy as np
from numba import njit

from ..openings import opening_map
from .patch_normals import estimate_patch_normals
from .vfh import VFH_SIZE, compute_vfh
from .voxel import voxel_grid_filter

__all__ = [
    "region_descriptor",
    "region_shape_features",
    "frame_shape_maps",
    "SHAPE_WEIGHTS",
    "MIN_POINTS",
    "garment_features",
    "opening_features",
    "region_opening_id",
    "ContextFeatures",
    "CONTEXT_WEIGHTS",
    "PROFILE_BINS_MM",
    "descriptor_size",
]

#: Weights of the five shape features of :func:`region_shape_features` (hole
#: area in cm^2, hole elongation, prominence in mm, fraction near the garment's
#: outline, region area in cm^2), chosen on the development set (seed 100) so
#: that each spreads over tens of units like the VFH bins (percent).
SHAPE_WEIGHTS = (2.0, 1.0, 5.0, 30.0, 0.5)

#: Outer edges (mm) of the distance bins of the height profile around an opening
#: (:func:`opening_features`): 0-5, 5-10, ..., 45-50 mm from the opening.
PROFILE_BINS_MM = tuple(float(5 * (i + 1)) for i in range(10))

#: Weights of the 16 context features of the ``vfh+shape+context`` descriptor
#: (:func:`opening_features`: opening extent in cm, circularity, 10 profile bins in mm;
#: :func:`garment_features`: garment area in dm^2, major and minor extent in dm, solidity),
#: chosen on the development sets (trained on seed 1, tested on seeds 100 and 101) so that
#: each spreads over a few to tens of units like the VFH bins.
CONTEXT_WEIGHTS = (2.0, 40.0) + (4.0,) * len(PROFILE_BINS_MM) + (5.0, 10.0, 10.0, 100.0)

#: Fewer points than this after the voxel grid give no descriptor.
MIN_POINTS = 20


def region_descriptor(
    xyz: np.ndarray,
    region: np.ndarray,
    leaf_size: float = 0.005,
    normal_radius: float = 0.015,
    viewpoint=(0.0, 0.0, 0.0),
) -> Optional[np.ndarray]:
    """VFH descriptor of the points of ``xyz`` inside ``region``.

    Parameters
    ----------
    xyz : (H, W, 3) float32
        Organized cloud, metres, NaN where missing.
    region : (H, W) bool
        The key-part region.
    leaf_size : float
        Voxel-grid leaf size (m).
    normal_radius : float
        Neighbourhood radius of the patch normals (m).
    viewpoint : (3,) float
        Camera position in the cloud's frame (the optical frame's origin).

    Returns
    -------
    (308,) float64 or None
        None when the region holds fewer than ``MIN_POINTS`` points after
        filtering, or spreads over so many metres that the voxel grid's
        int32 leaf indices would overflow (PCL's VoxelGrid refuses it too).
    """
    region = np.asarray(region, bool)
    if region.shape != xyz.shape[:2]:
        raise ValueError(f"region must have shape {xyz.shape[:2]}, got {region.shape}")
    # Crop to the region's bounding box first: the same points in the same (row-major) order,
    # without a full-frame boolean gather.
    rows = np.flatnonzero(region.any(axis=1))
    if rows.size == 0:
        return None
    r0, r1 = int(rows[0]), int(rows[-1]) + 1
    cols = np.flatnonzero(region[r0:r1].any(axis=0))
    c0, c1 = int(cols[0]), int(cols[-1]) + 1
    pts = xyz[r0:r1, c0:c1][region[r0:r1, c0:c1]]
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < MIN_POINTS:
        return None
    try:
        pts = voxel_grid_filter(pts, leaf_size)
    except ValueError as exc:
        # Points metres apart (outliers, corrupt readings): more leaves than PCL's int32
        # indices hold; such a region is no key part (a neck is ~10 cm across).
        if "overflow" not in str(exc):
            raise
        return None
    if len(pts) < MIN_POINTS:
        return None
    normals = estimate_patch_normals(pts, radius=normal_radius, viewpoint=viewpoint)
    ok = np.isfinite(normals).all(axis=1)
    if ok.sum() < MIN_POINTS:
        return None
    return np.asarray(compute_vfh(pts[ok], normals[ok], viewpoint=viewpoint), dtype=np.float64)


def frame_shape_maps(
    garment: np.ndarray, close_px: int = 2, gap_px: int = 7, min_hole_area: int = 30, openings=None
):
    """Per-frame maps the shape features need.

    Returns
    -------
    holes : (H, W) bool
        The openings of :func:`~clothgrasp_ros.perception.keypart.openings.opening_map`
        (interior holes and narrow gaps of the garment mask).
    outside_dist : (H, W) float32
        Distance (pixels) of each pixel to the outside of the garment with its
        holes filled (0 outside).
    """
    g = np.asarray(garment, bool)
    if openings is None:
        openings = opening_map(g, crack_px=close_px, gap_px=gap_px, min_area=min_hole_area)
    lab = openings[0]
    holes = lab > 0
    solid = (g | holes).view(np.uint8)
    return holes, cv2.distanceTransform(solid, cv2.DIST_L2, 3)


def region_shape_features(
    depth: np.ndarray,
    region: np.ndarray,
    contour_rc: np.ndarray,
    holes: np.ndarray,
    outside_dist: np.ndarray,
    fx: float = 525.0,
    weights=SHAPE_WEIGHTS,
    edge_px: float = 12.0,
) -> np.ndarray:
    """Five weighted shape features of a key-part region (the ``vfh+shape`` descriptor).

    Measured on the development set (``tools/diagnose_keypart.py``), VFH alone
    does not separate a neck or waist region from a wrinkle on the synthetic
    benchmark; these features do in part:

    0. area of the garment's openings (holes, narrow gaps) inside the contour (cm^2): the neck
       opening (shirt ~70, t-shirt ~100 cm^2, other regions ~0);
    1. elongation of those hole pixels (sqrt of the ratio of the eigenvalues
       of their covariance; 0 when fewer than 6 pixels);
    2. prominence (mm): 95th minus 50th percentile of the height (-depth) in
       the region (collar 5-9 mm, rib 3-5 mm, waistband 7-11 mm);
    3. fraction of the region's pixels within ``edge_px`` of the garment's
       outline (a waistband lies on it);
    4. area of the region (cm^2).

    Parameters
    ----------
    depth : (H, W) float, metres, NaN-free (``fill_nan``)
    region : (H, W) bool
    contour_rc : (M, 2) float, the region's closed contour (row, col)
    holes, outside_dist : from :func:`frame_shape_maps`
    fx : float, focal length (pixels) converting pixel areas to cm^2
    weights : (5,) float

    Returns
    -------
    (5,) float64, the weighted features; zeros for an empty region.
    """
    region = np.asarray(region, bool)
    out = np.zeros(5)
    rows = np.flatnonzero(region.any(axis=1))
    if rows.size == 0:
        return out
    # Everything below on the bounding box of the region and the contour (the same pixels as
    # on the whole frame).
    H, W = region.shape
    # The columns on the region's rows only (the same columns, not another full-frame pass).
    cols = np.flatnonzero(region[rows[0] : rows[-1] + 1].any(axis=0))
    c = np.asarray(contour_rc, np.float64).reshape(-1, 2)
    cr = np.rint(c).astype(np.int64) if len(c) else np.zeros((0, 2), np.int64)
    r0 = max(0, min(int(rows[0]), int(cr[:, 0].min()) if len(cr) else H))
    r1 = min(H, max(int(rows[-1]), int(cr[:, 0].max()) if len(cr) else -1) + 1)
    c0 = max(0, min(int(cols[0]), int(cr[:, 1].min()) if len(cr) else W))
    c1 = min(W, max(int(cols[-1]), int(cr[:, 1].max()) if len(cr) else -1) + 1)
    region = region[r0:r1, c0:c1]
    depth = np.asarray(depth)[r0:r1, c0:c1]
    holes = np.asarray(holes)[r0:r1, c0:c1]
    outside_dist = np.asarray(outside_dist)[r0:r1, c0:c1]
    poly = np.zeros(region.shape, np.uint8)
    if len(c) >= 3:
        cv2.fillPoly(poly, [(cr[:, ::-1] - [c0, r0]).astype(np.int32).reshape(-1, 1, 2)], 1)
    z = float(np.median(depth[region]))
    px_cm2 = (z / float(fx)) ** 2 * 1e4
    hp = poly.view(bool) & holes
    n_hole = int(np.count_nonzero(hp))
    out[0] = n_hole * px_cm2
    if n_hole > 5:
        ev = np.linalg.eigvalsh(np.cov(np.argwhere(hp).astype(np.float64).T))
        out[1] = float(np.sqrt(ev[1] / max(ev[0], 1e-6)))
    h = -depth[region]
    out[2] = float(np.percentile(h, 95) - np.percentile(h, 50)) * 1e3
    out[3] = float(np.mean(outside_dist[region] < edge_px))
    out[4] = np.count_nonzero(region) * px_cm2
    return out * np.asarray(weights, np.float64)


def descriptor_size(descriptor: str) -> int:
    """Length of the descriptor of a config's ``descriptor`` setting (308, 313 or 329)."""
    sizes = {
        "vfh": VFH_SIZE,
        "vfh+shape": VFH_SIZE + len(SHAPE_WEIGHTS),
        "vfh+shape+context": VFH_SIZE + len(SHAPE_WEIGHTS) + len(CONTEXT_WEIGHTS),
    }
    if descriptor not in sizes:
        raise ValueError(f"descriptor must be one of {tuple(sizes)}, got {descriptor!r}")
    return sizes[descriptor]


def garment_features(garment: np.ndarray, depth: np.ndarray, fx: float = 525.0) -> np.ndarray:
    """Four unweighted features of the whole garment mask (the same for every region of a frame).

    A pair of pants (about 1 m long, two legs) and a shirt (long sleeves
    spread out) or a t-shirt (short sleeves) differ in silhouette; the
    region descriptor alone does not see it.

    0. area (dm^2), the pixel area at the garment's median depth;
    1. major and 2. minor extent (dm): 4 sqrt of the eigenvalues of the pixel
       coordinates' covariance (the side lengths of a uniform rectangle with
       that covariance);
    3. solidity: area over the area of the convex hull of the mask.

    Parameters
    ----------
    garment : (H, W) bool
    depth : (H, W) float, metres, NaN-free (``fill_nan``)
    fx : float, focal length (pixels)

    Returns
    -------
    (4,) float64, zeros for an empty mask.
    """
    g = np.asarray(garment, bool)
    out = np.zeros(4)
    n = int(np.count_nonzero(g))
    if n == 0:
        return out
    px_m = float(np.median(np.asarray(depth)[g])) / float(fx)
    g8 = g.view(np.uint8)
    m = cv2.moments(g8, binaryImage=True)
    cov = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / m["m00"]
    ev = np.clip(np.linalg.eigvalsh(cov), 0.0, None)
    out[0] = n * px_m * px_m * 100.0
    out[1] = 4.0 * np.sqrt(ev[1]) * px_m * 10.0
    out[2] = 4.0 * np.sqrt(ev[0]) * px_m * 10.0
    cs, _ = cv2.findContours(g8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hull_area = cv2.contourArea(cv2.convexHull(np.vstack(cs))) if cs else 0.0
    out[3] = n / max(float(hull_area), 1.0)
    return out


def opening_features(
    opening: np.ndarray,
    garment: np.ndarray,
    depth: np.ndarray,
    fx: float = 525.0,
    base_mm=(55.0, 75.0),
) -> np.ndarray:
    """Twelve unweighted features of one opening of the garment mask and the band around it.

    A shirt's collar is a 30-36 mm wide band raised 5-9 mm around an oval
    opening; a t-shirt's rib is 14-20 mm wide and 3-5 mm high around a
    rounder one; a waist opening is a long thin lens with the waistband on
    one side.  The VFH of a region does not tell them apart well
    (``tools/diagnose_keypart.py``); these features do in part:

    0. extent (cm): 4 sqrt of the largest eigenvalue of the opening's pixel
       covariance (its length);
    1. circularity 4 pi area / perimeter^2 (1 for a disc, small for a lens);
    2-11. height profile (mm): the mean height of the garment pixels
       0-5, 5-10, ..., 45-50 mm (``PROFILE_BINS_MM``) from the opening,
       above the plane fitted (least squares, in pixel coordinates) to the
       garment's height ``base_mm`` from the opening (the body around the
       band; so the table's tilt does not enter); 0 for a bin with 3 pixels
       or fewer, the whole profile 0 when the base has fewer than 10 pixels.

    Millimetres per pixel at the opening's median depth.

    Parameters
    ----------
    opening : (H, W) bool, one opening (e.g. one label of :func:`~..openings.opening_map`)
    garment : (H, W) bool
    depth : (H, W) float, metres, NaN-free
    fx : float, focal length (pixels)
    base_mm : (lo, hi), the distances (mm) of the base ring

    Returns
    -------
    (12,) float64, zeros for an empty opening.
    """
    opening = np.asarray(opening, bool)
    rows = np.flatnonzero(opening.any(axis=1))
    if rows.size == 0:
        return np.zeros(2 + len(PROFILE_BINS_MM))
    r0, r1 = int(rows[0]), int(rows[-1]) + 1
    cols = np.flatnonzero(opening[r0:r1].any(axis=0))
    c0, c1 = int(cols[0]), int(cols[-1]) + 1
    return _opening_features_box(opening[r0:r1, c0:c1], (r0, c0), garment, depth, fx, base_mm)


def _opening_features_box(box, origin, garment, depth, fx, base_mm) -> np.ndarray:
    """:func:`opening_features` of the opening whose bounding box is ``box`` ((h, w) bool,
    a pixel on each of its four edges) placed at ``origin`` (row, col) of the frame.

    Every value is computed from the same pixels, in the same (row-major) order and with
    the same arithmetic as on the whole frame, so the features are bit for bit those of
    the full-frame formulation (``test/test_descriptor_fast.py``); only the work is
    restricted to the box and to the pixels of the profile (with :func:`_label_boxes`, the
    openings' features of the 29 real frames 3.5 -> 2.0 ms per describe call, median).
    """
    out = np.zeros(2 + len(PROFILE_BINS_MM))
    oy, ox = int(origin[0]), int(origin[1])
    hb, wb = box.shape
    garment = np.asarray(garment, bool)
    H, W = garment.shape
    depth = np.asarray(depth)
    n = int(np.count_nonzero(box))
    px_mm = float(np.median(depth[oy : oy + hb, ox : ox + wb][box])) / float(fx) * 1000.0
    o8 = np.ascontiguousarray(box).view(np.uint8)
    m = cv2.moments(o8, binaryImage=True)
    cov = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / m["m00"]
    out[0] = 4.0 * np.sqrt(max(float(np.linalg.eigvalsh(cov)[1]), 0.0)) * px_mm / 10.0
    cs, _ = cv2.findContours(np.pad(o8, 1), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    per = sum(cv2.arcLength(c, True) for c in cs)
    out[1] = 4.0 * np.pi * n / max(per * per, 1.0)
    # The band around it, on a crop reaching past the base ring.
    margin = int(base_mm[1] / px_mm) + 2
    r0, r1 = max(0, oy - margin), min(H, oy + hb + margin)
    c0, c1 = max(0, ox - margin), min(W, ox + wb + margin)
    oc = np.zeros((r1 - r0, c1 - c0), bool)
    oc[oy - r0 : oy - r0 + hb, ox - c0 : ox - c0 + wb] = box
    gc = garment[r0:r1, c0:c1]
    d = cv2.distanceTransform((~oc).view(np.uint8), cv2.DIST_L2, 3) * np.float32(px_mm)
    # The height (mm, float64) only where it is used: the base ring and the profile's pixels.
    dc = depth[r0:r1, c0:c1].ravel()
    base = np.flatnonzero((gc & (d > base_mm[0]) & (d < base_mm[1])).ravel())
    if base.size < 10:
        return out
    rr, cc = np.divmod(base, gc.shape[1])
    A = np.empty((base.size, 3))
    A[:, 0] = rr
    A[:, 1] = cc
    A[:, 2] = 1.0
    coef, *_ = np.linalg.lstsq(A, -dc[base].astype(np.float64) * 1000.0, rcond=None)
    # Only the garment pixels nearer than the last bin's edge enter the profile: their height
    # above the plane, in row-major order (the order of hr[sel] on the whole crop).
    near = np.flatnonzero((gc & (d < PROFILE_BINS_MM[-1])).ravel())
    R, C = np.divmod(near, gc.shape[1])
    dn = d.ravel()[near]
    hr = -dc[near].astype(np.float64) * 1000.0 - (coef[0] * R + coef[1] * C + coef[2])
    lo = 0.0
    for i, hi in enumerate(PROFILE_BINS_MM):
        x = hr[(dn >= lo) & (dn < hi)]
        if x.size > 3:
            # np.mean's own arithmetic (a pairwise sum, then one division), without its
            # overhead: ten bins per opening.
            out[2 + i] = float(np.add.reduce(x) / x.size)
        lo = hi
    return out


def region_opening_id(contour_rc: np.ndarray, opening_labels: np.ndarray) -> int:
    """The opening (label of :func:`~..openings.opening_map`) with the most pixels inside the
    filled contour; 0 when none is inside."""
    lab = np.asarray(opening_labels)
    c = np.rint(np.asarray(contour_rc, np.float64).reshape(-1, 2)).astype(np.int64)
    if len(c) < 3:
        return 0
    H, W = lab.shape
    r0, r1 = max(0, int(c[:, 0].min())), min(H, int(c[:, 0].max()) + 1)
    c0, c1 = max(0, int(c[:, 1].min())), min(W, int(c[:, 1].max()) + 1)
    if r0 >= r1 or c0 >= c1:
        return 0
    poly = np.zeros((r1 - r0, c1 - c0), np.uint8)
    cv2.fillPoly(poly, [(c[:, ::-1] - [c0, r0]).astype(np.int32).reshape(-1, 1, 2)], 1)
    ids = lab[r0:r1, c0:c1][poly.view(bool)]
    ids = ids[ids > 0]
    return int(np.bincount(ids).argmax()) if ids.size else 0


def _label_boxes(labels: np.ndarray):
    """``scipy.ndimage.find_objects(labels)`` for labels >= 0: per label 1 .. max, the
    (row slice, col slice) of its bounding box, None for a label with no pixel.

    One numba pass over the image (0.1 ms on 640x480, find_objects 0.7 ms).
    """
    lab = np.ascontiguousarray(labels)
    if lab.ndim != 2 or lab.dtype.kind not in "iu":
        raise ValueError(f"labels must be a 2-D integer array, got {lab.dtype} {lab.shape}")
    n = int(lab.max(initial=0))
    box = _label_boxes_kernel(lab, n)
    return [
        (slice(int(b[0]), int(b[1]) + 1), slice(int(b[2]), int(b[3]) + 1)) if b[1] >= 0 else None
        for b in box
    ]


@njit(cache=True, nogil=True)
def _label_boxes_kernel(lab, n):
    box = np.empty((n, 4), np.int64)  # rmin, rmax, cmin, cmax; rmax -1: no pixel
    for k in range(n):
        box[k, 0] = lab.shape[0]
        box[k, 1] = -1
        box[k, 2] = lab.shape[1]
        box[k, 3] = -1
    for r in range(lab.shape[0]):
        for c in range(lab.shape[1]):
            k = lab[r, c] - 1
            if k >= 0:
                if r < box[k, 0]:
                    box[k, 0] = r
                if r > box[k, 1]:
                    box[k, 1] = r
                if c < box[k, 2]:
                    box[k, 2] = c
                if c > box[k, 3]:
                    box[k, 3] = c
    return box


class ContextFeatures:
    """The 16 weighted context features of the regions of one frame (``vfh+shape+context``).

    Garment features once per frame, each opening's features once, on first use.

    Parameters
    ----------
    garment : (H, W) bool
    depth : (H, W) float, metres, NaN-free
    opening_labels : (H, W) int, the labels of :func:`~..openings.opening_map`
    fx : float
    weights : (16,) float
    """

    def __init__(self, garment, depth, opening_labels, fx=525.0, weights=CONTEXT_WEIGHTS):
        self.garment = np.asarray(garment, bool)
        self.depth = depth
        self.labels = np.asarray(opening_labels)
        self.fx = float(fx)
        self.weights = np.asarray(weights, np.float64)
        self._garment = None
        self._openings = {}
        self._slices = None

    def _opening(self, k):
        if k not in self._openings:
            if k == 0:
                self._openings[k] = np.zeros(2 + len(PROFILE_BINS_MM))
            else:
                if self._slices is None:
                    self._slices = _label_boxes(self.labels)
                sl = self._slices[k - 1]
                # find_objects gives the opening's bounding box: its features from the box
                # alone, without a full-frame mask.
                self._openings[k] = _opening_features_box(
                    self.labels[sl] == k,
                    (sl[0].start, sl[1].start),
                    self.garment,
                    self.depth,
                    self.fx,
                    (55.0, 75.0),
                )
        return self._openings[k]

    def __call__(self, contour_rc) -> np.ndarray:
        """(16,) float64: the features of the opening under ``contour_rc``, then the garment's, weighted."""
        if self._garment is None:
            self._garment = garment_features(self.garment, self.depth, fx=self.fx)
        k = region_opening_id(contour_rc, self.labels)
        return np.concatenate([self._opening(k), self._garment]) * self.weights
