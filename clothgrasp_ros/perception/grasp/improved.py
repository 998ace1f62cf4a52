"""Grasp points from the key part's geometry: the ``improved`` grasp method.

Replaces the choice among wrinkle candidates of the paper's Algorithms 2 and 3
(:mod:`.paper`; Martínez & Ruiz-del-Solar, arXiv 1706.06694, Sec. 3.3):
:func:`neck_targets` places the two neck points in the frame of the neck
opening (the hole of the key-part mask; the region's own frame where the
opening is missing or small), :func:`waist_targets` along the waist
region's major axis, near its ends, both from the mask alone (and, for the neck's up
direction, the candidates' centroid); :func:`points_from_candidates` gives
their 3D point and normal from the nearest wrinkle candidates, so that
grasp_node and the offline detector agree.  Pixels are (row, col) = ``rc``.
"""

from __future__ import annotations

import numpy as np

from ..keypart.geometry import opening_frame, region_frame

__all__ = [
    "neck_targets",
    "waist_targets",
    "points_from_candidates",
    "NECK_OFFSETS",
    "NECK_MIN_ELONGATION",
    "NECK_REGION",
    "WAIST_REACH",
]

#: Neck grasp points relative to the opening, in units of its half width ``a``: (lateral,
#: along the major axis; up, along the minor axis away from the candidates), the medians on
#: the development set.
NECK_OFFSETS = {"neck_shirt": (1.40, 0.55), "neck_tshirt": (1.115, 0.41)}
#: ``min_elongation`` of :func:`opening_frame` per label: a shirt's opening (elongation
#: ~1.25) always gives its axes, a t-shirt's rounder one (~1.13) only above 1.15 (best on
#: the development set).
NECK_MIN_ELONGATION = {"neck_shirt": 0.0, "neck_tshirt": 1.15}
#: Where a neck's opening is missing or small, its points are placed from the region's own
#: frame (:func:`..keypart.geometry.region_frame`): ``min_opening``, the opening's half width
#: under which it does not count, as a fraction of the region's; ``scale``, the half width
#: ``a`` the offsets apply to, as a fraction of the region's; ``up``, the centre moved along
#: ``u`` by that fraction of the region's half width.  Chosen on the training seeds' held-out
#: tenths (the physics and procedural necks the bundled net recognises; a plateau of 139-142
#: against 82 points right, its middle; docs/accuracy.md): a net's neck region is the collar
#: band, its opening often filled or a gap in the band, which gave points a third of the
#: neck's width apart.
NECK_REGION = {"min_opening": 0.35, "scale": 0.7, "up": 0.075}
#: The waist grasp points lie this many half widths of the waist region
#: (:func:`..keypart.geometry.region_frame`) to each side of its centre, along its major
#: axis: 0.8 half widths is 0.46 of a straight band's length, its ends at 0.5.  Chosen on
#: the training seeds' held-out tenths (the waists the bundled net recognises, Table 3's one
#: and both points right: 60 on a plateau of 0.75-0.85, against 49 for the region's contour
#: ends moved 3.5 % of its length in, the rule before; docs/accuracy.md).
WAIST_REACH = 0.8


def neck_targets(keypart_mask, label, candidates_rc=None, offsets=None, region=None):
    """Improved Algorithm 2: the two neck grasp points from the opening's geometry.

    ``T = centre +- k_l a l + k_u a u`` (see :func:`opening_frame`,
    :data:`NECK_OFFSETS` and :data:`NECK_MIN_ELONGATION`).  Where the mask has
    no opening, or one whose half width is under ``region["min_opening"]`` of
    the region's own (:func:`region_frame`), the region's frame is used: its
    centre moved ``region["up"]`` of its half width along ``u``, and
    ``region["scale"]`` of its half width as ``a``.

    Parameters
    ----------
    region : dict or None
        The keys of :data:`NECK_REGION` (None: those); ``{"min_opening": 0}``
        with no opening: None, as the rule was before the region frame.

    Returns
    -------
    (2, 2) float64 (row, col), ordered by column; or None (no opening and no region).
    """
    rule = dict(NECK_REGION, **(region or {}))
    frame = opening_frame(keypart_mask, candidates_rc, NECK_MIN_ELONGATION.get(label, 0.0))
    if rule["min_opening"] > 0:
        own = region_frame(keypart_mask, candidates_rc)
        if own is not None and (frame is None or frame[1] < rule["min_opening"] * own[1]):
            centre, a_r, l_ax, u_ax = own
            frame = (centre + rule["up"] * a_r * u_ax, rule["scale"] * a_r, l_ax, u_ax)
    if frame is None:
        return None
    centre, a, l_ax, u_ax = frame
    kl, ku = (offsets or NECK_OFFSETS).get(label, NECK_OFFSETS["neck_shirt"])
    pts = np.array(
        [centre - kl * a * l_ax + ku * a * u_ax, centre + kl * a * l_ax + ku * a * u_ax]
    )
    return pts[np.lexsort((pts[:, 0], pts[:, 1]))]


def waist_targets(keypart_mask, reach=WAIST_REACH):
    """Improved Algorithm 3: the two waist grasp points along the waist region's major axis.

    ``T = centre +- reach a l`` in the region's own frame (centre, half width
    ``a``, major axis ``l``: :func:`region_frame`).  A frame of the region's
    pixels rather than its contour's two extremes: a net's waist region ends
    raggedly, and its extremes moved a fixed fraction of its length inward
    missed the physics waists' labelled points (2-3 of 18-20 right on the
    physics reporting sets against 8-11 now).

    Returns
    -------
    (2, 2) float64 (row, col), ordered by column then row; or None (fewer than 3 pixels).
    """
    frame = region_frame(keypart_mask)
    if frame is None:
        return None
    centre, a, l_ax, _ = frame
    pts = np.array([centre - reach * a * l_ax, centre + reach * a * l_ax])
    return pts[np.lexsort((pts[:, 0], pts[:, 1]))]


def points_from_candidates(targets_rc, rc, xyz, normals, k=8):
    """3D point and normal at target pixels from the nearest wrinkle candidates.

    ``xyz ~ A [row, col, 1]`` fitted by least squares to the ``k`` candidates
    nearest to each target (their mean when fewer than 3 or collinear),
    evaluated at the target; the normal is their mean normal, normalised.

    Parameters
    ----------
    targets_rc : (T, 2) float or int
        Target pixels (row, col).
    rc : (N, 2) int
        Wrinkle candidate pixels (row, col), N >= 1.
    xyz : (N, 3) float
        Candidate points, metres.
    normals : (N, 3) float
        Candidate normals toward the camera.
    k : int >= 1
        Neighbours per target.

    Returns
    -------
    points : (T, 3) float32, metres
    normals : (T, 3) float32, unit
    """
    rc = np.asarray(rc, np.float64).reshape(-1, 2)
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    normals = np.asarray(normals, np.float64).reshape(-1, 3)
    P, N = [], []
    for t in np.asarray(targets_rc, np.float64).reshape(-1, 2):
        d = np.linalg.norm(rc - t, axis=1)
        idx = np.argsort(d, kind="stable")[:k]
        A = np.c_[rc[idx], np.ones(len(idx))]
        if len(idx) >= 3 and np.linalg.matrix_rank(A) == 3:
            coef, *_ = np.linalg.lstsq(A, xyz[idx], rcond=None)
            p = np.r_[t, 1.0] @ coef
        else:
            p = xyz[idx].mean(axis=0)
        n = normals[idx].mean(axis=0)
        n /= max(np.linalg.norm(n), 1e-12)
        P.append(p)
        N.append(n)
    return np.asarray(P, np.float32), np.asarray(N, np.float32)
