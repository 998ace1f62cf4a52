"""Garments whose key part cannot be seen: folded under a flap, or out of the camera's view.

The detector's right answer on such a frame is no detection (the truth of
recognition is ``none``), though the garment keeps its class:

* ``"fold"`` (:func:`hide_by_fold`): the far part of the garment (a shirt's
  hem, the pants' legs) is folded up over the neck or the waist along a line
  across the garment, so the key part lies under two layers of cloth;
* ``"view"`` (:func:`hidden_view_scene`): the camera sees the garment but
  not the key part (the neck or waist lies beyond the image border).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..types import CameraIntrinsics
from .garments import GarmentRaster
from .relief import reflect_fold
from .render import Scene, draw_camera

__all__ = ["HIDDEN_KINDS", "MIN_COVERED", "hide_by_fold", "hidden_view_scene"]

#: How a key part is hidden.
HIDDEN_KINDS = ("fold", "view")
#: Least fraction of the key part under the flap for a fold to hide it.
MIN_COVERED = 0.7
#: Most of the key part's area left inside the image for a view to hide it.
MAX_IN_VIEW = 0.05


def _landing(g: GarmentRaster, n, c):
    """(rows, cols) bool: where the cloth beyond ``n . p = c`` lands once reflected."""
    cv = g.canvas
    X, Y = cv.grid()
    dist = X * n[0] + Y * n[1] - c
    side = dist > 0
    sx = ((X - 2 * dist * n[0] - cv.x0) / cv.res).astype(np.float32)
    sy = ((Y - 2 * dist * n[1] - cv.y0) / cv.res).astype(np.float32)
    moved = (g.cloth & side).astype(np.uint8)
    return cv2.remap(moved, sx, sy, cv2.INTER_NEAREST, borderValue=0).astype(bool) & ~side


def hide_by_fold(g: GarmentRaster, rng: np.random.Generator, covered: np.ndarray, tries: int = 30):
    """Fold the garment's far part up over its key part (in place).

    The fold line runs across the garment (its normal within 15 degrees of
    the garment frame's +y, from the key part toward the hem) between the
    key part and the point where the reflected hem just reaches beyond it.

    Parameters
    ----------
    g : GarmentRaster
        A shirt, t-shirt or pants (:func:`~clothgrasp_ros.synth.garments.make_garment`).
    rng : numpy.random.Generator
    covered : (rows, cols) bool
        Updated in place: True where the cloth lies under the flap.
    tries : int
        Fold lines tried.

    Returns
    -------
    dict or None
        The fold (:func:`~clothgrasp_ros.synth.relief.reflect_fold`) with
        ``covered_fraction``, the share of the key part under the flap (at
        least :data:`MIN_COVERED`); None, and ``g`` unchanged, when no line covered it.
    """
    if not g.keypart.any():
        return None
    X, Y = g.canvas.grid()
    kp = g.keypart
    for _ in range(tries):
        ang = np.radians(90.0 + rng.normal(0.0, 7.0))
        n = np.array([np.cos(ang), np.sin(ang)])
        pk = X[kp] * n[0] + Y[kp] * n[1]
        pc = X[g.cloth] * n[0] + Y[g.cloth] * n[1]
        lo = pk.max() + 0.015  # the key part stays on this side
        hi = 0.5 * (pc.max() + pk.min()) - 0.005  # the hem reaches beyond the key part
        if hi <= lo:
            continue
        c = rng.uniform(lo, hi)
        cover = (_landing(g, n, c) & kp).sum() / kp.sum()
        if cover < MIN_COVERED:
            continue
        info = reflect_fold(g, n, c, covered, bridge=0.02)
        if info is None:
            continue
        info["covered_fraction"] = float(cover)
        return info
    return None


def hidden_view_scene(
    rng: np.random.Generator,
    g: GarmentRaster,
    camera: CameraIntrinsics,
    height_range=(0.7, 1.2),
    max_tilt_deg: float = 15.0,
    tries: int = 80,
):
    """A camera and garment pose that show the garment but not its key part.

    Parameters
    ----------
    rng : numpy.random.Generator
    g : GarmentRaster
        A garment with a key part.
    camera : CameraIntrinsics
    height_range : (float, float)
        Camera height above the table, metres.
    max_tilt_deg : float
        Largest angle between the optical axis and the table normal.
    tries : int
        Poses drawn.

    Returns
    -------
    Scene or None
        The first pose with at most :data:`MAX_IN_VIEW` of the key part and at
        least 35 % of the cloth inside the image; None when none of ``tries`` had it.
    """
    hc, tilt, R_tc, c_t, hit = draw_camera(rng, height_range, max_tilt_deg)
    cv = g.canvas
    rows, cols = np.nonzero(g.cloth)
    cloth_xy = cv.to_metres(np.stack([cols, rows], 1)[:: max(1, rows.size // 600)])
    g_xy = cloth_xy.mean(0)
    kr, kc = np.nonzero(g.keypart)
    key_xy = cv.to_metres(np.stack([kc, kr], 1)[:: max(1, kr.size // 200)])
    # The view's footprint on the table, roughly: half its width and height (metres).
    half = 0.5 * hc * np.array([camera.width / camera.fx, camera.height / camera.fy])
    k_vec = key_xy.mean(0) - g_xy
    k_len = max(float(np.linalg.norm(k_vec)), 1e-6)
    k_rad = float(np.linalg.norm(key_xy - key_xy.mean(0), axis=1).max())
    w, h = camera.width, camera.height
    for _ in range(tries):
        theta = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(theta), np.sin(theta)
        k_dir = np.array([c * k_vec[0] - s * k_vec[1], s * k_vec[0] + c * k_vec[1]]) / k_len
        # The key part's centre just beyond the footprint's border in its direction.
        edge = min(half[0] / max(abs(k_dir[0]), 1e-6), half[1] / max(abs(k_dir[1]), 1e-6))
        key_t = hit[:2] + k_dir * (edge + k_rad * rng.uniform(1.0, 1.6))
        t_xy = key_t - k_dir * k_len + rng.normal(0, 0.02, 2)
        scene = Scene(camera, R_tc, c_t, theta, t_xy, g_xy, float(np.degrees(tilt)))

        def inside(pts):
            uv = camera.project(scene.garment_to_camera(pts))
            return (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)

        if inside(key_xy).mean() <= MAX_IN_VIEW and inside(cloth_xy).mean() >= 0.35:
            return scene
    return None
