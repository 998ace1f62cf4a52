"""Grasp points from the key part's geometry: the ``improved`` grasp method.

Replaces the choice among wrinkle candidates of the paper's Algorithms 2 and 3
(:mod:`.grasp`; Martínez & Ruiz-del-Solar, arXiv 1706.06694, Sec. 3.3):
:func:`neck_targets` places the two neck points in the frame of the neck
opening (the hole of the key-part mask), :func:`waist_targets` at the waist
region's ends moved inward, both from the mask alone (and, for the neck's up
direction, the candidates' centroid); :func:`points_from_candidates` gives
their 3D point and normal from the nearest wrinkle candidates, so that
grasp_node and the offline detector agree.  Pixels are (row, col) = ``rc``.
"""

from __future__ import annotations

import numpy as np

from ..keypart.geometry import as_bool_mask, contour_extremes
from ..keypart.paper.openings import mask_holes

__all__ = [
    "opening_frame",
    "neck_targets",
    "waist_targets",
    "points_from_candidates",
    "NECK_OFFSETS",
    "NECK_MIN_ELONGATION",
    "WAIST_INSET",
]

#: Neck grasp points relative to the opening, in units of its half width ``a``: (lateral, along the
#: major axis; up, along the minor axis away from the candidates), the medians on the development
#: set.
NECK_OFFSETS = {"neck_shirt": (1.40, 0.55), "neck_tshirt": (1.115, 0.41)}
#: ``min_elongation`` of :func:`opening_frame` per label: a shirt's opening (elongation ~1.25)
#: always
#: gives its axes, a t-shirt's rounder one (~1.13) only above 1.15 (best on the development set).
NECK_MIN_ELONGATION = {"neck_shirt": 0.0, "neck_tshirt": 1.15}
#: Inset of the waist grasp points from the ends of the waist region, as a
#: fraction of its length (the generator puts them 15 mm inside the ~0.42 m band).
WAIST_INSET = 0.035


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
    pts = np.argwhere(lab == k + 1).astype(np.float64)
    centre = pts.mean(axis=0)
    cov = np.cov((pts - centre).T)
    w, v = np.linalg.eigh(cov)
    l_ax = v[:, 1]
    u_ax = v[:, 0]
    body = None
    if candidates_rc is not None and len(candidates_rc):
        body = np.asarray(candidates_rc, np.float64).reshape(-1, 2).mean(axis=0)
    elong = float(np.sqrt(w[1] / w[0])) if w[0] > 0 else np.inf
    if body is not None and elong < min_elongation and np.linalg.norm(centre - body) > 0:
        # A round opening's axes are noise: "up" is then the direction from
        # the candidates' centroid to the opening.
        u_ax = (centre - body) / np.linalg.norm(centre - body)
        l_ax = np.array([-u_ax[1], u_ax[0]])
    elif body is not None:
        if float((centre - body) @ u_ax) < 0:
            u_ax = -u_ax
    elif u_ax[0] < 0:
        u_ax = -u_ax
    a = 2.0 * float(np.sqrt(max(float(l_ax @ cov @ l_ax), 0.0)))
    return centre, a, l_ax, u_ax


def neck_targets(keypart_mask, label, candidates_rc=None, offsets=None):
    """Improved Algorithm 2: the two neck grasp points from the opening's geometry.

    ``T = centre +- k_l a l + k_u a u`` (see :func:`opening_frame`,
    :data:`NECK_OFFSETS` and :data:`NECK_MIN_ELONGATION`).

    Returns
    -------
    (2, 2) float64 (row, col), ordered by column; or None (no opening).
    """
    frame = opening_frame(keypart_mask, candidates_rc, NECK_MIN_ELONGATION.get(label, 0.0))
    if frame is None:
        return None
    centre, a, l_ax, u_ax = frame
    kl, ku = (offsets or NECK_OFFSETS).get(label, NECK_OFFSETS["neck_shirt"])
    pts = np.array(
        [centre - kl * a * l_ax + ku * a * u_ax, centre + kl * a * l_ax + ku * a * u_ax]
    )
    return pts[np.lexsort((pts[:, 0], pts[:, 1]))]


def waist_targets(keypart_mask, inset=WAIST_INSET, end_tol=1.5):
    """Improved Algorithm 3: the waist region's two ends moved ``inset`` of its length inward.

    Returns
    -------
    (2, 2) float64 (row, col), ordered as :func:`contour_extremes`; or None.
    """
    ends = contour_extremes(keypart_mask, end_tol)
    if ends is None:
        return None
    d = ends[1] - ends[0]
    return np.array([ends[0] + inset * d, ends[1] - inset * d])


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
