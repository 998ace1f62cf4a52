"""Colours of the synthetic scenes: fabric palettes and textures, shading, table colours.

Everything here works on a garment's metric grid
(:class:`~clothgrasp_ros.synth.garments.GarmentRaster`): albedo and shading
are (rows, cols[, 3]) float32 arrays in [0, 1] (shading may exceed 1 a little).
"""

from __future__ import annotations

import cv2
import numpy as np

from .garments import PART_CODES

__all__ = [
    "PALETTE",
    "TEXTILE_PALETTE",
    "TABLES",
    "TEXTURES",
    "garment_albedo",
    "textile_albedo",
    "shading",
]

PALETTE = {
    "shirt": [
        (0.62, 0.72, 0.88),
        (0.93, 0.93, 0.92),
        (0.80, 0.55, 0.58),
        (0.35, 0.45, 0.65),
        (0.80, 0.80, 0.62),
        (0.12, 0.13, 0.16),
        (0.55, 0.70, 0.55),
    ],
    "tshirt": [
        (0.10, 0.10, 0.11),
        (0.85, 0.20, 0.18),
        (0.20, 0.30, 0.60),
        (0.45, 0.45, 0.47),
        (0.95, 0.95, 0.93),
        (0.30, 0.55, 0.35),
        (0.45, 0.12, 0.15),
        (0.90, 0.75, 0.25),
    ],
    "pants": [
        (0.22, 0.30, 0.48),
        (0.12, 0.16, 0.28),
        (0.70, 0.62, 0.45),
        (0.25, 0.25, 0.27),
        (0.40, 0.35, 0.25),
        (0.55, 0.58, 0.62),
    ],
}
TABLES = [
    (0.86, 0.86, 0.84),
    (0.80, 0.80, 0.82),
    (0.78, 0.66, 0.50),
    (0.90, 0.88, 0.80),
    (0.62, 0.50, 0.38),
]
TEXTURES = ("solid", "stripes", "checks")


def garment_albedo(g, rng, cls):
    """Fabric colour with a simple texture, on the garment grid, (rows, cols, 3) float32 in [0, 1]."""
    base = np.array(PALETTE[cls][rng.integers(len(PALETTE[cls]))], np.float32)
    base = np.clip(base * rng.uniform(0.9, 1.08) + rng.normal(0, 0.02, 3), 0.02, 1.0).astype(
        np.float32
    )
    X, Y = g.canvas.grid()
    tex = TEXTURES[rng.choice(3, p=[0.5, 0.3, 0.2] if cls != "pants" else [0.85, 0.1, 0.05])]
    second = np.clip(base * rng.uniform(0.45, 0.75) + rng.uniform(0, 0.25, 3), 0, 1).astype(
        np.float32
    )
    if rng.random() < 0.5:
        second = np.clip(1.0 - base * 0.6, 0, 1).astype(np.float32)
    period = rng.uniform(0.012, 0.04)
    if tex == "stripes":
        w = np.mod(Y, period) < period * rng.uniform(0.3, 0.6)
    elif tex == "checks":
        w = (np.mod(X, period) < period / 2) ^ (np.mod(Y, period) < period / 2)
    else:
        w = np.zeros(X.shape, bool)
    alb = np.where(w[..., None], second, base)
    part = g.part
    alb[part == PART_CODES["band"]] *= 0.95 if cls != "tshirt" else 0.85
    alb[part == PART_CODES["trim"]] *= 0.97
    alb[part == PART_CODES["button"]] = rng.choice([0.92, 0.15]) * np.ones(3, np.float32)
    alb[part == PART_CODES["opening"]] *= 0.8  # the inside
    weave = 1.0 + 0.03 * rng.standard_normal(X.shape).astype(np.float32)
    return (np.clip(alb * weave[..., None], 0, 1)).astype(np.float32), tex, base


def shading(g, rng):
    """Lambertian shading of the height field (rows, cols) float32, light from above and a side."""
    res = g.canvas.res
    h = cv2.GaussianBlur(g.height, (0, 0), 1.0)
    gy, gx = np.gradient(h, res)
    ang = rng.uniform(0, 2 * np.pi)
    elev = np.radians(rng.uniform(50, 75))
    light = np.array([np.cos(ang) * np.cos(elev), np.sin(ang) * np.cos(elev), np.sin(elev)])
    n = np.stack([-gx, -gy, np.ones_like(gx)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    lam = np.clip(n @ light, 0, 1) / light[2]
    shade = 0.25 + 0.75 * lam
    shade[g.part == PART_CODES["opening"]] *= 0.7  # a cavity gets less light
    return np.clip(shade, 0.15, 1.3).astype(np.float32)


#: Towels, napkins (dishcloths) and blankets: the colours of common household textiles
#: (dark navy, grey-beige, yellow, light blue among them, as in ``shared/realdata``).
TEXTILE_PALETTE = [
    (0.10, 0.12, 0.28),  # dark navy
    (0.55, 0.52, 0.44),  # grey-beige
    (0.92, 0.80, 0.18),  # yellow
    (0.45, 0.68, 0.88),  # light blue
    (0.42, 0.45, 0.52),  # grey
    (0.93, 0.92, 0.88),  # white
    (0.75, 0.20, 0.22),  # red
    (0.35, 0.60, 0.40),  # green
    (0.85, 0.55, 0.65),  # pink
]


def textile_albedo(g, rng, texture: str):
    """Colour of a towel, napkin or blanket on its grid, with its hem in a second colour.

    Parameters
    ----------
    g : GarmentRaster
        The textile (:func:`~clothgrasp_ros.synth.textiles.make_textile`); its ``trim``
        cells are the hem band.
    rng : numpy.random.Generator
    texture : {'terry', 'plain', 'checks'}
        Terry: a fine random loop pattern; plain: the weave only; checks: a
        dishcloth's check pattern.

    Returns
    -------
    albedo : (rows, cols, 3) float32
        In [0, 1].
    base : (3,) float32
        The main colour.
    """
    base = np.array(TEXTILE_PALETTE[rng.integers(len(TEXTILE_PALETTE))], np.float32)
    base = np.clip(base * rng.uniform(0.9, 1.08) + rng.normal(0, 0.02, 3), 0.02, 1.0).astype(
        np.float32
    )
    shape = g.cloth.shape
    alb = np.broadcast_to(base, shape + (3,)).copy()
    if texture == "checks":
        X, Y = g.canvas.grid()
        period = rng.uniform(0.02, 0.05)
        w = (np.mod(X, period) < period / 2) ^ (np.mod(Y, period) < period / 2)
        second = np.clip(1.0 - base * 0.5, 0, 1).astype(np.float32)
        alb[w] = 0.5 * alb[w] + 0.5 * second
    # Hem: the same colour a little darker, or a contrasting piping (dishcloths).
    hem = g.part == PART_CODES["trim"]
    if rng.random() < 0.4:
        alb[hem] = np.clip(rng.uniform(0.1, 0.9, 3), 0, 1).astype(np.float32)
    else:
        alb[hem] *= rng.uniform(0.85, 0.97)
    sigma = 0.09 if texture == "terry" else 0.03
    weave = 1.0 + sigma * rng.standard_normal(shape).astype(np.float32)
    if texture == "terry":  # loops clump into blobs of a few millimetres
        weave = cv2.GaussianBlur(weave, (0, 0), 0.7)
        weave = 1.0 + (weave - 1.0) * (sigma / max(float(weave.std()), 1e-6))
    return np.clip(alb * weave[..., None], 0, 1).astype(np.float32), base
