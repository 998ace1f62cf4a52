"""The table under a physics scene: wood, white, grey or dark, textured, its colour drawn.

The kinds and their odds follow the real frames' tables (the 29 frames of
``shared/realdata`` with their labelled masks, the table being the pixels
15 px or more outside the mask): their mean colour is light, grey level
0.74-0.89 between the 10th and 90th percentile, median RGB (0.84, 0.78,
0.78), one set grey (0.57); their local texture (grey level less its 31 px
box blur) has a standard deviation of 0.009. So most tables here are white
or light grey, and grey, wood and dark ones make the rest. A share of the
scenes pairs the table with the cloth, a light table under a light cloth and
a dark one under a dark cloth (the colour outline's hard cases).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["TABLE_KINDS", "MATCH_SHARE", "draw_table", "table_colour"]

#: Kind -> (linear RGB, odds, texture amplitude, grain).
TABLE_KINDS = {
    "white": ((0.93, 0.92, 0.90), 0.55, 0.02, False),
    "light_grey": ((0.84, 0.83, 0.82), 0.2, 0.02, False),
    "grey": ((0.58, 0.59, 0.58), 0.1, 0.02, False),
    "wood": ((0.72, 0.58, 0.42), 0.075, 0.04, True),
    "dark": ((0.22, 0.21, 0.20), 0.075, 0.02, False),
}
#: Share of the scenes whose table matches the cloth's lightness.
MATCH_SHARE = 0.2


def draw_table(rng: np.random.Generator, cloth_rgb) -> dict:
    """Draw a table for a cloth of base colour ``cloth_rgb`` (3,) linear RGB in [0, 1].

    Returns
    -------
    dict
        ``kind``, ``rgb`` (3,) float32, ``texture`` (amplitude), ``grain`` (bool),
        ``freq`` (rad/m of the grain or the mottling), ``matched`` (bool).
    """
    names = list(TABLE_KINDS)
    odds = np.array([TABLE_KINDS[n][1] for n in names])
    matched = bool(rng.random() < MATCH_SHARE)
    if matched:
        light = float(np.mean(cloth_rgb))
        # The kind nearest the cloth's lightness: light on light, dark on dark.
        gap = [abs(np.mean(TABLE_KINDS[n][0]) - light) for n in names]
        kind = names[int(np.argmin(gap))]
    else:
        kind = names[int(rng.choice(len(names), p=odds / odds.sum()))]
    rgb, _, texture, grain = TABLE_KINDS[kind]
    rgb = np.clip(np.array(rgb) * rng.uniform(0.93, 1.05) + rng.normal(0, 0.01, 3), 0, 1)
    return {
        "kind": kind,
        "rgb": rgb.astype(np.float32),
        "texture": float(texture),
        "grain": bool(grain),
        "freq": float(rng.uniform(60, 140)),
        "phase": float(rng.uniform(0, 2 * np.pi)),
        "matched": matched,
    }


def table_colour(table: dict, points, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) float32 table colour at the table-frame points (H, W, 3), metres.

    Wood has a grain (a sine along x bent by a slower one along y), the others
    a faint mottling (two crossed sines); their amplitude is the table's
    ``texture``; and every table a fine speckle (noise blurred by 1.5 px, half
    as much), the surface's own texture at the camera's pixel: with the sensor's
    colour noise the real tables' high-pass standard deviation, 0.009 (0.005
    without the speckle).
    """

    x, y = points[..., 0], points[..., 1]
    f, ph = table["freq"], table["phase"]
    if table["grain"]:
        t = np.sin(x * f + 3.0 * np.sin(y * 9.0) + ph)
    else:
        t = 0.5 * (np.sin(x * f * 0.3 + ph) + np.sin(y * f * 0.23 - ph))
    speckle = cv2.GaussianBlur(rng.standard_normal(x.shape).astype(np.float32), (0, 0), 1.5)
    shade = 1.0 + table["texture"] * (t + 0.5 * speckle / max(float(speckle.std()), 1e-6))
    return np.clip(table["rgb"][None, None, :] * shade[..., None], 0, 1).astype(np.float32)
