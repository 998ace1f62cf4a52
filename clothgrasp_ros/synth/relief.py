"""3D relief of a garment: wrinkles, crumpling and partial fold-overs.

All functions work in place on the garment's metric grid
(:class:`~clothgrasp_ros.synth.garments.GarmentRaster`); heights are metres
above the table.
"""

from __future__ import annotations

import cv2
import numpy as np

from .garments import PART_CODES, GarmentRaster

__all__ = [
    "WRINKLE_LEVELS",
    "FOLD_LEVELS",
    "add_crumpling",
    "add_wrinkles",
    "fold_over",
    "fold_count",
    "reflect_fold",
]

#: Number of wrinkle ridges (min, max) per square metre of cloth, by level.
WRINKLE_LEVELS = {"low": (8, 16), "medium": (20, 34), "high": (40, 60)}
#: Probability of a first and of a second fold-over, by level.
FOLD_LEVELS = {"none": (0.0, 0.0), "some": (0.35, 0.0), "many": (0.85, 0.45)}


def _smooth_noise(rng, shape, sigma_cells):
    """Zero-mean, unit-std low-frequency noise on a grid."""
    small = (max(2, int(shape[0] / sigma_cells) + 3), max(2, int(shape[1] / sigma_cells) + 3))
    n = rng.standard_normal(small).astype(np.float32)
    n = cv2.resize(n, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    n = cv2.GaussianBlur(n, (0, 0), sigma_cells * 0.35)
    n -= n.mean()
    return n / (n.std() + 1e-9)


def _soft_mask(cloth, res, width=0.01):
    d = cv2.distanceTransform(np.pad(cloth.astype(np.uint8), 1), cv2.DIST_L2, 5)[1:-1, 1:-1] * res
    return np.clip(d / width, 0.0, 1.0).astype(np.float32)


def add_crumpling(g: GarmentRaster, rng: np.random.Generator, amplitude: float) -> None:
    """Lift the cloth by low-frequency bumps (air trapped under and between the layers).

    Parameters
    ----------
    amplitude : float
        Peak lift in metres (a few millimetres).
    """
    res = g.canvas.res
    n = _smooth_noise(rng, g.cloth.shape, 0.12 / res) + 0.5 * _smooth_noise(
        rng, g.cloth.shape, 0.05 / res
    )
    lift = amplitude * np.clip(0.5 + 0.35 * n, 0.0, 1.5)
    lift *= _soft_mask(g.cloth, res, 0.03)
    keep = g.part == PART_CODES["opening"]
    lift[keep] *= 0.4
    g.height += lift.astype(np.float32)


def _random_curve(rng, start, length, res):
    """A smooth random curve (N, 2) metres from ``start``, ``length`` metres long."""
    n = max(8, int(length / 0.01))
    heading = rng.uniform(0, 2 * np.pi)
    turn = np.cumsum(rng.normal(0.0, 0.06, n))  # slowly turning
    ang = heading + np.convolve(turn, np.ones(5) / 5, mode="same")
    step = length / n
    pts = np.cumsum(np.stack([np.cos(ang), np.sin(ang)], 1) * step, axis=0)
    return np.asarray(start) + pts - pts[n // 2]


def add_wrinkles(g: GarmentRaster, rng: np.random.Generator, level: str) -> list:
    """Add Gaussian ridges along random smooth curves over the cloth.

    Each ridge is 3-30 mm high and 5-40 mm wide (full width at half height),
    tapering to nothing at its ends; the number per area depends on ``level``.
    Ridges are softened on the key part's band so the band stays recognisable.

    Returns
    -------
    list of dict
        Per wrinkle: ``height``, ``width``, ``length`` (metres).
    """
    if level not in WRINKLE_LEVELS:
        raise ValueError(f"level must be one of {tuple(WRINKLE_LEVELS)}, got {level!r}")
    cv = g.canvas
    res = cv.res
    area = g.cloth.sum() * res * res
    lo, hi = WRINKLE_LEVELS[level]
    count = int(round(rng.uniform(lo, hi) * area))
    rows, cols = np.nonzero(g.cloth & ~g.keypart)
    if rows.size == 0 or count == 0:
        return []
    acc = np.zeros(cv.shape, np.float32)
    info = []
    for _ in range(count):
        i = rng.integers(rows.size)
        start = cv.to_metres([[cols[i], rows[i]]])[0]
        # Many small wrinkles, few big folds (heights skewed low).
        h = 0.003 + 0.027 * rng.beta(1.2, 4.0)
        w = float(np.clip(0.005 + 0.035 * rng.beta(1.5, 3.0) + 0.6 * (h - 0.003), 0.005, 0.04))
        length = rng.uniform(0.08, 0.35)
        curve = _random_curve(rng, start, length, res)
        sigma = w / 2.3548 / res  # FWHM -> sigma, in cells
        cr = cv.to_cell(curve)
        pad = int(3 * sigma) + 2
        c0, r0 = np.floor(cr.min(0)).astype(int) - pad
        c1, r1 = np.ceil(cr.max(0)).astype(int) + pad
        c0, r0 = max(c0, 0), max(r0, 0)
        c1, r1 = min(c1, cv.shape[1]), min(r1, cv.shape[0])
        if c1 - c0 < 3 or r1 - r0 < 3:
            continue
        roi = np.zeros((r1 - r0, c1 - c0), np.float32)
        taper = np.sin(np.linspace(0, np.pi, len(cr))) ** 0.8
        pts = np.round((cr - [c0, r0]) * 16).astype(np.int32)
        for k in range(len(pts) - 1):
            cv2.line(
                roi,
                tuple(pts[k]),
                tuple(pts[k + 1]),
                float(max(taper[k], taper[k + 1])),
                1,
                cv2.LINE_8,
                4,
            )
        # A one-cell line blurred by a Gaussian of sigma s peaks at 1 / (sqrt(2 pi) s).
        ridge = cv2.GaussianBlur(roi, (0, 0), sigma) * np.float32(np.sqrt(2 * np.pi) * sigma)
        np.maximum(acc[r0:r1, c0:c1], h * np.clip(ridge, 0, 1.2), out=acc[r0:r1, c0:c1])
        info.append({"height": float(h), "width": w, "length": float(length)})
    damp = np.ones(cv.shape, np.float32)
    damp[g.keypart] = 0.15
    damp = cv2.GaussianBlur(damp, (0, 0), 0.01 / res)
    g.height += acc * damp * _soft_mask(g.cloth, res, 0.015)
    return info


def fold_count(rng: np.random.Generator, folds) -> int:
    """Number of fold-overs for a sample: ``folds`` is a level name or a probability in [0, 1]."""
    if isinstance(folds, str) and folds in FOLD_LEVELS:
        p1, p2 = FOLD_LEVELS[folds]
    else:
        try:
            p1 = float(folds)
        except (TypeError, ValueError):
            raise ValueError(
                f"folds must be one of {tuple(FOLD_LEVELS)} or a probability, got {folds!r}"
            ) from None
        if not 0.0 <= p1 <= 1.0:
            raise ValueError(f"folds probability must be in [0, 1], got {p1}")
        p2 = 0.0
    n = int(rng.random() < p1)
    if n:
        n += int(rng.random() < p2)
    return n


def fold_over(g: GarmentRaster, rng: np.random.Generator, covered: np.ndarray, tries: int = 40):
    """Fold a part of the garment (a sleeve, a leg or a corner) over the rest.

    The cloth beyond a random line is reflected across it and laid on top of
    what is there. The moved part never contains the key part or the grasp
    points, but it may land on them (``covered`` marks what lies under a fold).

    Parameters
    ----------
    covered : (rows, cols) bool
        Updated in place: True where the cloth is now under a folded part.

    Returns
    -------
    dict or None
        The fold's line (point, normal in garment-frame metres) and moved area
        fraction; None when no admissible fold was found.
    """
    cv = g.canvas
    res = cv.res
    X, Y = cv.grid()
    cloth = g.cloth
    protect = cv2.dilate(g.keypart.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool)
    for p in g.grasp_xy:
        c, r = cv.to_cell([p])[0]
        cv2.circle(protect.view(np.uint8), (int(round(c)), int(round(r))), int(0.03 / res), 1, -1)
    total = cloth.sum()
    centroid = np.array([X[cloth].mean(), Y[cloth].mean()])
    prefer = g.limb if g.limb.any() and rng.random() < 0.7 else cloth
    rows, cols = np.nonzero(prefer & ~protect)
    if rows.size == 0:
        return None
    for _ in range(tries):
        i = rng.integers(rows.size)
        q = np.array([X[rows[i], cols[i]], Y[rows[i], cols[i]]])
        out = q - centroid
        ang = np.arctan2(out[1], out[0]) + rng.normal(0.0, 0.6)
        n = np.array([np.cos(ang), np.sin(ang)])
        c = n @ q - rng.uniform(0.05, 0.3)
        side = (X * n[0] + Y * n[1]) > c
        moved = cloth & side
        frac = moved.sum() / total
        if not (0.04 <= frac <= 0.35) or (moved & protect).any():
            continue
        info = reflect_fold(g, n, c, covered, side=side, moved=moved)
        if info is None:  # most of it must stay on the grid
            continue
        info["point"] = [float(v) for v in q]
        return info
    return None


def reflect_fold(
    g: GarmentRaster, n, c: float, covered: np.ndarray, side=None, moved=None, bridge: float = 0.0
):
    """Fold the cloth beyond the line ``n . p = c`` over the rest (in place).

    The cloth on the side ``n . p > c`` is reflected across the line and laid
    on top of what lies there: two layers, the flap's edge a step in height
    (at least 4 mm), the fold line a rounded bend a few millimetres high.

    Parameters
    ----------
    g : GarmentRaster
        Changed in place (cloth, height, part, limb, albedo when set).
    n : (2,) float
        Unit normal of the fold line, garment-frame metres.
    c : float
        Offset of the line, metres.
    covered : (rows, cols) bool
        Updated in place: True where the cloth is now under the flap.
    side, moved : (rows, cols) bool, optional
        The half-plane beyond the line and the cloth on it, when already computed.
    bridge : float
        Metres: the flap rests on the highest cloth within this distance (a
        grey dilation, then smoothed), so it bridges openings and seams below
        it instead of following them; 0 lays it on the surface as it is.

    Returns
    -------
    dict or None
        ``normal``, ``offset`` (metres) and ``moved_fraction``; None (and
        nothing changed) when less than half of the flap would land on the grid.
    """
    cv = g.canvas
    res = cv.res
    X, Y = cv.grid()
    n = np.asarray(n)  # fold_over's float32 normal keeps its float32 arithmetic
    cloth = g.cloth
    if side is None:
        side = (X * n[0] + Y * n[1]) > c
    if moved is None:
        moved = cloth & side
    total = max(1, int(cloth.sum()))
    frac = moved.sum() / total
    # Reflection across the line n.p = c: s = p - 2 (n.p - c) n (an involution).
    dist = X * n[0] + Y * n[1] - c
    sx = ((X - 2 * dist * n[0] - cv.x0) / res).astype(np.float32)
    sy = ((Y - 2 * dist * n[1] - cv.y0) / res).astype(np.float32)
    src_moved = cv2.remap(moved.astype(np.uint8), sx, sy, cv2.INTER_NEAREST, borderValue=0).astype(
        bool
    )
    land = src_moved & ~side  # where the flipped part lies now
    if land.sum() < 0.5 * moved.sum():  # most of it must stay on the grid
        return None
    h_src = cv2.remap(g.height, sx, sy, cv2.INTER_LINEAR, borderValue=0.0)
    part_src = cv2.remap(g.part, sx, sy, cv2.INTER_NEAREST, borderValue=0)
    under = np.where(cloth & ~side, g.height, 0.0)
    if bridge > 0:
        k = 2 * max(1, int(round(bridge / res))) + 1
        rest = cv2.dilate(under.astype(np.float32), np.ones((k, k), np.uint8))
        rest = cv2.GaussianBlur(rest, (0, 0), k / 4.0)
        under = np.where(cloth & ~side, np.maximum(under, rest), 0.0)
    # Bend: the cloth rolls over the fold line, a rounded edge a few mm high.
    bend = np.exp(-((dist / 0.012) ** 2)) * 0.004
    new_h = np.where(land, under + np.maximum(h_src, 0.004) + bend, np.where(side, 0.0, g.height))
    covered[:] = np.where(side, False, covered | (land & cloth))
    g.part[:] = np.where(land, part_src, np.where(side, 0, g.part))
    g.cloth[:] = (cloth & ~side) | land
    g.height[:] = np.where(g.cloth, new_h, 0.0).astype(np.float32)
    g.limb[:] &= ~side
    if g.albedo is not None:  # the reverse side of the same fabric, a little darker
        a_src = cv2.remap(g.albedo, sx, sy, cv2.INTER_LINEAR, borderValue=(0, 0, 0))
        g.albedo[:] = np.where(land[..., None], a_src * 0.93, g.albedo)
    return {
        "normal": [float(v) for v in n],
        "offset": float(c),
        "moved_fraction": float(frac),
    }
