"""Garment shapes: 2D outlines and base relief of a shirt, a t-shirt and pants.

Each garment is built in its own metric frame (metres; x to the garment's
left-right, y from the neck / waist toward the hem; the garment's front faces
the viewer) on a regular grid of ``res`` metres per cell. The result is a
:class:`GarmentRaster`: the cloth silhouette, the base height field above the
table (two layers of fabric lying flat, with the key part's real thickness),
a part map, the key-part region and the two ground-truth grasp points.

Dimensions are those of adult garments lying flat (a shirt about 0.7 m long,
pants about 1 m), drawn at random within the class.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

__all__ = ["GARMENT_CLASSES", "PART_CODES", "Canvas", "GarmentRaster", "make_garment"]

GARMENT_CLASSES = ("shirt", "tshirt", "pants")

#: Codes of :attr:`GarmentRaster.part`.
PART_CODES = {"none": 0, "body": 1, "limb": 2, "band": 3, "opening": 4, "trim": 5, "button": 6}

_SHIFT = 4  # fixed-point bits for cv2 drawing (sub-cell precision)


class Canvas:
    """A metric grid: garment-frame metres <-> (row, col) cells.

    Parameters
    ----------
    x0, y0 : float
        Garment-frame coordinates (metres) of the centre of cell (0, 0).
    res : float
        Cell size in metres.
    shape : tuple of int
        (rows, cols).
    """

    def __init__(self, x0: float, y0: float, res: float, shape):
        self.x0, self.y0, self.res = float(x0), float(y0), float(res)
        self.shape = (int(shape[0]), int(shape[1]))
        ys = self.y0 + self.res * np.arange(self.shape[0], dtype=np.float32)
        xs = self.x0 + self.res * np.arange(self.shape[1], dtype=np.float32)
        self._xs, self._ys = xs, ys

    def grid(self):
        """(rows, cols) float32 arrays of the cells' garment-frame x and y (metres)."""
        return np.meshgrid(self._xs, self._ys)

    def to_cell(self, xy) -> np.ndarray:
        """(N, 2) metres (x, y) -> (N, 2) float (col, row)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.stack([(xy[:, 0] - self.x0) / self.res, (xy[:, 1] - self.y0) / self.res], axis=1)

    def to_metres(self, cr) -> np.ndarray:
        """(N, 2) (col, row) -> (N, 2) metres (x, y)."""
        cr = np.asarray(cr, dtype=np.float64).reshape(-1, 2)
        return np.stack([self.x0 + cr[:, 0] * self.res, self.y0 + cr[:, 1] * self.res], axis=1)

    def _pts(self, xy):
        return np.round(self.to_cell(xy) * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)

    def polygon(self, xy) -> np.ndarray:
        """(rows, cols) bool: the filled polygon with vertices ``xy`` (N, 2) metres."""
        img = np.zeros(self.shape, np.uint8)
        cv2.fillPoly(img, [self._pts(xy)], 1, lineType=cv2.LINE_8, shift=_SHIFT)
        return img.astype(bool)

    def polyline(self, xy, width: float, value: float = 1.0, out=None) -> np.ndarray:
        """Draw an open polyline ``width`` metres wide into ``out`` (float32) and return it."""
        if out is None:
            out = np.zeros(self.shape, np.float32)
        thick = max(1, int(round(width / self.res)))
        cv2.polylines(
            out,
            [self._pts(xy)],
            False,
            float(value),
            thickness=thick,
            lineType=cv2.LINE_AA,
            shift=_SHIFT,
        )
        return out

    def ellipse_mask(self, cx, cy, ax, ay) -> np.ndarray:
        """(rows, cols) bool: inside the axis-aligned ellipse (metres)."""
        X, Y = self.grid()
        return ((X - cx) / ax) ** 2 + ((Y - cy) / ay) ** 2 <= 1.0

    def distance_inside(self, mask) -> np.ndarray:
        """Distance in metres from each cell of ``mask`` to the nearest cell outside it."""
        m = np.pad(mask.astype(np.uint8), 1)
        d = cv2.distanceTransform(m, cv2.DIST_L2, 5)[1:-1, 1:-1]
        return d * np.float32(self.res)


@dataclass
class GarmentRaster:
    """A garment lying flat, before wrinkles and fold-overs.

    Attributes
    ----------
    cls : str
        ``shirt``, ``tshirt`` or ``pants``.
    canvas : Canvas
    cloth : (rows, cols) bool
        The silhouette.
    height : (rows, cols) float32
        Height of the top surface above the table, metres (0 off the cloth).
    part : (rows, cols) uint8
        :data:`PART_CODES`.
    keypart : (rows, cols) bool
        Key-part region: the collar / neckline band with its opening, or the waistband with its
        opening.
    opening : (rows, cols) bool
        The neck / waist opening (the inside of the back layer is seen there).
    limb : (rows, cols) bool
        Sleeves or legs (what a fold-over prefers to move).
    grasp_xy : (2, 2) float64
        Ground-truth grasp points, garment-frame metres.
    params : dict
        The drawn dimensions (metres, degrees), JSON-ready.
    albedo : (rows, cols, 3) float32 or None
        Colour of the top surface in [0, 1], set by the scene builder.
    """

    cls: str
    canvas: Canvas
    cloth: np.ndarray
    height: np.ndarray
    part: np.ndarray
    keypart: np.ndarray
    opening: np.ndarray
    limb: np.ndarray
    grasp_xy: np.ndarray
    params: dict = field(default_factory=dict)
    albedo: np.ndarray = None


def _smooth_profile(dist, width):
    """0 at the edge of a band, 1 in its middle: a rounded (sine) cross-section."""
    t = np.clip(dist / max(width, 1e-6), 0.0, 1.0)
    return np.sin(np.pi * t * 0.5) ** 0.7


def _limb(root_a, root_b, direction_deg, length, end_width):
    """Quadrilateral of a sleeve or leg attached along the segment root_a - root_b.

    ``direction_deg`` is measured from +y (hanging down) toward the outside
    (negative x for a limb on the left, the caller mirrors for the right).
    """
    a, b = np.asarray(root_a, float), np.asarray(root_b, float)
    phi = np.radians(direction_deg)
    d = np.array([-np.sin(phi), np.cos(phi)])
    perp = np.array([-d[1], d[0]])
    if perp @ (a - b) < 0:
        perp = -perp
    end = (a + b) / 2 + d * length
    return np.array([a, end + perp * end_width / 2, end - perp * end_width / 2, b]), end, d


def _mirror(xy):
    xy = np.array(xy, dtype=float).reshape(-1, 2).copy()
    xy[:, 0] *= -1
    return xy


def _canvas_for(outlines, res, margin=0.06):
    pts = np.concatenate([np.asarray(o).reshape(-1, 2) for o in outlines])
    lo = pts.min(axis=0) - margin
    hi = pts.max(axis=0) + margin
    shape = (int(np.ceil((hi[1] - lo[1]) / res)) + 1, int(np.ceil((hi[0] - lo[0]) / res)) + 1)
    return Canvas(lo[0], lo[1], res, shape)


def _top_garment(rng, cls, res):
    """Shirt or t-shirt: body, two sleeves, collar / ribbed neckline, placket (shirt)."""
    shirt = cls == "shirt"
    hw = rng.uniform(0.25, 0.29) if shirt else rng.uniform(0.23, 0.27)
    length = rng.uniform(0.70, 0.80) if shirt else rng.uniform(0.64, 0.73)
    na = rng.uniform(0.052, 0.062) if shirt else rng.uniform(0.060, 0.070)  # opening half width
    nb = rng.uniform(0.042, 0.050) if shirt else rng.uniform(0.052, 0.062)  # opening half height
    band = rng.uniform(0.030, 0.036) if shirt else rng.uniform(0.014, 0.020)  # collar / rib width
    ncy = nb * (0.35 if shirt else 0.55)  # t-shirt neck sits lower and rounder
    # The shoulder seam leaves the neckline on its upper side and slopes down.
    neck_edge = np.array([-(na + band) * 0.8, ncy - (nb + band) * 0.6])
    s_pt = np.array([-hw * 0.93, neck_edge[1] + rng.uniform(0.035, 0.05)])
    a_pt = np.array([-hw, s_pt[1] + rng.uniform(0.17, 0.20)])
    hem = np.array([-hw * rng.uniform(0.93, 0.99), length])
    left = [np.array([-(na + band * 0.3), ncy - nb - band * 0.8]), neck_edge, s_pt, a_pt, hem]
    body_poly = np.concatenate(
        [np.array(left), [[0.0, length + (0.025 if shirt else 0.005)]], _mirror(left)[::-1]]
    )
    if shirt:
        sl_len, sl_end = rng.uniform(0.56, 0.64), rng.uniform(0.10, 0.12)
        angles = rng.uniform(10.0, 115.0, size=2)
    else:
        sl_len, sl_end = rng.uniform(0.17, 0.23), rng.uniform(0.14, 0.17)
        angles = rng.uniform(30.0, 105.0, size=2)
    sleeve_l, end_l, dir_l = _limb(s_pt, a_pt, angles[0], sl_len, sl_end)
    sleeve_r, end_r, dir_r = _limb(s_pt, a_pt, angles[1], sl_len, sl_end)
    sleeve_r, end_r, dir_r = _mirror(sleeve_r), _mirror(end_r)[0], dir_r * [-1, 1]
    cv = _canvas_for([body_poly, sleeve_l, sleeve_r], res)

    body = cv.polygon(body_poly)
    outer = cv.ellipse_mask(0.0, ncy, na + band, nb + band)
    opening = cv.ellipse_mask(0.0, ncy, na, nb)
    ring = outer & ~opening
    if shirt:  # the two collar points spread down over the front, meeting at the top button
        for sgn in (-1.0, 1.0):
            tri = np.array(
                [
                    [sgn * 0.003, ncy + nb - 0.006],
                    [sgn * na * 0.95, ncy + nb * 0.15],
                    [sgn * rng.uniform(0.035, 0.05), ncy + nb + rng.uniform(0.035, 0.045)],
                    [sgn * 0.004, ncy + nb + 0.012],
                ]
            )
            ring |= cv.polygon(tri)
        ring &= ~opening  # keep the opening open
    body |= outer
    sleeves = cv.polygon(sleeve_l) | cv.polygon(sleeve_r)
    cloth = body | sleeves

    # Heights: two fabric layers with some loft; the edges roll off to the table.
    layer = rng.uniform(0.0012, 0.0018)
    loft = rng.uniform(0.002, 0.005)  # air between the layers
    body_h = (2 * layer + loft) * _smooth_profile(cv.distance_inside(body), 0.012)
    sleeve_h = (2 * layer + loft * 0.7) * _smooth_profile(cv.distance_inside(sleeves), 0.01)
    height = body_h + sleeve_h  # a sleeve lying across the body stacks on it
    part = np.where(body, PART_CODES["body"], 0).astype(np.uint8)
    part[sleeves] = PART_CODES["limb"]

    # Cuffs (shirt) or hems (t-shirt) at the sleeve ends: a slightly thicker band.
    X, Y = cv.grid()
    for end, d in ((end_l, dir_l), (end_r, dir_r)):
        along = (X - end[0]) * d[0] + (Y - end[1]) * d[1]
        cuff = sleeves & (along > -(0.06 if shirt else 0.025)) & (along <= 0.005)
        height[cuff] += 0.0012 if shirt else 0.0006
        part[cuff] = PART_CODES["trim"]

    # The opening: only the back layer, seen from inside, lower than the band.
    height[opening] = layer + loft * 0.3
    part[opening] = PART_CODES["opening"]
    ring_d = cv.distance_inside(ring)
    if shirt:  # folded collar: 3-4 layers plus interlining and a rounded fold
        band_h = rng.uniform(0.005, 0.009)
        height[ring] = (2 * layer + loft) + band_h * _smooth_profile(ring_d, 0.008)[ring]
    else:  # ribbed neckline, thinner, with ribs across the band
        band_h = rng.uniform(0.003, 0.005)
        ang = np.arctan2(Y - ncy, X / (na / nb))
        ribs = 0.0004 * np.cos(ang * 2.0 * np.pi * (na + nb) / 0.007)
        height[ring] = (2 * layer + loft) + (band_h * _smooth_profile(ring_d, 0.004) + ribs)[ring]
    part[ring] = PART_CODES["band"]

    if shirt:  # button placket: a raised strip from the collar to the hem, buttons on it
        pw = rng.uniform(0.014, 0.018)
        plk = body & ~outer & (np.abs(X) < pw) & (Y > ncy + nb)
        height[plk] += 0.0012
        part[plk] = PART_CODES["trim"]
        for by in np.arange(ncy + nb + 0.07, length - 0.04, rng.uniform(0.075, 0.09)):
            btn = cv.ellipse_mask(0.0, by, 0.006, 0.006) & plk
            height[btn] += 0.0015
            part[btn] = PART_CODES["button"]
    keypart = outer | ring
    # Grasp points: where the neckline meets the shoulders, just outside the band.
    step = (s_pt - neck_edge) / np.linalg.norm(s_pt - neck_edge)
    inward = np.array([step[1], -step[0]]) if step[1] < 0 else np.array([-step[1], step[0]])
    if inward[1] < 0:
        inward = -inward
    g = neck_edge + 0.012 * step + 0.016 * inward
    grasp = np.array([g, [-g[0], g[1]]])
    params = {
        "half_width": hw,
        "length": length,
        "neck_half_width": na,
        "neck_half_height": nb,
        "band_width": band,
        "band_height": band_h,
        "sleeve_length": sl_len,
        "sleeve_angles_deg": [float(a) for a in angles],
    }
    return GarmentRaster(
        cls,
        cv,
        cloth,
        height.astype(np.float32),
        part,
        keypart,
        opening,
        sleeves & ~body,
        grasp,
        params,
    )


def _pants(rng, res):
    """Pants: waistband with its opening, fly and pockets, two legs."""
    hw = rng.uniform(0.19, 0.23)
    length = rng.uniform(0.95, 1.05)
    hip = hw * rng.uniform(1.05, 1.12)
    crotch = rng.uniform(0.27, 0.32)
    wb = rng.uniform(0.035, 0.045)
    back_strip = rng.uniform(0.008, 0.012)
    gap = rng.uniform(0.012, 0.025)
    hem_w = rng.uniform(0.17, 0.21)
    angles = rng.uniform(-6.0, 22.0, size=2)
    top = np.array([[-hw, 0.0], [hw, 0.0], [hip, 0.2], [0.0, crotch], [-hip, 0.2]])
    leg_len = length - 0.2
    leg_l, _, _ = _limb([-hip, 0.2], [0.0, crotch], angles[0], leg_len, hem_w)
    leg_r, _, _ = _limb([-hip, 0.2], [0.0, crotch], angles[1], leg_len, hem_w)
    leg_r = _mirror(leg_r)
    # Widen the leg roots so the seat has no notch between hip and crotch.
    cv = _canvas_for([top, leg_l, leg_r], res)
    seat = cv.polygon(
        np.array(
            [
                [-hw, 0.0],
                [hw, 0.0],
                [hip, 0.2],
                [hip * 0.55, crotch + 0.02],
                [0.0, crotch],
                [-hip * 0.55, crotch + 0.02],
                [-hip, 0.2],
            ]
        )
    )
    legs = cv.polygon(leg_l) | cv.polygon(leg_r)
    cloth = seat | legs
    X, Y = cv.grid()
    layer = rng.uniform(0.0015, 0.0022)  # denim / chino: thicker cloth
    loft = rng.uniform(0.002, 0.004)
    height = (2 * layer + loft) * _smooth_profile(cv.distance_inside(cloth), 0.012)
    part = np.where(cloth, PART_CODES["body"], 0).astype(np.uint8)
    part[legs & ~seat] = PART_CODES["limb"]

    # Waistband: back strip (inside of the back band) | opening lens | front band.
    xr = np.clip(np.abs(X) / (hw * 0.86), 0.0, 1.0)
    g = gap * (1.0 - xr**2)
    top_band = cloth & (Y <= back_strip + g + wb)
    back = top_band & (Y < back_strip)
    opening = top_band & (Y >= back_strip) & (Y < back_strip + g) & (g > 0.002)
    front = top_band & ~back & ~opening
    wb_h = rng.uniform(0.007, 0.011)
    base = 2 * layer + loft
    front_d = cv.distance_inside(front)
    height[front] = base + wb_h * _smooth_profile(front_d, 0.008)[front]
    height[back] = base + wb_h * 0.6 * _smooth_profile(cv.distance_inside(back), 0.004)[back]
    height[opening] = layer + loft * 0.2
    part[front | back] = PART_CODES["band"]
    part[opening] = PART_CODES["opening"]
    # Belt loops and the button on the front band.
    for lx in (-0.75, -0.35, 0.35, 0.75):
        loop = front & (np.abs(X - lx * hw) < 0.007)
        height[loop] += 0.0018
        part[loop] = PART_CODES["trim"]
    btn = cv.ellipse_mask(0.012, back_strip + wb * 0.5, 0.007, 0.007) & front
    height[btn] += 0.002
    part[btn] = PART_CODES["button"]
    # Fly and pocket seams: low ridges.
    seams = np.zeros(cv.shape, np.float32)
    y_fb = back_strip + wb + 0.003
    cv.polyline(np.array([[0.03, y_fb], [0.03, 0.17], [0.0, 0.2]]), 0.004, 1.0, seams)
    for sgn in (-1, 1):
        cv.polyline(
            np.array([[sgn * hw * 0.55, y_fb], [sgn * hw * 0.8, 0.09], [sgn * hip * 0.98, 0.13]]),
            0.004,
            1.0,
            seams,
        )
    seams = cv2.GaussianBlur(seams, (0, 0), 1.0)
    height += np.where(cloth & ~top_band, 0.0012 * seams, 0.0).astype(np.float32)
    keypart = back | opening | front
    inset = 0.015
    grasp = np.array([[-(hw - inset), back_strip + wb * 0.5], [hw - inset, back_strip + wb * 0.5]])
    params = {
        "half_width": hw,
        "length": length,
        "hip_half_width": hip,
        "crotch": crotch,
        "band_width": wb,
        "band_height": wb_h,
        "opening_gap": gap,
        "leg_angles_deg": [float(a) for a in angles],
    }
    return GarmentRaster(
        "pants",
        cv,
        cloth,
        height.astype(np.float32),
        part,
        keypart,
        opening,
        legs & ~seat,
        grasp,
        params,
    )


def make_garment(cls: str, rng: np.random.Generator, res: float = 0.002) -> GarmentRaster:
    """Draw a garment of class ``cls`` lying flat.

    Parameters
    ----------
    cls : {'shirt', 'tshirt', 'pants'}
    rng : numpy.random.Generator
    res : float
        Grid cell size in metres (default 2 mm).

    Returns
    -------
    GarmentRaster
    """
    if cls not in GARMENT_CLASSES:
        raise ValueError(f"cls must be one of {GARMENT_CLASSES}, got {cls!r}")
    if not (0.0005 <= res <= 0.01):
        raise ValueError(f"res must be between 0.5 mm and 10 mm, got {res!r}")
    if cls == "pants":
        return _pants(rng, res)
    return _top_garment(rng, cls, res)
