"""The table's colour and how far each pixel's colour is from it.

A single layer of cloth lies 2-5 mm above the table, about the depth noise
of a Kinect-class sensor at 1 m (2.5 mm on the real frames), and a dark
garment often has no depth at all.  Height above the plane alone therefore
loses thin and dark garments (the paper's Sec. 3 segmentation assumes a
garment that stands clear of the table).  Colour does not: the table is one
surface of one colour under smooth shading, and a garment differs from it in
chroma, or, for a grey or black garment on a light table, in lightness.

* :func:`table_colour_model`: the table's colour in CIE L*a*b* as a smooth
  (quadratic in u, v) field over the image, fitted to the pixels that lie on
  the table plane and have the colour of the table's visible border ring,
  refined twice on the pixels the field itself explains, never further than
  the tolerance from the border's colour.
* :func:`colour_evidence`: per pixel, how strongly its colour says "not
  table", in units of the thresholds: ``max(chroma / chroma_scale,
  -dL / dark_scale, dL / light_scale)``; >= 1 is garment colour.

L* is in [0, 100], a* and b* in about [-128, 127] (OpenCV's 8-bit Lab
rescaled).  Pixels are (row, col) in (H, W) arrays.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["rgb_to_lab", "table_colour_model", "colour_evidence"]

#: Thresholds of :func:`colour_evidence` (L*a*b* units); table pixels of the
#: 29 real frames: chroma 99th percentile 4.3-8.5, dL 1st percentile -3 to -10; lighter
#: than the table counts only where the table is darker than L* = 100 - LIGHT_SCALE (an
#: over-exposed table saturates at L* = 100, and nothing can be lighter than it by more).
CHROMA_SCALE = 12.0
DARK_SCALE = 18.0
LIGHT_SCALE = 15.0


def rgb_to_lab(rgb) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H, W, 3) float32 L*a*b* (L* 0-100, a*, b* centred on 0)."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be an (H, W, 3) array, got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise TypeError(f"rgb must be uint8, got {rgb.dtype}")
    # OpenCV's 8-bit Lab (L* x 255 / 100, a* and b* + 128), rescaled by a 256-entry table: one
    # pass instead of a cast and two strided updates (3x faster, the same float32 values).
    return cv2.LUT(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2LAB), _LAB_TABLE)


def _lab_table() -> np.ndarray:
    v = np.arange(256, dtype=np.float32)
    table = np.empty((256, 1, 3), np.float32)
    table[:, 0, 0] = v * np.float32(100.0 / 255.0)
    table[:, 0, 1] = v - np.float32(128.0)
    table[:, 0, 2] = v - np.float32(128.0)
    return table


_LAB_TABLE = _lab_table()


def _design(rows, cols, shape):
    """(N, 6) quadratic monomials of normalised pixel coordinates."""
    h, w = shape
    x = (cols - 0.5 * w) / w
    y = (rows - 0.5 * h) / h
    return np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)


def _least_squares(a, b):
    """(6, 3) ``argmin |a x - b|`` of (N, 6) ``a``, (N, 3) ``b``, by the normal equations.

    ``np.linalg.lstsq`` (an SVD) took 1.7 ms on 4000 x 6 here against 0.2 ms
    (measured, 2 cores); the monomials of :func:`_design` are of coordinates
    in [-0.5, 0.5], well conditioned (within 1e-14 of lstsq's coefficients).
    An ill-conditioned system (the pixels along one line: the quadratic is not
    determined) falls back to lstsq's least-norm answer.
    """
    m = a.T @ a
    if np.linalg.cond(m) < 1e10:
        return np.linalg.solve(m, a.T @ b)
    return np.linalg.lstsq(a, b, rcond=None)[0]


def _reference(colours, heights, tolerance):
    """The table's colour among candidate pixels: of two colour clusters (2-means), the lower one.

    A textile lying flat can pass for table by height and cover much of the
    border ring; it still lies higher than the table on average (by 1 mm or
    more: else the larger cluster is the table).
    """
    if heights is None or len(colours) < 40:
        return np.median(colours, axis=0)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.1)
    cv2.setRNGSeed(0)
    _, lab_idx, centres = cv2.kmeans(
        np.ascontiguousarray(colours, np.float32), 2, None, crit, 3, cv2.KMEANS_PP_CENTERS
    )
    lab_idx = lab_idx.ravel()
    if np.linalg.norm(centres[0] - centres[1]) < tolerance or min(
        np.bincount(lab_idx, minlength=2)
    ) < 0.1 * len(colours):
        return np.median(colours, axis=0)
    mean_h = [float(np.mean(heights[lab_idx == k])) for k in (0, 1)]
    if abs(mean_h[0] - mean_h[1]) < 0.001:
        # both at table height (a stain, a shading band): the table is the larger cluster
        low = int(np.argmax(np.bincount(lab_idx, minlength=2)))
    else:
        low = int(np.argmin(mean_h))
    return np.median(colours[lab_idx == low], axis=0)


def table_colour_model(lab, table, ring=0.08, tolerance=12.0, step=4, height=None):
    """The table's L*a*b* colour at every pixel, as a quadratic field in (u, v).

    Parameters
    ----------
    lab : (H, W, 3) float32 ndarray
        :func:`rgb_to_lab` of the frame.
    table : (H, W) bool ndarray
        Pixels that may be table: on the table plane (low height), valid depth.
    ring : float
        Width of the image's border band, as a fraction of the smaller side,
        whose table pixels give the first estimate of the table's colour (the
        garment lies in the middle; most of the border shows the table).
    tolerance : float
        L*a*b* distance to the current estimate within which a pixel counts
        as table for the next fit; the field never departs further than this
        from the border's colour.
    step : int
        The fits use every ``step``-th pixel in each direction, and the field
        is evaluated on that grid and resized (it is smooth): 16x fewer
        pixels at 4.
    height : (H, W) float ndarray or None
        Height above the table plane (m).  Given, the border's colour is that
        of the lower of two colour clusters (a flat textile covering much of
        the border is higher than the table on average); None: the median.

    Returns
    -------
    (H, W, 3) float32 ndarray or None
        The table's colour; None when fewer than 50 table pixels exist.
    """
    lab = np.asarray(lab, np.float32)
    table = np.asarray(table, bool)
    if lab.ndim != 3 or lab.shape[2] != 3 or table.shape != lab.shape[:2]:
        raise ValueError(
            f"lab must be (H, W, 3) and table (H, W), got {lab.shape} and {table.shape}"
        )
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 1:
        raise ValueError(f"step must be a positive integer, got {step!r}")
    h, w = table.shape
    sl = lab[::step, ::step]
    st = table[::step, ::step]
    gh, gw = st.shape
    rr, cc = np.mgrid[0:h:step, 0:w:step].astype(np.float64)
    a_all = _design(rr, cc, (h, w)).reshape(-1, 6)
    b = max(1, int(round(ring * min(h, w) / step)))
    band = np.zeros((gh, gw), bool)
    band[:b] = band[-b:] = True
    band[:, :b] = band[:, -b:] = True
    seedpix = st & band
    if np.count_nonzero(seedpix) < 50:
        seedpix = st
    if np.count_nonzero(seedpix) < 50:
        return None
    hsub = None if height is None else np.asarray(height, np.float32)[::step, ::step][seedpix]
    ref = np.asarray(_reference(sl[seedpix], hsub, tolerance), np.float32)
    # The field may follow the shading, but a large flat textile at table height (a blanket)
    # must not become the table: only pixels near the border's colour are fitted, and the
    # field is clamped to it +- tolerance (a quadratic fitted on the border ring alone can
    # extrapolate far into the textile's colour).
    to_ref = np.linalg.norm(sl - ref, axis=2)
    near_ref = to_ref < 1.5 * tolerance
    cur = to_ref < tolerance
    flat = sl.reshape(-1, 3).astype(np.float64)
    model = None
    for _ in range(3):
        pix = (st & cur & near_ref).ravel()
        if np.count_nonzero(pix) < 50:
            break
        coef = _least_squares(a_all[pix], flat[pix])
        model = (a_all @ coef).astype(np.float32).reshape(gh, gw, 3)
        dev = model - ref
        norm = np.linalg.norm(dev, axis=2, keepdims=True)
        model = ref + dev * np.minimum(1.0, tolerance / np.maximum(norm, 1e-6))
        cur = np.linalg.norm(sl - model, axis=2) < 0.5 * tolerance
    if model is None:
        return None
    if step == 1:
        return model
    return cv2.resize(model, (w, h), interpolation=cv2.INTER_LINEAR)


def colour_evidence(
    lab,
    model,
    chroma_scale=CHROMA_SCALE,
    dark_scale=DARK_SCALE,
    light_scale=LIGHT_SCALE,
):
    """How strongly each pixel's colour differs from the table's, >= 1 meaning garment.

    Parameters
    ----------
    lab : (H, W, 3) float32 ndarray
        The frame in L*a*b*.
    model : (H, W, 3) float32 ndarray
        The table's colour (:func:`table_colour_model`).
    chroma_scale, dark_scale, light_scale : float
        L*a*b* differences that count as 1: chroma (a*, b* distance),
        darker than the table (a soft shadow is darker by less), lighter.

    Returns
    -------
    (H, W) float32 ndarray
        ``max(chroma / chroma_scale, -dL / dark_scale, dL / light_scale)``,
        the last only where the table's L* is below ``100 - light_scale``.
    """
    for name, v in (
        ("chroma_scale", chroma_scale),
        ("dark_scale", dark_scale),
        ("light_scale", light_scale),
    ):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number, got {v!r}")
    d = np.asarray(lab, np.float32) - np.asarray(model, np.float32)
    chroma = np.sqrt(d[..., 1] ** 2 + d[..., 2] ** 2) / np.float32(chroma_scale)
    dl = d[..., 0]
    headroom = np.asarray(model, np.float32)[..., 0] < np.float32(100.0 - light_scale)
    light = np.where(headroom, dl / np.float32(light_scale), np.float32(0))
    return np.maximum(chroma, np.maximum(-dl / np.float32(dark_scale), light))
