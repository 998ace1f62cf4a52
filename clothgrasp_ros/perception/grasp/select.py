"""Grasp-point selection (stage 11): :func:`select_grasps`, the rule grasp_node runs.

From the label-coded key-part mask and the wrinkle candidates only: the
paper's Algorithms 2 and 3 (:mod:`.paper`; Martínez & Ruiz-del-Solar, arXiv
1706.06694, Sec. 3.3) or the points placed from the key part's geometry
(:mod:`.improved`), then kept on the garment and away from the image border;
their 3D points, normals and orientations.  All pixel coordinates are
(row, col) = ``rc``.
"""

from __future__ import annotations

from typing import Optional

import numpy as np
from scipy.spatial.transform import Rotation

from .. import labels as L
from ..results import GraspResult, empty_grasp
from ..scene.outline import inner_mask
from .improved import neck_targets, points_from_candidates, waist_targets
from .paper import select_grasp_neck, select_grasp_waist

__all__ = [
    "select_grasps",
    "keep_on_garment",
    "move_inside",
    "grasp_points_3d",
    "grasp_orientations",
    "GRASP_METHODS",
    "BORDER_PX",
]

#: Values of ``grasp_method`` (:func:`select_grasps`).
GRASP_METHODS = ("improved", "paper")
#: Values of ``grasp_inside`` (:func:`select_grasps`'s ``inside``).
GRASP_INSIDE = ("nearest_candidate", "nearest_pixel")


# --------------------------------------------------------------- 3D points
def grasp_points_3d(rc, xyz, normals, window=2):
    """3D position and surface normal at grasp pixels, robust to missing depth.

    At each pixel the cloud's point and normal are used when finite;
    otherwise the per-component median of the finite values in the
    (2 window + 1)^2 neighbourhood (clipped at the border), the normal then
    re-normalised.  A pixel with no finite value around gives NaN.

    Parameters
    ----------
    rc : (N, 2) array of (row, col) pixels (rounded to the nearest pixel)
    xyz : (H, W, 3) float, metres, camera frame, NaN where no depth
    normals : (H, W, 3) float, unit normals (toward the camera, as
        ``estimate_normals``), NaN where undefined
    window : int >= 0

    Returns
    -------
    positions : (N, 3) float64, metres
    normals : (N, 3) float64, unit (toward the camera; a grasp pose's z axis,
        into the cloth, is minus this)
    """
    p = np.asarray(rc, dtype=np.float64)
    if p.ndim == 1 and p.shape == (2,):
        p = p[None]
    if p.ndim != 2 or p.shape[1] != 2 or not np.isfinite(p).all():
        raise ValueError(f"rc must be a finite (N, 2) array of (row, col), got shape {p.shape}")
    xyz = np.asarray(xyz)
    nrm = np.asarray(normals)
    if xyz.ndim != 3 or xyz.shape[2] != 3:
        raise ValueError(f"xyz must be (H, W, 3), got {xyz.shape}")
    if nrm.shape != xyz.shape:
        raise ValueError(f"normals must have the shape of xyz {xyz.shape}, got {nrm.shape}")
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 0:
        raise ValueError(f"window must be an integer >= 0, got {window!r}")
    H, W = xyz.shape[:2]
    pix = np.rint(p).astype(np.int64)
    if (
        (pix[:, 0] < 0).any()
        or (pix[:, 0] >= H).any()
        or (pix[:, 1] < 0).any()
        or (pix[:, 1] >= W).any()
    ):
        raise ValueError(f"rc must lie inside the (H, W) = {(H, W)} image, got {pix.tolist()}")
    pos_out = np.full((len(pix), 3), np.nan)
    nrm_out = np.full((len(pix), 3), np.nan)

    def robust(arr, r, cc):
        v = arr[r, cc].astype(np.float64)
        if np.isfinite(v).all():
            return v
        win = arr[max(r - window, 0) : r + window + 1, max(cc - window, 0) : cc + window + 1]
        win = win.reshape(-1, 3).astype(np.float64)
        win = win[np.isfinite(win).all(axis=1)]
        return np.median(win, axis=0) if len(win) else np.full(3, np.nan)

    for k, (r, cc) in enumerate(pix):
        pos_out[k] = robust(xyz, r, cc)
        n = robust(nrm, r, cc)
        norm = np.linalg.norm(n)
        nrm_out[k] = n / norm if np.isfinite(norm) and norm > 0 else np.nan
    return pos_out, nrm_out


def grasp_orientations(normals):
    """Orientation of each grasp pose: its z axis along the normal into the cloth.

    z = -n (``n`` points toward the camera, so -n goes into the cloth); x is
    the camera's x axis projected on the plane normal to z (the camera's y
    axis when x is nearly parallel to z); y = z cross x.

    Parameters
    ----------
    normals : (N, 3) float, unit or not (normalised here), camera frame

    Returns
    -------
    (N, 4) float64 quaternions (x, y, z, w), as geometry_msgs/Pose; NaN rows
    for NaN or zero normals.
    """
    n = np.asarray(normals, dtype=np.float64)
    if n.ndim == 1 and n.shape == (3,):
        n = n[None]
    if n.ndim != 2 or n.shape[1] != 3:
        raise ValueError(f"normals must be (N, 3), got shape {n.shape}")
    out = np.full((len(n), 4), np.nan)
    norm = np.linalg.norm(n, axis=1)
    ok = np.isfinite(norm) & (norm > 0)
    if not ok.any():
        return out
    z = -n[ok] / norm[ok, None]
    ref = np.where((np.abs(z[:, 0]) > 0.9)[:, None], [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    x = ref - (ref * z).sum(axis=1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    out[ok] = Rotation.from_matrix(np.stack([x, y, z], axis=2)).as_quat()
    return out


# ------------------------------------------------------------ grasp_node's rule
#: Pixels from the image border within which no grasp point is placed: the
#: depth there is least reliable and the arm's approach may leave the view.
BORDER_PX = 10


def _allowed_at(rc, shape, allowed, border_px):
    """(N,) bool: pixels (row, col) inside ``allowed`` and out of the border band."""
    rc = np.asarray(rc).reshape(-1, 2)
    h, w = shape
    b = int(border_px)
    ok = (rc[:, 0] >= b) & (rc[:, 0] < h - b) & (rc[:, 1] >= b) & (rc[:, 1] < w - b)
    if allowed is not None:
        allowed = np.asarray(allowed, bool)
        if allowed.shape != tuple(shape):
            raise ValueError(f"allowed must have shape {tuple(shape)}, got {allowed.shape}")
        inside = np.zeros(len(rc), bool)
        inside[ok] = allowed[rc[ok, 0], rc[ok, 1]]
        ok = inside
    return ok


def keep_on_garment(points_rc, candidates_rc, shape, allowed=None, border_px=BORDER_PX):
    """Move each point outside ``allowed`` or in the border band to the nearest allowed candidate.

    Parameters
    ----------
    points_rc : (k, 2) int ndarray
        Grasp points, pixels (row, col).
    candidates_rc : (N, 2) int ndarray
        Wrinkle candidates (row, col), already filtered to the allowed pixels.
    shape : (int, int)
        (H, W) of the image.
    allowed : (H, W) bool ndarray or None
        The garment; None: only the border band is checked.
    border_px : int
        Width of the image's border band, pixels.

    Returns
    -------
    (k, 2) int ndarray
        The points, each either allowed or replaced by its nearest candidate
        (a point whose nearest candidate is the other point's replacement
        takes the next nearest, so the two stay apart).
    """
    pts = np.array(points_rc, int).reshape(-1, 2)
    cand = np.asarray(candidates_rc, int).reshape(-1, 2)
    ok = _allowed_at(pts, shape, allowed, border_px)
    used = set()
    for i in np.flatnonzero(~ok):
        if len(cand) == 0:
            break
        order = np.argsort(((cand - pts[i]) ** 2).sum(1), kind="stable")
        for j in order:
            if int(j) not in used:
                used.add(int(j))
                pts[i] = cand[j]
                break
    return pts


def move_inside(points_rc, shape, allowed=None, border_px=BORDER_PX):
    """Move each point outside ``allowed`` or in the border band to the nearest pixel that is neither.

    The improved rule's points are placed from the key part's geometry and may
    fall just off the garment or inside its margin; moving them the least
    distance keeps them where the geometry put them (the nearest wrinkle
    candidate, :func:`keep_on_garment`, lay a median 12 px and up to 85 px away
    on the procedural tuning scenes).

    Parameters
    ----------
    points_rc : (k, 2) int ndarray
        Pixels (row, col).
    shape : (int, int)
        (H, W) of the image.
    allowed : (H, W) bool ndarray or None
        Where a point may lie; None: anywhere out of the border band.
    border_px : int
        Width of the image's border band, pixels.

    Returns
    -------
    (k, 2) int ndarray
        Each point unchanged when allowed, else the allowed pixel nearest to
        it (Euclidean; the first in row-major order on a tie); unchanged when
        no pixel is allowed.  Two points moved onto one pixel stay there (the
        caller checks).
    """
    pts = np.array(points_rc, int).reshape(-1, 2)
    ok = _allowed_at(pts, shape, allowed, border_px)
    if ok.all():
        return pts
    h, w = shape
    b = int(border_px)
    band = np.zeros((h, w), bool)
    band[b : h - b, b : w - b] = True
    if allowed is not None:
        band &= np.asarray(allowed, bool)
    free = None
    for i in np.flatnonzero(~ok):
        r, c = pts[i]
        # The window of radius _NEAR_PX first: an allowed pixel at most that far in it is the
        # nearest of the frame (any pixel outside is farther), and its row-major order is the
        # frame's; the whole frame otherwise.
        r0, c0 = max(r - _NEAR_PX, 0), max(c - _NEAR_PX, 0)
        win = np.argwhere(band[r0 : r + _NEAR_PX + 1, c0 : c + _NEAR_PX + 1]) + [r0, c0]
        d2 = ((win - pts[i]) ** 2).sum(axis=1)
        if len(win) and d2.min() <= _NEAR_PX**2:
            pts[i] = win[int(np.argmin(d2))]
            continue
        if free is None:
            free = np.argwhere(band)
            if len(free) == 0:
                return pts
        d2 = ((free - pts[i]) ** 2).sum(axis=1)
        pts[i] = free[int(np.argmin(d2))]
    return pts


#: Radius (pixels) of the window :func:`move_inside` searches first.
_NEAR_PX = 32


def _target_pixels(targets, shape):
    """(k, 2) int: the improved rule's (row, col) targets rounded and clipped to the image."""
    H, W = shape
    t_rc = np.rint(targets).astype(int)
    t_rc[:, 0] = np.clip(t_rc[:, 0], 0, H - 1)
    t_rc[:, 1] = np.clip(t_rc[:, 1], 0, W - 1)
    return t_rc


#: :func:`_improved_nearest_pixel`'s answer when the key part has no such geometry.
_NO_GEOMETRY = "no geometry"


def _improved_nearest_pixel(mask, label, rc, xyz, normals, allowed, inner, border_px):
    """The improved rule's points moved the least into the margin (``inside="nearest_pixel"``).

    The points come from the key part's geometry; each one off the garment's
    inner part (``margin_px`` inside its outline, out of the border band) goes
    to its nearest pixel there (:func:`move_inside`).  Their 3D points come
    from the wrinkle candidates on the whole garment: the candidates within the
    margin are as good for that, and on physics scenes the vesselness maxima
    crowd at the garment's edge (26 of a pair of pants' 27 candidates within
    6 px of its outline), so leaving them out lost the grasp.  ``inner`` is
    ``allowed`` less its margin.

    Returns the GraspResult; :data:`_NO_GEOMETRY` when the key part has no such
    geometry (whether a neck has an opening does not depend on the candidates, so
    the caller does not ask again); None when fewer than two candidates lie on the
    garment, no pixel lies inside the margin, or both points land on one pixel (the
    caller's rules then apply).
    """
    on = _allowed_at(rc, mask.shape, allowed, border_px)
    if on.sum() < 2:
        return None
    rc, xyz, normals = rc[on], np.asarray(xyz)[on], np.asarray(normals)[on]
    targets = waist_targets(mask) if label == L.WAIST else neck_targets(mask, label, rc)
    if targets is None:
        return _NO_GEOMETRY
    t_rc = move_inside(_target_pixels(targets, mask.shape), mask.shape, inner, border_px)
    if not _allowed_at(t_rc, mask.shape, inner, border_px).all():
        return None  # nothing inside the margin
    if len(np.unique(t_rc, axis=0)) < len(t_rc):
        return None
    p, n = points_from_candidates(t_rc, rc, xyz, normals)
    return GraspResult(rc=t_rc, xyz=p, normals=n, indices=())


def select_grasps(
    label_mask: np.ndarray,
    rc: np.ndarray,
    scores: np.ndarray,
    xyz: np.ndarray,
    normals: np.ndarray,
    ring_px: int = 20,
    method: str = "improved",
    allowed: Optional[np.ndarray] = None,
    border_px: int = BORDER_PX,
    margin_px: int = 0,
    inside: str = "nearest_candidate",
) -> GraspResult:
    """Grasp selection of grasp_node: Algorithm 2 (necks) or 3 (waist).

    Parameters
    ----------
    label_mask : (H, W) uint8
        Label-coded key-part mask (0 none, 1 neck_shirt, 2 neck_tshirt, 3 waist).
    rc, scores, xyz, normals : (N, 2) int, (N,) float, (N, 3) float, (N, 3) float
        The wrinkle candidates: pixel (row, col), vesselness, point (m), normal.
    ring_px : int
        Ring width of Algorithm 2, pixels.
    method : {"improved", "paper"}
        ``"paper"``: Algorithms 2 and 3 on the wrinkle candidates (true
        minima).  ``"improved"`` (default): the points of
        :func:`.improved.neck_targets` (the neck opening's frame, or the
        region's own where the opening is missing or small) or
        :func:`.improved.waist_targets` (along the waist region's major
        axis), their 3D point and normal interpolated from the nearest
        candidates; where the geometry is missing (a region of fewer than
        3 pixels) the paper's rule.
    allowed : (H, W) bool ndarray or None
        Pixels a grasp point may lie on (the garment); None: any pixel.
    border_px : int
        No grasp point lies within this many pixels of the image border.
        A point outside ``allowed`` or in the border band is replaced by the
        nearest wrinkle candidate that is neither (:func:`keep_on_garment`);
        candidates outside them are never chosen.
    margin_px : int
        The points lie at least this many pixels inside ``allowed``'s outer
        boundary (:func:`..scene.outline.inner_mask`; its holes keep their rim).
    inside : {"nearest_candidate", "nearest_pixel"}
        Where the improved rule's point that is not allowed goes: the nearest
        wrinkle candidate that is (:func:`keep_on_garment`), or the nearest
        allowed pixel (:func:`move_inside`), its 3D point then from the
        candidates on the whole garment (:func:`_improved_nearest_pixel`).

    Returns
    -------
    GraspResult
        Two points, or none (no key part, fewer than two candidates, no
        valid pair); ``indices`` is empty for points that are not candidates.

    Raises
    ------
    ValueError
        ``method`` is not one of :data:`GRASP_METHODS`.
    """
    if method not in GRASP_METHODS:
        raise ValueError(f"method must be 'improved' or 'paper', got {method!r}")
    if inside not in GRASP_INSIDE:
        raise ValueError(f"inside must be one of {GRASP_INSIDE}, got {inside!r}")
    empty = empty_grasp()
    label_mask = np.asarray(label_mask)
    codes = np.unique(label_mask[label_mask > 0])
    if codes.size == 0 or len(rc) < 2:
        return empty
    label = L.CODE_LABELS.get(int(codes[0]))
    mask = label_mask == codes[0]
    rc = np.asarray(rc).reshape(-1, 2)
    inner = inner_mask(allowed, margin_px) if allowed is not None and margin_px else allowed
    geometry = method == "improved"
    if geometry and inside == "nearest_pixel":
        found = _improved_nearest_pixel(mask, label, rc, xyz, normals, allowed, inner, border_px)
        if isinstance(found, GraspResult):
            return found
        geometry = found is None  # no geometry: the paper's rule below, without asking again
    allowed = inner
    ok = _allowed_at(rc, mask.shape, allowed, border_px)
    if not ok.all():
        rc, scores = rc[ok], np.asarray(scores)[ok] if scores is not None else None
        xyz, normals = np.asarray(xyz)[ok], np.asarray(normals)[ok]
        if len(rc) < 2:
            return empty
    if geometry:
        targets = waist_targets(mask) if label == L.WAIST else neck_targets(mask, label, rc)
        if targets is not None:
            t_rc = keep_on_garment(
                _target_pixels(targets, mask.shape), rc, mask.shape, allowed, border_px
            )
            p, n = points_from_candidates(t_rc, rc, xyz, normals)
            return GraspResult(rc=t_rc, xyz=p, normals=n, indices=())
    if label == L.WAIST:
        pair = select_grasp_waist(rc, mask, scores=scores)
    else:
        pair = select_grasp_neck(rc, mask, ring_px=ring_px, scores=scores)
        if pair is None:
            # Fewer than two usable candidates in the ring: take the candidates
            # nearest to the two ends of the neck region (Algorithm 3's rule).
            pair = select_grasp_waist(rc, mask, scores=scores)
    if pair is None:
        return empty
    idx = np.asarray(pair, int)
    return GraspResult(
        rc=rc[idx],
        xyz=np.asarray(xyz, np.float32)[idx],
        normals=np.asarray(normals, np.float32)[idx],
        indices=tuple(int(i) for i in idx),
    )
