"""The paper's grasp rules: Algorithm 2 (shirt and t-shirt necks) and Algorithm 3 (pants waist).

Martínez & Ruiz-del-Solar (arXiv 1706.06694), Sec. 3.3.  The inputs are only
what ``grasp_node`` receives: the key-part MASK and the wrinkle candidates
(pixels, scores); the geometry (contour, centre, extremes) comes from the
mask (:mod:`clothgrasp_ros.perception.keypart.geometry`), so the offline
detector and the node graph give the same answer.

- Algorithm 2 (shirt, t-shirt): among the candidates in the ring around the
  neck region, the pair whose segment passes closest to the neck's centre.
- Algorithm 3 (pants): the pair of distinct candidates with the smallest
  summed distance to the two extreme points of the waist contour.

The printed pseudo-code of both initialises ``min_dist`` and never updates
it; we implement the intent, a true minimum over all pairs.  All pixel
coordinates are (row, col) = ``rc``.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..keypart.geometry import as_bool_mask, contour_extremes, neck_geometry, padded_box

__all__ = ["select_grasp_neck", "select_grasp_waist"]


# --------------------------------------------------------------------- checks
def _candidates(candidates_rc, scores):
    c = np.asarray(candidates_rc)
    if c.size == 0:
        c = c.reshape(0, 2)
    if c.ndim != 2 or c.shape[1] != 2:
        raise ValueError(
            f"candidates_rc must be an (N, 2) array of (row, col), got shape {c.shape}"
        )
    c = c.astype(np.float64)
    if not np.isfinite(c).all():
        raise ValueError("candidates_rc must be finite")
    if scores is None:
        s = np.zeros(len(c))
    else:
        s = np.asarray(scores, dtype=np.float64).reshape(-1)
        if s.shape != (len(c),):
            raise ValueError(f"scores must have one value per candidate ({len(c)}), got {s.shape}")
    return c, s


def _best(key_primary, score_sum, ii, jj):
    """Index of the smallest primary key; ties: higher score sum, then lower (i, j)."""
    order = np.lexsort((jj, ii, -score_sum, key_primary))
    return int(order[0])


# ---------------------------------------------------------------- Algorithm 2
def select_grasp_neck(candidates_rc, keypart_mask, ring_px=15, scores=None, min_separation=None):
    """Algorithm 2 (shirt, t-shirt): the pair straddling the neck's centre.

    The neck region R is the key-part mask with its outer contour filled (the
    neck opening included).  The ring is ``dilate(R, disk of radius ring_px)``
    minus R: the candidates strictly around the neck.  Over all pairs (i, j)
    of ring candidates at least ``min_separation`` apart, the one whose
    segment c_i c_j passes closest (point-to-segment Euclidean distance) to
    the centre of :func:`neck_geometry` is chosen: a true minimum (the
    paper's pseudo-code never updates ``min_dist``; this is its intent).
    Ties: the higher score sum, then the lower (i, j).

    Parameters
    ----------
    candidates_rc : (N, 2) array of (row, col)
        Wrinkle candidates (any numeric dtype; rounded to pixels for the
        ring test).
    keypart_mask : (H, W) bool or integer
    ring_px : int >= 1
        Ring width in pixels.
    scores : (N,) float or None
        Candidate scores (tie-break only).
    min_separation : float or None
        Pixels; None: the equivalent radius sqrt(area(R) / pi) of the neck
        region, so a pair is never two neighbours on the same side.

    Returns
    -------
    (i, j) : tuple of int, i < j, indices into ``candidates_rc``; or None when
        the mask is empty or fewer than two ring candidates form a valid
        pair.  :func:`select_grasps` then falls back to Algorithm 3's rule
        (the candidates nearest to the ends of :func:`contour_extremes`).
    """
    c, s = _candidates(candidates_rc, scores)
    m = as_bool_mask(keypart_mask)
    if isinstance(ring_px, bool) or not isinstance(ring_px, (int, np.integer)) or ring_px < 1:
        raise ValueError(f"ring_px must be an integer >= 1, got {ring_px!r}")
    contour, centre = neck_geometry(m)
    if len(contour) == 0 or len(c) < 2:
        return None
    region = np.zeros(m.shape, np.uint8)
    cv2.fillPoly(region, [contour[:, ::-1].astype(np.int32).reshape(-1, 1, 2)], 1)
    region |= m.astype(np.uint8)
    k = 2 * int(ring_px) + 1
    ring = np.zeros_like(region)
    # dilated on the region's box grown by the kernel's reach only (the same pixels:
    # OpenCV's dilation ignores what lies beyond the image border); 3.9 -> 0.4 ms on the
    # real frames' neck regions
    box = padded_box(region, int(ring_px))  # region holds the mask: not empty
    crop = region[box]
    ring[box] = cv2.dilate(crop, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))) & (1 - crop)
    H, W = m.shape
    pix = np.rint(c).astype(np.int64)
    inside = (pix[:, 0] >= 0) & (pix[:, 0] < H) & (pix[:, 1] >= 0) & (pix[:, 1] < W)
    idx = np.flatnonzero(inside)
    idx = idx[ring[pix[idx, 0], pix[idx, 1]] > 0]
    if len(idx) < 2:
        return None
    if min_separation is None:
        min_separation = float(np.sqrt(region.sum() / np.pi))
    elif float(min_separation) < 0:
        raise ValueError(f"min_separation must be >= 0, got {min_separation!r}")
    ii, jj = np.triu_indices(len(idx), k=1)
    ii, jj = idx[ii], idx[jj]
    a, b = c[ii], c[jj]
    ab = b - a
    L2 = (ab**2).sum(axis=1)
    ok = np.sqrt(L2) >= float(min_separation)
    ok &= L2 > 0
    if not ok.any():
        return None
    ii, jj, a, ab, L2 = ii[ok], jj[ok], a[ok], ab[ok], L2[ok]
    t = np.clip(((centre - a) * ab).sum(axis=1) / L2, 0.0, 1.0)
    dist = np.linalg.norm(a + t[:, None] * ab - centre, axis=1)
    k = _best(dist, s[ii] + s[jj], ii, jj)
    return int(ii[k]), int(jj[k])


# ---------------------------------------------------------------- Algorithm 3
def select_grasp_waist(candidates_rc, keypart_mask, scores=None, end_tol=1.5, max_dist=None):
    """Algorithm 3 (pants): the candidates nearest to the two ends of the waist.

    The ends E0 (left) and E1 are :func:`contour_extremes` of the mask.  Over
    all ordered pairs of distinct candidates (i, j), the one minimising
    ``|c_i - E0| + |c_j - E1|`` (a true minimum; the paper's pseudo-code never
    updates ``min_dist``).  Ties: the higher score sum, then the lower (i, j).

    Parameters
    ----------
    candidates_rc : (N, 2) array of (row, col)
    keypart_mask : (H, W) bool or integer
    scores : (N,) float or None
    end_tol : float, pixels (see :func:`contour_extremes`)
    max_dist : float or None
        Pixels; when given, a candidate farther than that from its end is not
        used for that end.

    Returns
    -------
    (i, j) : tuple of int, i the grasp at the left end E0 and j at E1; or None
        (empty mask, fewer than two candidates, none within ``max_dist``).
    """
    c, s = _candidates(candidates_rc, scores)
    ends = contour_extremes(keypart_mask, end_tol)
    if ends is None or len(c) < 2:
        return None
    d0 = np.linalg.norm(c - ends[0], axis=1)
    d1 = np.linalg.norm(c - ends[1], axis=1)
    if max_dist is not None:
        if float(max_dist) < 0:
            raise ValueError(f"max_dist must be >= 0, got {max_dist!r}")
        d0 = np.where(d0 <= max_dist, d0, np.inf)
        d1 = np.where(d1 <= max_dist, d1, np.inf)
    n = len(c)
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    keep = ii != jj
    ii, jj = ii[keep], jj[keep]
    total = d0[ii] + d1[jj]
    if not np.isfinite(total).any():
        return None
    k = _best(total, s[ii] + s[jj], ii, jj)
    return int(ii[k]), int(jj[k])
