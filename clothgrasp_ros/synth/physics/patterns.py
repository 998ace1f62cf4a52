"""Sewing patterns of the simulated garments: the front and back panels' outlines.

A pattern lies in the garment frame of :mod:`clothgrasp_ros.synth.garments`
(metres; x left-right, y from the neck or waist toward the hem). Each panel is
a closed polygon whose edges carry a tag: ``"seam"`` edges are sewn to the
same edge of the other panel (the two panels share their vertices there),
the others are openings (``"neck"``, ``"waist"``, ``"hem"``, ``"cuff"``) where
the two layers stay apart. Both panels' seam edges are the same segments, so
sampling them the same way gives the same points.

A textile (towel, napkin, blanket) has one panel and no key part.

Dimensions are adult garments lying flat, drawn at random per class: a
t-shirt 0.62-0.76 m long, a shirt or polo 0.68-0.80 m, pants 0.90-1.05 m.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Panel", "Pattern", "make_pattern", "PHYSICS_KINDS", "KEY_OPENING"]

#: What the physics engine can make: garments, then the textiles of class ``none``.
PHYSICS_KINDS = ("shirt", "tshirt", "pants", "towel", "napkin", "blanket")
#: The opening that is each garment's key part.
KEY_OPENING = {"shirt": "neck", "tshirt": "neck", "pants": "waist"}


@dataclass
class Panel:
    """One layer's outline.

    Attributes
    ----------
    xy : (K, 2) float64
        Polygon vertices, metres, garment frame.
    tags : list of str
        ``tags[i]`` is the tag of edge ``xy[i] -> xy[(i + 1) % K]``.
    """

    xy: np.ndarray
    tags: list


@dataclass
class Pattern:
    """A garment or textile ready to be meshed (:func:`~.mesh.build_mesh`).

    Attributes
    ----------
    kind : str
        One of :data:`PHYSICS_KINDS`.
    panels : list of Panel
        ``[front, back]`` for a garment, ``[sheet]`` for a textile.
    grasp_xy : (G, 2) float64
        Ground-truth grasp points (G = 2 for a garment, 0 for a textile): where a
        person takes a neck to unfold the garment (the neckline's ends at the
        shoulder seams) or a waist (its two ends).
    band : float
        Width of the key part's band along its opening, metres (0 for a textile).
    collar : float
        Width of a shirt's collar band, stand and fall, metres (0 without a collar).
    placket : tuple or None
        ``(half_width, y0, y1)`` of a shirt's button placket, metres.
    params : dict
        The drawn dimensions (written into the sample's JSON).
    collar_stand : float
        Share of the collar's width that stands (:func:`~.mesh.collar_band`).
    """

    kind: str
    panels: list
    grasp_xy: np.ndarray
    band: float = 0.0
    collar: float = 0.0
    placket: tuple = None
    params: dict = field(default_factory=dict)
    collar_stand: float = 0.4


def _arc(p0, p1, depth, n=9):
    """Points from ``p0`` to ``p1`` (excluded) sagging by ``depth`` toward +y (a neckline)."""
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    x = p0[0] + (p1[0] - p0[0]) * t
    y = p0[1] + (p1[1] - p0[1]) * t + depth * np.sin(np.pi * t)
    return np.stack([x, y], 1)


def _top(rng, kind):
    """Shirt / polo or t-shirt: body, two sleeves, a neckline open between the layers."""
    shirt = kind == "shirt"
    hw = rng.uniform(0.23, 0.29)  # half the chest width
    length = rng.uniform(0.68, 0.80) if shirt else rng.uniform(0.62, 0.76)
    na = rng.uniform(0.07, 0.085) if shirt else rng.uniform(0.075, 0.095)
    front_depth = rng.uniform(0.06, 0.08) if shirt else rng.uniform(0.07, 0.10)
    back_depth = rng.uniform(0.015, 0.025)
    drop = rng.uniform(0.03, 0.05)  # shoulder slope
    long_sleeve = shirt and rng.random() < 0.4
    sleeve = rng.uniform(0.5, 0.6) if long_sleeve else rng.uniform(0.16, 0.24)
    angle = np.radians(rng.uniform(25.0, 65.0) if not long_sleeve else rng.uniform(50.0, 80.0))
    cuff = rng.uniform(0.09, 0.12) if long_sleeve else rng.uniform(0.14, 0.18)
    armhole = rng.uniform(0.19, 0.24)
    hem_hw = hw * rng.uniform(0.95, 1.05)
    band = rng.uniform(0.022, 0.032) if shirt else rng.uniform(0.015, 0.022)
    neck_r = np.array([na, 0.0])
    s_pt = np.array([hw + 0.015, drop])
    d = np.array([np.cos(angle), np.sin(angle)])
    t_pt = s_pt + sleeve * d
    c_pt = t_pt + cuff * np.array([-d[1], d[0]])
    a_pt = np.array([hw, drop + armhole])
    h_pt = np.array([hem_hw, length])
    right = [neck_r, s_pt, t_pt, c_pt, a_pt, h_pt]
    right_tags = ["seam", "seam", "cuff", "seam", "seam", "hem"]
    # The left side runs -h -> -a -> -c -> -t -> -s, then the neck arc from -neck_r.
    left = [p * [-1.0, 1.0] for p in right[:0:-1]]
    left_tags = ["seam", "seam", "cuff", "seam", "seam"]
    panels = []
    for depth in (front_depth, back_depth):
        neck = _arc(-neck_r, neck_r, depth)
        xy = np.concatenate([np.array(right), np.array(left), neck])
        tags = right_tags + left_tags + ["neck"] * len(neck)  # the arc closes onto neck_r
        panels.append(Panel(xy=xy, tags=tags))
    step = (s_pt - neck_r) / np.linalg.norm(s_pt - neck_r)
    # Just outside the band and inside the cloth, as the procedural engine's points: the
    # neckline's end itself lies on the cloth's edge, where half the rays miss it.
    g = neck_r + 0.012 * step + np.array([0.0, band + 0.008])
    grasp = np.stack([g * [-1.0, 1.0], g])
    params = {
        "half_width": hw,
        "length": length,
        "neck_half_width": na,
        "neck_front_depth": front_depth,
        "neck_back_depth": back_depth,
        "sleeve_length": sleeve,
        "sleeve_angle_deg": float(np.degrees(angle)),
    }
    collar, stand, placket = 0.0, 0.4, None
    if shirt:
        # A polo's or shirt's collar: a stand of 2-3 cm and a fall folded over it.
        collar = rng.uniform(0.05, 0.07)
        placket = (rng.uniform(0.012, 0.018), front_depth, front_depth + rng.uniform(0.10, 0.16))
        stand = rng.uniform(0.35, 0.45)
        params["collar_width"] = collar
        params["collar_stand"] = stand
    return Pattern(kind, panels, grasp, band, collar, placket, params, stand)


def _pants(rng):
    """Pants: a waistband open between the layers, two legs with open hems."""
    ww = rng.uniform(0.18, 0.23)  # half the waist width
    rise = rng.uniform(0.26, 0.32)
    length = rng.uniform(0.90, 1.05)
    hip = ww + rng.uniform(0.02, 0.04)
    hem_out = ww + rng.uniform(-0.01, 0.03)
    hem_w = rng.uniform(0.17, 0.23)
    crotch = np.array([0.0, rise])
    right = [
        np.array([ww, 0.0]),
        np.array([hip, rise * 0.6]),
        np.array([hem_out, length]),
        np.array([hem_out - hem_w, length]),
    ]
    right_tags = ["seam", "seam", "hem", "seam"]  # waist -> hip -> hem -> inseam -> crotch
    left = [p * [-1.0, 1.0] for p in right[::-1]]
    left_tags = ["seam", "hem", "seam", "seam", "waist"]  # crotch -> ... -> -waist -> waist
    xy = np.array(right + [crotch] + left)
    tags = right_tags + left_tags
    panels = [Panel(xy=xy.copy(), tags=list(tags)), Panel(xy=xy.copy(), tags=list(tags))]
    band = rng.uniform(0.035, 0.045)
    grasp = np.array([[-ww + 0.015, band * 0.5], [ww - 0.015, band * 0.5]])  # on the band
    params = {"waist_half_width": ww, "rise": rise, "length": length, "hem_width": hem_w}
    return Pattern("pants", panels, grasp, band, 0.0, None, params)


def _textile(rng, kind):
    """Towel, napkin or blanket: one rectangular sheet, every edge a hem."""
    if kind == "towel":
        w, h = rng.uniform(0.45, 0.6), rng.uniform(0.7, 0.95)
    elif kind == "napkin":
        w = rng.uniform(0.3, 0.45)
        h = w * rng.uniform(0.9, 1.2)
    else:
        w, h = rng.uniform(0.9, 1.2), rng.uniform(0.9, 1.3)
    xy = np.array([[-w / 2, 0.0], [w / 2, 0.0], [w / 2, h], [-w / 2, h]])
    return Pattern(
        kind, [Panel(xy=xy, tags=["hem"] * 4)], np.zeros((0, 2)), params={"width": w, "height": h}
    )


def make_pattern(kind: str, rng: np.random.Generator) -> Pattern:
    """Draw a garment's or textile's pattern.

    Parameters
    ----------
    kind : {'shirt', 'tshirt', 'pants', 'towel', 'napkin', 'blanket'}
    rng : numpy.random.Generator

    Returns
    -------
    Pattern
    """
    if kind not in PHYSICS_KINDS:
        raise ValueError(f"kind must be one of {PHYSICS_KINDS}, got {kind!r}")
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if kind in ("shirt", "tshirt"):
        return _top(rng, kind)
    if kind == "pants":
        return _pants(rng)
    return _textile(rng, kind)
