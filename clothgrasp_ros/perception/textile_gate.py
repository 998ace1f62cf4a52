"""A garment-level gate: reject frames whose garment mask is a (folded) rectangle.

Towels, napkins and blankets have no key part, yet their hems and folded
edges get key-part votes from the k-NN. Their outline, however, is that of a
rectangle folded once or twice: convex (a fold of a convex shape along a line
stays convex or nearly so), and without the deep concavities of a shirt's
armpits or the gap between a pair of pants' legs. The gate measures the
garment mask's outline (its holes filled, so a neck opening does not count)
and calls the frame a textile when it is solid and has no deep concave
defect. The thresholds are tuned on synthetic seeds only (``docs/accuracy.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["ShapeFeatures", "shape_features", "is_textile"]


@dataclass(frozen=True)
class ShapeFeatures:
    """Cheap shape features of a garment mask's largest outline.

    Attributes
    ----------
    area : float
        Pixels inside the outline (holes filled).
    solidity : float
        ``area / convex hull area``, in (0, 1].
    rectangularity : float
        ``area / area of the smallest rotated rectangle around it``, in (0, 1].
    defects : int
        Concave defects of the outline deeper than ``defect_depth`` times
        ``sqrt(area)``.
    max_defect : float
        The deepest defect over ``sqrt(area)`` (0 for a convex outline).
    """

    area: float
    solidity: float
    rectangularity: float
    defects: int
    max_defect: float


def shape_features(mask, defect_depth: float = 0.08) -> ShapeFeatures:
    """Shape features of the largest connected outline of ``mask``.

    Parameters
    ----------
    mask : (H, W) array_like of bool
        The garment's pixels.
    defect_depth : float
        Least depth of a counted concave defect, as a fraction of ``sqrt(area)``.

    Returns
    -------
    ShapeFeatures
        All zeros (solidity and rectangularity 0) for an empty mask.

    Raises
    ------
    ValueError
        ``mask`` is not 2-D, or ``defect_depth`` is negative.
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must be a 2-D (H, W) array, got shape {m.shape}")
    if not defect_depth >= 0:
        raise ValueError(f"defect_depth must be >= 0, got {defect_depth!r}")
    cnts = cv2.findContours(
        np.ascontiguousarray(m, dtype=bool).astype(np.uint8),
        cv2.RETR_EXTERNAL,
        cv2.CHAIN_APPROX_NONE,
    )[0]
    if not cnts:
        return ShapeFeatures(0.0, 0.0, 0.0, 0, 0.0)
    cnt = max(cnts, key=cv2.contourArea)
    filled = np.zeros(m.shape, np.uint8)
    cv2.drawContours(filled, [cnt], -1, 1, -1)
    area = float(filled.sum())
    hull = cv2.convexHull(cnt)
    hull_img = np.zeros(m.shape, np.uint8)
    cv2.drawContours(hull_img, [hull], -1, 1, -1)
    solidity = area / max(float(hull_img.sum()), 1.0)
    (_, _), (rw, rh), _ = cv2.minAreaRect(cnt)
    rect = (rw + 1.0) * (rh + 1.0)  # pixel centres -> pixel areas
    rectangularity = min(1.0, area / max(rect, 1.0))
    depths = np.zeros(0)
    if len(cnt) >= 4:
        idx = cv2.convexHull(cnt, returnPoints=False)
        if idx is not None and len(idx) >= 3:
            idx = np.sort(idx.ravel())[:, None].astype(np.int32)  # monotonic for convexityDefects
            try:
                d = cv2.convexityDefects(cnt, idx)
            except cv2.error:  # a self-intersecting outline
                d = None
            if d is not None:
                depths = d.reshape(-1, 4)[:, 3] / 256.0
    scale = np.sqrt(max(area, 1.0))
    rel = depths / scale
    return ShapeFeatures(
        area=area,
        solidity=float(solidity),
        rectangularity=float(rectangularity),
        defects=int(np.count_nonzero(rel >= defect_depth)),
        max_defect=float(rel.max()) if rel.size else 0.0,
    )


def is_textile(
    features: ShapeFeatures, min_solidity: float = 0.9, max_defect: float = 0.08
) -> bool:
    """Whether a garment mask's shape is that of a folded rectangle (no key part to find).

    Parameters
    ----------
    features : ShapeFeatures
        From :func:`shape_features`.
    min_solidity : float
        Least solidity of a textile.
    max_defect : float
        Deepest concave defect (over ``sqrt(area)``) a textile may have.

    Returns
    -------
    bool
        True when ``solidity >= min_solidity`` and ``max_defect`` is not exceeded;
        False for an empty mask.
    """
    if not isinstance(features, ShapeFeatures):
        raise TypeError(f"features must be ShapeFeatures, got {type(features).__name__}")
    if features.area <= 0:
        return False
    return features.solidity >= min_solidity and features.max_defect <= max_defect
