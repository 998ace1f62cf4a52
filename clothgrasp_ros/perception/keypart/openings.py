"""Openings of the garment mask: key-part candidates (an addition to stage 4) and regions.

Shared by the key-part detectors: the paper's chain starts contours at the
openings (:func:`hole_candidates`); both detectors make a recognised neck
region enclose its opening (:func:`neck_ring_region`) and extend a waist
region to the whole band (:func:`waist_band_region`).

The paper's candidates are the maxima of the orientation entropy.  On the
synthetic benchmark those rarely fall at the centre of the key part (the
entropy of the normals is high on every wrinkle), so the snake started there
covers a small part of it (``tools/diagnose_keypart.py``).  A neck opening,
however, shows the back layer or the table: it is below the garment's height
threshold, so :func:`~clothgrasp_ros.perception.scene.segmentation.segment_garment`
leaves it as an interior hole of the garment mask.  The centroids of the
largest interior holes are therefore added as candidates in front of the
entropy maxima; the k-NN still decides what each candidate is, so a hole that
is not a neck (a fold's gap) is classified ``none`` like any other region.

The waist opening of pants (the lens between the back strip and the front
band, 12-25 mm wide) is usually joined to the outside by missing depth along
the thin back strip; closing the mask with a ``2 gap_px + 1`` square makes it
a narrow gap: :func:`opening_map` returns both kinds, the interior holes and
the narrow gaps.  Measured on 8 development pants: the lens is such a gap
(elongation 5-23, inside the annotated waist) in 6 of them with ``gap_px`` 7,
in 2 with ``gap_px`` 4.
"""

from __future__ import annotations

import cv2
import numpy as np
from numba import njit

from .geometry import frame_centroids_rc, mask_holes, padded_box

__all__ = ["opening_map", "hole_candidates", "waist_band_region", "neck_ring_region"]


def opening_map(garment_mask: np.ndarray, crack_px: int = 2, gap_px: int = 7, min_area: int = 30):
    """The garment's openings: interior holes and narrow gaps of its mask.

    Parameters
    ----------
    garment_mask : (H, W) bool
    crack_px : int >= 0
        The mask is closed with a (2 crack_px + 1)^2 square before its holes
        are taken, so that a crack of missing depth across a thin band does
        not join an opening to the outside.
    gap_px : int >= 0
        Narrow gaps: what a (2 gap_px + 1)^2 closing adds to the mask (0: none).
    min_area : int >= 1
        Smallest opening kept (pixels).

    Returns
    -------
    labels : (H, W) int32, 0 outside the openings, k >= 1 in the k-th opening
    areas : (K,) int64
    centroids_rc : (K, 2) float64
    """
    for name, v in (("crack_px", crack_px), ("gap_px", gap_px)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
    m = np.asarray(garment_mask)
    if m.ndim != 2 or m.dtype != bool:
        raise ValueError(f"garment_mask must be a 2-D bool array, got {m.dtype} {m.shape}")
    labels = np.zeros(m.shape, np.int32)
    # All on the mask's bounding box grown by twice the larger closing's reach and a pixel
    # (the garment is about 60 % of a real frame: 6.6 -> 4 ms): a closing (a dilation, then
    # an erosion) adds nothing farther than its reach from the mask, and the erosion, whose
    # border OpenCV leaves neutral, sees only the dilation's zeros near the crop's edge, as
    # it does in the whole frame; the holes and the components are the frame's
    # (:func:`.geometry.mask_holes`, :func:`.geometry.frame_centroids_rc`).
    box = padded_box(m, 2 * max(int(crack_px), int(gap_px)) + 1)
    if box is None:
        return labels, np.zeros(0, np.int64), np.zeros((0, 2), np.float64)
    m = m[box]
    g1 = m
    if crack_px > 0:
        k = 2 * int(crack_px) + 1
        g1 = cv2.morphologyEx(m.view(np.uint8), cv2.MORPH_CLOSE, np.ones((k, k), np.uint8)).view(
            bool
        )
    holes, _, _ = mask_holes(g1, 1)
    openings = (holes > 0) & ~m
    if gap_px > 0:
        k = 2 * int(gap_px) + 1
        g2 = cv2.morphologyEx(m.view(np.uint8), cv2.MORPH_CLOSE, np.ones((k, k), np.uint8)).view(
            bool
        )
        openings |= g2 & ~m
    n, lab, stats, cen = cv2.connectedComponentsWithStats(openings.view(np.uint8), connectivity=8)
    a = stats[:, cv2.CC_STAT_AREA]
    keep = a >= int(min_area)
    keep[0] = False
    idx = np.flatnonzero(keep)
    lut = np.zeros(n, np.int32)
    lut[idx] = np.arange(1, len(idx) + 1, dtype=np.int32)
    labels[box] = lut[lab]
    area = a[idx].astype(np.int64)
    return labels, area, frame_centroids_rc(cen[idx], area, box[0].start, box[1].start)


def _openings(garment_mask, crack_px, gap_px, min_area, openings=None):
    """:func:`opening_map`, or a precomputed one (same ``crack_px``, ``gap_px``,
    a ``min_area`` no larger) restricted to ``min_area``: the same components
    in the same order, so the result is identical."""
    if openings is None:
        return opening_map(garment_mask, crack_px=crack_px, gap_px=gap_px, min_area=min_area)
    lab, areas, cen = openings
    keep = np.asarray(areas) >= int(min_area)
    if keep.all():
        return lab, areas, cen
    lut = np.zeros(len(areas) + 1, np.int32)
    lut[1 + np.flatnonzero(keep)] = np.arange(1, int(keep.sum()) + 1, dtype=np.int32)
    return lut[lab], areas[keep], cen[keep]


def _opening_subset(garment_mask, crack_px, gap_px, min_area, openings=None):
    """The openings of at least ``min_area`` pixels without relabelling the frame.

    Returns ``(labels, ids, areas, centroids)``: ``labels`` as :func:`opening_map` (a
    precomputed map unchanged), ``ids`` the labels (>= 1) of the kept openings in their order,
    and their areas and centroids.  The k-th kept opening is ``labels == ids[k]``, the k-th
    opening of :func:`_openings` with the same arguments (a full-frame relabelling less).
    """
    if openings is None:
        openings = opening_map(garment_mask, crack_px=crack_px, gap_px=gap_px, min_area=min_area)
    lab, areas, cen = openings
    keep = np.flatnonzero(np.asarray(areas) >= int(min_area))
    return lab, keep + 1, areas[keep], cen[keep]


def hole_candidates(
    garment_mask: np.ndarray,
    min_area: int = 300,
    max_holes: int = 3,
    close_px: int = 2,
    gap_px: int = 0,
    openings=None,
) -> np.ndarray:
    """Centroids of the largest interior holes of the garment mask, largest first.

    Parameters
    ----------
    garment_mask : (H, W) bool
    min_area : int >= 1
        Smallest hole (pixels) that makes a candidate.
    max_holes : int >= 0
        At most this many candidates.
    close_px : int >= 0
        The mask is first closed with a (2 close_px + 1)^2 square, so that a
        crack of missing depth across a thin band does not join an opening to
        the outside.
    gap_px : int >= 0
        Also the narrow gaps of :func:`opening_map` (0: interior holes only).
    openings : tuple, optional
        A precomputed :func:`opening_map` of the same mask with the same
        ``close_px`` (its ``crack_px``), ``gap_px`` and a ``min_area`` no
        larger (the pipeline computes it once per frame; also accepted by
        :func:`waist_band_region` and :func:`neck_ring_region`).

    Returns
    -------
    (N, 2) int64 (row, col); a centroid that falls outside its hole (a
    C-shaped hole) is moved to the hole's pixel nearest to it.  Ties in area
    go by row, then column of the centroid.
    """
    if (
        isinstance(max_holes, bool)
        or not isinstance(max_holes, (int, np.integer))
        or max_holes < 0
    ):
        raise ValueError(f"max_holes must be an integer >= 0, got {max_holes!r}")
    lab, ids, areas, cen = _opening_subset(garment_mask, close_px, gap_px, min_area, openings)
    if len(areas) == 0 or max_holes == 0:
        return np.zeros((0, 2), np.int64)
    order = np.lexsort((cen[:, 1], cen[:, 0], -areas))[: int(max_holes)]
    out = []
    for k in order:
        r, c = np.rint(cen[k]).astype(np.int64)
        if lab[r, c] != ids[k]:
            rr, cc = np.nonzero(lab == ids[k])
            j = np.argmin((rr - cen[k, 0]) ** 2 + (cc - cen[k, 1]) ** 2)
            r, c = rr[j], cc[j]
        out.append((int(r), int(c)))
    return np.asarray(out, np.int64).reshape(-1, 2)


#: An opening is taken for a waist opening (a long thin lens along the band) when the ratio of its
#: pixels' principal standard deviations is at least this and its length (4 x the major one) at
#: least :data:`WAIST_OPENING_MIN_LENGTH_PX` (development seeds 100 + 101: the lens on the
#: annotated waist is 7-24 in most pants; thresholds 5 to 8 gave best-point IoUs within 0.01).
WAIST_OPENING_MIN_ELONGATION = 6.5
WAIST_OPENING_MIN_LENGTH_PX = 40.0


def _principal_from(centre, cov):
    """Centre, major axis, elongation sqrt(l_max / l_min) and length 4 sqrt(l_max) from a covariance."""
    w, v = np.linalg.eigh(cov)
    elong = float(np.sqrt(w[1] / w[0])) if w[0] > 0 else np.inf
    return centre, v[:, 1], elong, 4.0 * float(np.sqrt(max(w[1], 0.0)))


def _principal(pts):
    """:func:`_principal_from` of (N, 2) points (``np.cov``, N - 1 normalisation)."""
    centre = pts.mean(axis=0)
    return _principal_from(centre, np.cov((pts - centre).T))


def _label_moments(lab, n_labels):
    """Pixel count, mean (row, col) and covariance (N - 1 normalisation) of labels 1..n_labels, in one pass."""
    idx = np.flatnonzero(lab)
    k = lab.ravel()[idx] - 1
    r, c = np.divmod(idx, lab.shape[1])
    r, c = r.astype(np.float64), c.astype(np.float64)
    n = np.bincount(k, minlength=n_labels).astype(np.float64)
    safe = np.maximum(n, 1.0)
    mr = np.bincount(k, r, n_labels) / safe
    mc = np.bincount(k, c, n_labels) / safe
    dr, dc = r - mr[k], c - mc[k]
    den = np.maximum(n - 1.0, 1.0)
    srr = np.bincount(k, dr * dr, n_labels) / den
    scc = np.bincount(k, dc * dc, n_labels) / den
    src = np.bincount(k, dr * dc, n_labels) / den
    means = np.stack([mr, mc], axis=1)
    covs = np.stack([np.stack([srr, src], axis=1), np.stack([src, scc], axis=1)], axis=1)
    return n.astype(np.int64), means, covs


def waist_band_region(
    garment_mask: np.ndarray,
    region: np.ndarray,
    gap_px: int = 7,
    crack_px: int = 2,
    half_width_px: int = 12,
    min_area: int = 30,
    side_px: int = 10,
    max_gap_px: int = 8,
    openings=None,
    min_elongation: float = WAIST_OPENING_MIN_ELONGATION,
    min_length_px: float = WAIST_OPENING_MIN_LENGTH_PX,
    outline_px: int = 10,
):
    """The whole waistband from a recognised waist region (a partial snake region).

    The snake's region covers some 90 px of a ~250 px waistband.  The waist
    opening (a narrow gap of :func:`opening_map`) runs along the band: the
    opening component that overlaps the region most gives the band's axis
    (major axis of its pixels) and centre; from the centre the axis is
    followed both ways over the garment (openings included) until it leaves
    it (a step is on the garment when a pixel within ``side_px`` across the
    axis is; gaps up to ``max_gap_px`` are crossed); the band is the garment
    within ``half_width_px`` of that segment.

    When the opening under the region is not waist-like (elongation below
    ``min_elongation`` or length below ``min_length_px``, see
    :func:`_principal`), or no opening touches the region (a waist recognised
    from a region off the band), the most elongated waist-like opening of
    the whole garment is followed instead; without one, the opening under
    the region (the previous rule).  When no opening touches the region and
    the garment has no waist-like one, the garment's outline within
    ``outline_px`` of the region gives the axis (its pixels' major axis),
    followed ``half_width_px`` inside the outline (the waistband's top edge
    is the garment's outline).  ``side_px`` is 10 (it was 3): the
    opening's centre lies ~7-13 px (14-24 mm) below the band's top edge, so with a small
    tilt of its axis a narrower test left the garment half way along the band.

    Returns
    -------
    (H, W) bool band region, or None when the region is empty, or no opening
    touches it, the garment has no waist-like one and fewer than 20 outline
    pixels lie within ``outline_px`` of it (then the caller keeps the snake's
    region).
    """
    g = np.asarray(garment_mask, bool)
    r = np.asarray(region, bool)
    if r.shape != g.shape:
        raise ValueError(f"region must have the shape of garment_mask {g.shape}, got {r.shape}")
    lab, areas, _ = _openings(g, crack_px, gap_px, min_area, openings)
    if not r.any():
        return None
    near = cv2.dilate(r.view(np.uint8), np.ones((5, 5), np.uint8)).view(bool)
    counts = np.bincount(lab[near].ravel(), minlength=len(areas) + 1)[1:]
    moments = _label_moments(lab, len(areas))

    def frame(i):  # (centre, axis, elongation, length) of opening i, None below 10 pixels
        n, mean, cov = moments[0][i], moments[1][i], moments[2][i]
        return _principal_from(mean, cov) if n >= 10 else None

    def waistlike(i):
        f = frame(i)
        return f is not None and f[2] >= float(min_elongation) and f[3] >= float(min_length_px)

    k = int(np.argmax(counts)) if len(counts) and counts.max() > 0 else None
    if k is None or not waistlike(k):
        # Not on a waist opening: the most elongated waist-like one of the garment (ties: the
        # lower index).
        best = None
        for i in range(len(areas)):
            if waistlike(i) and (best is None or frame(i)[2] > frame(best)[2]):
                best = i
        if best is not None:
            k = best
    H, W = g.shape
    if k is not None and frame(k) is not None:
        centre, axis = frame(k)[0], frame(k)[1]
        solid = g | (lab > 0)
    elif k is None:
        # No opening at all near the region: the garment's outline next to it is the band's top
        # edge; its axis (major axis of the outline pixels within outline_px of the region) is
        # followed half_width_px inside the outline, toward the region.
        edge = g & ~cv2.erode(g.view(np.uint8), np.ones((3, 3), np.uint8)).view(bool)
        kk = 2 * int(outline_px) + 1
        reach = cv2.dilate(
            r.view(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kk, kk))
        ).view(bool)
        pts = np.argwhere(edge & reach).astype(np.float64)
        if len(pts) < 20:
            return None
        centre, axis, _, _ = _principal(pts)
        across = np.array([-axis[1], axis[0]])
        if float((np.argwhere(r).mean(axis=0) - centre) @ across) < 0:
            across = -across
        centre = centre + float(half_width_px) * across
        solid = g
    else:
        return None

    centre = np.asarray(centre, np.float64)
    axis = np.asarray(axis, np.float64)

    def march(sign):
        last = _march(
            np.ascontiguousarray(solid), centre, axis, float(sign), int(side_px), int(max_gap_px)
        )
        return centre + sign * last * axis

    e0, e1 = march(-1.0), march(1.0)
    band = np.zeros((H, W), np.uint8)
    cv2.line(
        band,
        (int(round(e0[1])), int(round(e0[0]))),
        (int(round(e1[1])), int(round(e1[0]))),
        1,
        thickness=2 * int(half_width_px) + 1,
    )
    out = band.view(bool) & g
    return out if out.any() else None


@njit(cache=True, nogil=True)
def _march(solid, centre, axis, sign, side_px, max_gap_px):
    """How far (pixels) the axis can be followed from ``centre``: while some pixel across it
    (within ``side_px``, rounded to the nearest pixel) is ``solid``; gaps up to ``max_gap_px``
    steps are crossed.  The arithmetic of the former numpy loop, one scalar at a time (a Python
    loop of small array operations took 3.5 ms per waist)."""
    h, w = solid.shape
    perp0, perp1 = -axis[1], axis[0]
    t, last, miss = 0.0, 0.0, 0
    while miss <= max_gap_px and t < h + w:
        t += 1.0
        p0 = centre[0] + sign * t * axis[0]
        p1 = centre[1] + sign * t * axis[1]
        hit = False
        for k in range(-side_px, side_px + 1):
            o = np.float64(k)
            r = int(np.rint(p0 + o * perp0))
            c = int(np.rint(p1 + o * perp1))
            if r >= 0 and r < h and c >= 0 and c < w and solid[r, c]:
                hit = True
                break
        if hit:
            miss, last = 0, t
        else:
            miss += 1
    return last


def neck_ring_region(
    garment_mask: np.ndarray,
    region: np.ndarray,
    contour_rc: np.ndarray,
    ring_px: int = 10,
    gap_px: int = 7,
    crack_px: int = 2,
    min_area: int = 300,
    openings=None,
):
    """A recognised neck region made to enclose its opening.

    The opening of :func:`opening_map` that the region's contour encloses most
    (at least half of it, and ``min_area`` pixels) is taken; the region
    becomes the snake's region plus a ring of ``ring_px`` around the opening,
    minus the opening, so the opening is an interior hole of the key-part
    mask and the grasp rule (:func:`~clothgrasp_ros.perception.keypart.geometry.opening_frame`)
    can find it from the mask alone.

    When no opening of the map qualifies (the band is broken and the opening
    joins the outside), the largest off-garment part inside the contour
    (at least ``min_area``) is the opening.

    Returns
    -------
    (H, W) bool, or None when the contour encloses no opening.
    """
    g = np.asarray(garment_mask, bool)
    r = np.asarray(region, bool)
    lab, ids, areas, _ = _opening_subset(g, crack_px, gap_px, min_area, openings)
    poly = np.zeros(g.shape, np.uint8)
    c = np.asarray(contour_rc, np.float64).reshape(-1, 2)
    if len(c) < 3:
        return None
    cv2.fillPoly(poly, [np.rint(c[:, ::-1]).astype(np.int32).reshape(-1, 1, 2)], 1)
    opening = None
    if len(areas):
        inside = np.bincount(lab[poly.view(bool)].ravel(), minlength=int(ids[-1]) + 1)[ids]
        frac = inside / np.maximum(areas, 1)
        k = int(np.argmax(inside))
        if inside[k] > 0 and frac[k] >= 0.5:
            opening = lab == ids[k]
    if opening is None:
        # The opening is joined to the outside (a broken band): take what of
        # it the contour encloses, the largest off-garment part inside it.
        n, cl, st, _ = cv2.connectedComponentsWithStats(
            (poly.view(bool) & ~g).view(np.uint8), connectivity=4
        )
        if n <= 1:
            return None
        k = 1 + int(np.argmax(st[1:, cv2.CC_STAT_AREA]))
        if st[k, cv2.CC_STAT_AREA] < int(min_area):
            return None
        opening = cl == k
    kk = 2 * int(ring_px) + 1
    ring = cv2.dilate(
        opening.view(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kk, kk))
    ).view(bool)
    return (r | ring) & ~opening
