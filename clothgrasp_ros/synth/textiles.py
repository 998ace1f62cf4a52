"""Textiles without a key part: towels, napkins (dishcloths) and blankets, folded once or twice.

A textile is a rectangle of cloth lying flat on the table (its own metric
frame, metres, as in :mod:`.garments`) with a hem band along its border
(a few millimetres to centimetres wide, slightly thicker than the cloth) and,
for towels, a flat woven band across each end. It has no key part and no
grasp point: the right answer of the detector on it is no detection (dataset
class ``none``).

Folds are those of the real frames (``shared/realdata``): a corner turned
over (a triangle flap) or one side laid over the rest (a rectangular flap);
the flap lies on top, two layers, its edge a step in depth
(:func:`~clothgrasp_ros.synth.relief.reflect_fold`).

Sizes (metres, short x long side): napkin 0.30-0.45 x 0.30-0.45, towel
0.40-0.60 x 0.80-1.20, blanket 0.90-1.40 x 1.20-1.80 (larger than the view
of a camera 0.7-1.2 m above the table once unfolded, so it may leave the
image partly).
"""

from __future__ import annotations

import numpy as np

from .garments import PART_CODES, GarmentRaster, _canvas_for, _smooth_profile
from .relief import reflect_fold

__all__ = ["TEXTILE_KINDS", "TEXTILE_SIZES", "make_textile", "fold_textile", "textile_texture"]

#: The textile kinds of class ``none``.
TEXTILE_KINDS = ("towel", "napkin", "blanket")

#: (short side range, long side range, cloth thickness range, hem width range), metres.
TEXTILE_SIZES = {
    "napkin": ((0.30, 0.45), (0.30, 0.45), (0.0008, 0.0016), (0.005, 0.012)),
    "towel": ((0.40, 0.60), (0.80, 1.20), (0.0025, 0.0045), (0.010, 0.020)),
    "blanket": ((0.90, 1.40), (1.20, 1.80), (0.0030, 0.0060), (0.015, 0.030)),
}

#: Probability of 0, 1 and 2 folds.
FOLD_PROBABILITIES = (0.1, 0.5, 0.4)


def textile_texture(kind: str, rng: np.random.Generator) -> str:
    """The fabric's texture name: towels terry, napkins plain or checked, blankets terry or plain."""
    if kind == "towel":
        return "terry"
    if kind == "napkin":
        return ("plain", "checks", "terry")[rng.choice(3, p=[0.5, 0.3, 0.2])]
    return ("terry", "plain")[int(rng.random() < 0.5)]


def make_textile(kind: str, rng: np.random.Generator, res: float = 0.002) -> GarmentRaster:
    """Draw a towel, napkin or blanket lying flat, unfolded.

    Parameters
    ----------
    kind : {'towel', 'napkin', 'blanket'}
    rng : numpy.random.Generator
    res : float
        Grid cell size in metres (default 2 mm).

    Returns
    -------
    GarmentRaster
        ``cls`` is ``kind``; ``keypart``, ``opening`` and ``limb`` are empty,
        ``grasp_xy`` is (0, 2); the hem band's cells are ``PART_CODES["trim"]``.
        ``params``: ``width``, ``length``, ``thickness``, ``hem_width``,
        ``hem_height`` (metres).

    Raises
    ------
    ValueError
        An unknown ``kind`` or a ``res`` outside 0.5-10 mm.
    """
    if kind not in TEXTILE_KINDS:
        raise ValueError(f"kind must be one of {TEXTILE_KINDS}, got {kind!r}")
    if not (0.0005 <= res <= 0.01):
        raise ValueError(f"res must be between 0.5 mm and 10 mm, got {res!r}")
    (w_lo, w_hi), (l_lo, l_hi), (t_lo, t_hi), (h_lo, h_hi) = TEXTILE_SIZES[kind]
    width, length = rng.uniform(w_lo, w_hi), rng.uniform(l_lo, l_hi)
    if width > length:
        width, length = length, width
    thick = rng.uniform(t_lo, t_hi)
    hem_w = rng.uniform(h_lo, h_hi)
    hem_h = thick * rng.uniform(0.25, 0.5) + 0.0004
    outline = np.array(
        [[-width / 2, 0.0], [width / 2, 0.0], [width / 2, length], [-width / 2, length]]
    )
    cv = _canvas_for([outline], res, margin=0.03)
    cloth = cv.polygon(outline)
    X, Y = cv.grid()
    d = cv.distance_inside(cloth)
    height = thick * _smooth_profile(d, 0.004)
    part = np.where(cloth, PART_CODES["body"], 0).astype(np.uint8)
    hem = cloth & (d <= hem_w)
    height[hem] += hem_h * _smooth_profile(d[hem], 0.002)
    part[hem] = PART_CODES["trim"]
    params = {
        "width": width,
        "length": length,
        "thickness": thick,
        "hem_width": hem_w,
        "hem_height": hem_h,
    }
    if kind == "towel":  # a flat woven band across each end, thinner than the terry
        band_w, band_at = rng.uniform(0.03, 0.06), rng.uniform(0.04, 0.10)
        for y0 in (band_at, length - band_at - band_w):
            band = cloth & ~hem & (Y >= y0) & (Y <= y0 + band_w)
            height[band] -= thick * 0.35
        params["end_band_width"] = band_w
    empty = np.zeros(cv.shape, bool)
    return GarmentRaster(
        kind,
        cv,
        cloth,
        np.where(cloth, height, 0.0).astype(np.float32),
        part,
        empty,
        empty.copy(),
        empty.copy(),
        np.zeros((0, 2)),
        params,
    )


def fold_textile(g: GarmentRaster, rng: np.random.Generator, covered: np.ndarray, tries: int = 20):
    """Fold a corner (triangle flap) or a side (rectangular flap) of a textile over the rest.

    Parameters
    ----------
    g : GarmentRaster
        A textile (:func:`make_textile`), possibly folded already; changed in place.
    rng : numpy.random.Generator
    covered : (rows, cols) bool
        Updated in place: True where the cloth lies under a flap.
    tries : int
        Random fold lines tried before giving up.

    Returns
    -------
    dict or None
        ``kind`` (``corner`` or ``side``), ``normal``, ``offset`` (metres) and
        ``moved_fraction`` of the fold; None when no line moved 5-50 % of the cloth.
    """
    cv = g.canvas
    X, Y = cv.grid()
    cloth = g.cloth
    if not cloth.any():
        return None
    xs, ys = X[cloth], Y[cloth]
    total = cloth.sum()
    for _ in range(tries):
        corner = rng.random() < 0.55
        if corner:  # a diagonal line across a corner of the cloth's bounding box
            ang = np.radians(45.0 + 90.0 * rng.integers(4) + rng.normal(0.0, 12.0))
        else:  # a line parallel to a side
            ang = np.radians(90.0 * rng.integers(4) + rng.normal(0.0, 6.0))
        n = np.array([np.cos(ang), np.sin(ang)])
        proj = xs * n[0] + ys * n[1]
        lo, hi = proj.min(), proj.max()
        c = hi - rng.uniform(0.15, 0.5 if not corner else 0.6) * (hi - lo)
        moved = cloth & ((X * n[0] + Y * n[1]) > c)
        frac = moved.sum() / total
        if not 0.05 <= frac <= 0.5:
            continue
        info = reflect_fold(g, n, c, covered, moved=moved, bridge=0.01)
        if info is not None:
            info["kind"] = "corner" if corner else "side"
            return info
    return None


def textile_fold_count(rng: np.random.Generator) -> int:
    """0, 1 or 2 folds with :data:`FOLD_PROBABILITIES`."""
    return int(rng.choice(3, p=FOLD_PROBABILITIES))
