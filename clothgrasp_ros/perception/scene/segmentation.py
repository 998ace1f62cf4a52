"""Garment segmentation: the table plane and what stands above it.

Martínez & Ruiz-del-Solar (arXiv 1706.06694), Sec. 3: the garment lies on a
table; the table is removed as the dominant plane (RANSAC) and the garment is
the rest of the cloud above it.

* :func:`fit_table_plane`: a seeded numpy RANSAC on a subsample of the valid
  points (vectorised: all hypotheses scored at once), refined by a
  least-squares fit (PCA) on the inliers of the whole cloud.  Deterministic
  for a given seed; the plane of Open3D's ``segment_plane(0.01, 3, 1000)``
  within 1 mm / 0.2 deg on real frames (``test/test_segmentation.py``).
* :func:`segment_garment`: valid points higher than ``min_height`` above the
  table (towards the camera), opened to remove speckle, connected components
  of at least ``min_area`` pixels (and at least ``min_fraction`` of the
  largest) kept.

Holes, decided: the garment mask is what stands above the table.  A hole of
the mask that shows the table (valid points at table height: a neck opening,
the gap between the legs of pants) is a real opening and stays open; a hole
made only of invalid pixels (no depth: sensor dropout on the cloth) or
smaller than ``max_hole_area`` pixels (noise) is filled.
"""

from __future__ import annotations

import cv2
import numpy as np
from numba import njit

from ...types import OrganizedCloud

__all__ = ["fit_table_plane", "height_above_plane", "segment_garment"]


def _xyz_of(cloud_or_xyz):
    xyz = (
        cloud_or_xyz.xyz
        if hasattr(cloud_or_xyz, "xyz") and not isinstance(cloud_or_xyz, np.ndarray)
        else cloud_or_xyz
    )
    p = np.asarray(xyz)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(
            f"cloud must be an OrganizedCloud or an (H, W, 3) array, got shape {p.shape}"
        )
    if not np.issubdtype(p.dtype, np.floating):
        raise TypeError(f"cloud xyz must be floating point, got {p.dtype}")
    return p


@njit(cache=True, nogil=True)
def _score(pts, n, d, distance):
    """Inlier count of every plane hypothesis on the subsample: ``(abs(pts @ n.T + d) < distance).sum(0)``
    without the (points, hypotheses) temporary."""
    k = n.shape[0]
    counts = np.zeros(k, np.int64)
    for h in range(k):
        a = n[h, 0]
        b = n[h, 1]
        c = n[h, 2]
        e = d[h]
        cnt = 0
        for i in range(pts.shape[0]):
            if abs(a * pts[i, 0] + b * pts[i, 1] + c * pts[i, 2] + e) < distance:
                cnt += 1
        counts[h] = cnt
    return counts


def _valid(p):
    """(H, W) bool: finite x, y and z.  The sum of the three coordinates is non-finite exactly
    when one is (metres never overflow), one pass instead of ``isfinite(p).all(axis=2)``."""
    with np.errstate(invalid="ignore", over="ignore"):
        return np.isfinite(p[..., 0] + p[..., 1] + p[..., 2])


def _valid_of(cloud_or_xyz, p):
    """:func:`_valid` of ``p``, or the cloud's own cached ``valid`` mask when given a cloud
    (the pipeline has computed it already; the same mask for coordinates below 1e38 m)."""
    if isinstance(cloud_or_xyz, OrganizedCloud):
        return cloud_or_xyz.valid
    return _valid(p)


def _check_plane(plane):
    pl = np.asarray(plane, dtype=np.float64)
    if pl.shape != (4,) or not np.isfinite(pl).all() or not np.linalg.norm(pl[:3]) > 0:
        raise ValueError(
            f"plane must be 4 finite numbers [a, b, c, d] with (a, b, c) != 0, got {plane!r}"
        )
    return pl / np.linalg.norm(pl[:3])


def height_above_plane(xyz, plane):
    """Signed distance of every point to the plane, positive towards the camera.

    Parameters
    ----------
    xyz : (H, W, 3) float ndarray or OrganizedCloud
        Points in metres; NaN where invalid.
    plane : (4,) array_like
        ``[a, b, c, d]`` of ``a x + b y + c z + d = 0`` (normalised here).

    Returns
    -------
    (H, W) float32 ndarray
        Metres; positive on the camera's side (the origin's side) of the
        plane, whatever the sign convention of ``plane``; NaN where invalid.
    """
    p = _xyz_of(xyz)
    pl = _check_plane(plane)
    if pl[3] < 0:  # orient so that the origin (the camera) is on the positive side
        pl = -pl
    pl = pl.astype(np.float32)
    with np.errstate(invalid="ignore", over="ignore"):
        h = p.astype(np.float32, copy=False) @ pl[:3] + pl[3]
    # A point with an inf coordinate gives +-inf or NaN (finite metres never overflow): make
    # every invalid point NaN, else a z = -inf point would stand infinitely high above the table.
    h[~np.isfinite(h)] = np.nan
    return h


def label_components(mask: np.ndarray, connectivity: int = 8):
    """Connected components of a (H, W) uint8 or bool mask and their areas.

    ``cv2.connectedComponents`` and a ``bincount``: the same labels and areas
    as ``cv2.connectedComponentsWithStats``, in about half its time on the
    scene stages' 640 x 480 masks (its other statistics are not computed;
    measured on the real frames).

    Returns
    -------
    n : int
        Labels, the background's 0 included.
    labels : (H, W) int32
    areas : (n,) int64
        Pixels of each label.
    """
    img = np.ascontiguousarray(mask).view(np.uint8)
    n, labels = cv2.connectedComponents(img, connectivity=connectivity)
    return n, labels, np.bincount(labels.ravel(), minlength=n)


def bounding_box(mask: np.ndarray):
    """``(r0, r1, c0, c1)``, the rows [r0, r1) and columns [c0, c1) holding every True pixel
    of a (H, W) mask; None when it has none."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask[rows[0] : rows[-1] + 1].any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def fit_table_plane(
    cloud_or_xyz,
    distance=0.01,
    iterations=200,
    sample_points=4000,
    seed=0,
    min_points=100,
    refine_points=20000,
    _inliers=True,
):
    """The dominant plane of the cloud (the table), by RANSAC.

    Parameters
    ----------
    cloud_or_xyz : OrganizedCloud or (H, W, 3) float ndarray
        Metres, camera frame; NaN where invalid.
    distance : float
        Inlier distance to the plane in metres (> 0).
    iterations : int
        RANSAC hypotheses (>= 1).
    sample_points : int
        Points of the subsample on which the hypotheses are scored.
    seed : int
        Seed of the random generator (deterministic result).
    min_points : int
        Fewer valid points than this is an error.
    refine_points : int
        About this many points (a regular grid subsample) for the least-squares refinement.

    Returns
    -------
    plane : (4,) float64 ndarray
        ``[a, b, c, d]`` with unit normal ``(a, b, c)`` oriented towards the
        camera (``d > 0``: the origin is on the positive side).
    inliers : (H, W) bool ndarray
        Valid points within ``distance`` of the plane.

    Raises
    ------
    ValueError
        Bad parameters, or fewer than ``min_points`` valid points, or no
        non-degenerate plane (all points collinear).
    """
    p = _xyz_of(cloud_or_xyz)
    if not (np.isfinite(distance) and distance > 0):
        raise ValueError(f"distance must be a positive number of metres, got {distance!r}")
    for name, v in (
        ("iterations", iterations),
        ("sample_points", sample_points),
        ("min_points", min_points),
        ("refine_points", refine_points),
    ):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    hgt, wid, _ = p.shape
    valid = _valid_of(cloud_or_xyz, p)
    nvalid = int(valid.sum())
    if nvalid < max(3, min_points):
        raise ValueError(f"too few valid points for a plane: {nvalid} (need {max(3, min_points)})")
    rng = np.random.default_rng(seed)
    # subsample on a regular grid first (cheap), then at random
    s = max(1, int(np.sqrt(nvalid / (4.0 * sample_points))))
    sub = p[::s, ::s][valid[::s, ::s]].astype(np.float64)
    if len(sub) > sample_points:
        sub = sub[rng.choice(len(sub), sample_points, replace=False)]
    if len(sub) < 3:
        sub = p[valid].astype(np.float64)
    tri = rng.integers(0, len(sub), size=(iterations, 3))
    p0, p1, p2 = sub[tri[:, 0]], sub[tri[:, 1]], sub[tri[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(n, axis=1)
    good = norm > 1e-12
    if not good.any():
        raise ValueError("no plane: the valid points are collinear")
    n = n[good] / norm[good, None]
    d = -(n * p0[good]).sum(axis=1)
    counts = _score(sub, n, d, float(distance))
    best = int(np.argmax(counts))
    plane = np.concatenate([n[best], [d[best]]])
    # Least-squares refinement (PCA of the inliers) on a denser grid subsample of
    # ~refine_points points: all the points move the plane by less than 0.1 mm.
    s2 = max(1, int(np.sqrt(nvalid / float(refine_points))))
    pts = p[::s2, ::s2][valid[::s2, ::s2]].astype(np.float64)
    for _ in range(2):
        inl = np.abs(pts @ plane[:3] + plane[3]) < distance
        if inl.sum() < 3:
            break
        q = pts[inl]
        c = q.mean(axis=0)
        qc = q - c
        _, vec = np.linalg.eigh(qc.T @ qc)
        nn = vec[:, 0]
        plane = np.concatenate([nn, [-nn @ c]])
    if plane[3] < 0:
        plane = -plane
    if not _inliers:
        return plane, None
    with np.errstate(invalid="ignore"):
        inliers = np.abs(height_above_plane(p, plane)) < distance
    return plane, inliers


def segment_garment(
    cloud,
    min_height=0.008,
    plane=None,
    distance=0.01,
    max_height=None,
    min_area=200,
    min_fraction=0.2,
    open_radius=1,
    max_hole_area=64,
    seed=0,
):
    """The garment: what stands above the table plane.

    Parameters
    ----------
    cloud : OrganizedCloud or (H, W, 3) float ndarray
        Metres, camera frame; NaN where invalid.
    min_height : float
        Metres above the table (towards the camera) a point must exceed.
    plane : (4,) array_like or None
        The table plane; None: :func:`fit_table_plane` with ``distance`` and ``seed``.
    distance : float
        RANSAC inlier distance (metres) when the plane is fitted here.
    max_height : float or None
        Points higher than this (metres) are not garment (e.g. an arm); None: no limit.
    min_area : int
        Connected components smaller than this (pixels) are dropped.
    min_fraction : float
        Components smaller than this fraction of the largest are dropped.
    open_radius : int
        Half side (pixels) of the square opening that removes speckle; 0: none.
    max_hole_area : int
        Holes of the mask up to this area (pixels) are filled; larger holes are
        filled only when they hold no valid point (no depth), since a hole
        showing the table is a real opening (module docstring).
    seed : int
        RANSAC seed.

    Returns
    -------
    (H, W) bool ndarray
        All False when nothing stands above the table, the cloud is all NaN or
        has too few points for a plane.
    """
    p = _xyz_of(cloud)
    if not (np.isfinite(min_height) and min_height >= 0):
        raise ValueError(f"min_height must be a non-negative number of metres, got {min_height!r}")
    if max_height is not None and not max_height > min_height:
        raise ValueError(f"max_height must be None or > min_height, got {max_height!r}")
    for name, v in (
        ("min_area", min_area),
        ("open_radius", open_radius),
        ("max_hole_area", max_hole_area),
    ):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {v!r}")
    if not 0 <= min_fraction <= 1:
        raise ValueError(f"min_fraction must be in [0, 1], got {min_fraction!r}")
    hgt, wid, _ = p.shape
    empty = np.zeros((hgt, wid), bool)
    if plane is None:
        try:
            # the inlier mask is not needed here: one full-frame pass less
            plane, _ = fit_table_plane(p, distance=distance, seed=seed, _inliers=False)
        except ValueError:
            return empty
    height = height_above_plane(p, plane)
    with np.errstate(invalid="ignore"):
        above = height > min_height
        if max_height is not None:
            above &= height <= max_height
    m = above.astype(np.uint8)
    if open_radius > 0:
        k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * open_radius + 1, 2 * open_radius + 1))
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, k)
    nlab, lab, all_areas = label_components(m, 8)
    if nlab <= 1:
        return empty
    areas = all_areas[1:]
    keep = (areas >= min_area) & (areas >= min_fraction * areas.max())
    if not keep.any():
        return empty
    lut = np.concatenate([[False], keep])
    mask = lab > 0 if keep.all() else lut[lab]
    # holes: background components (4-connected) inside the mask's bounding box
    # that do not touch the box's border (the box is surrounded by background,
    # so touching its border means touching the outside); the box alone is labelled
    r0, r1, c0, c1 = bounding_box(mask)  # not None: some component is kept
    box = mask[r0:r1, c0:c1]
    nh, hl, hareas = label_components(~box, 4)
    if nh > 1:
        valid = (
            cloud.valid[r0:r1, c0:c1]
            if isinstance(cloud, OrganizedCloud)
            else _valid(p[r0:r1, c0:c1])
        )
        border = np.unique(np.concatenate([hl[0], hl[-1], hl[:, 0], hl[:, -1]]))
        has_valid = np.bincount(hl[valid & ~box].ravel(), minlength=nh) > 0
        fill = (hareas <= max_hole_area) | ~has_valid
        fill[border] = False
        fill[0] = False  # label 0 of the inverted box is the mask itself
        if fill.any():
            mask[r0:r1, c0:c1] |= fill[hl]
    return mask
