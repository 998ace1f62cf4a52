"""Scene geometry and ray casting: a garment's height field on a table, seen by a pinhole camera.

Frames: the *table* frame has its z axis along the table normal toward the
camera and its origin on the table; the *garment* frame is the metric frame
of :mod:`~clothgrasp_ros.synth.garments`, placed on the table by a rotation
and a translation; the *camera* frame is the optical frame (x right, y down,
z forward), as in :class:`~clothgrasp_ros.types.OrganizedCloud`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..types import CameraIntrinsics
from .garments import GarmentRaster

__all__ = ["Scene", "RenderResult", "random_scene", "render"]


def _rot_axis(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


@dataclass
class Scene:
    """Camera pose over the table and the garment's placement on it.

    Attributes
    ----------
    camera : CameraIntrinsics
    R_tc : (3, 3) float64
        Rotation camera -> table.
    c_t : (3,) float64
        Camera centre in the table frame, metres (``c_t[2]`` is its height above the table).
    theta : float
        Garment rotation on the table, radians.
    t_xy : (2,) float64
        Table-frame position of the garment-frame point ``g_xy``.
    g_xy : (2,) float64
        The garment-frame point placed at ``t_xy`` (the cloth centroid).
    tilt_deg : float
        Angle between the optical axis and the table normal.
    """

    camera: CameraIntrinsics
    R_tc: np.ndarray
    c_t: np.ndarray
    theta: float
    t_xy: np.ndarray
    g_xy: np.ndarray
    tilt_deg: float

    def garment_to_table(self, gxy, h=0.0) -> np.ndarray:
        """(N, 2) garment-frame metres (+ height (N,) or scalar) -> (N, 3) table-frame points."""
        gxy = np.asarray(gxy, float).reshape(-1, 2)
        c, s = np.cos(self.theta), np.sin(self.theta)
        d = gxy - self.g_xy
        xy = np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], 1) + self.t_xy
        return np.concatenate([xy, np.broadcast_to(np.asarray(h, float), (len(xy),))[:, None]], 1)

    def table_to_camera(self, p_t) -> np.ndarray:
        """(N, 3) table-frame points -> (N, 3) camera-frame points."""
        return (np.asarray(p_t, float).reshape(-1, 3) - self.c_t) @ self.R_tc

    def garment_to_camera(self, gxy, h=0.0) -> np.ndarray:
        return self.table_to_camera(self.garment_to_table(gxy, h))

    def plane_camera(self) -> np.ndarray:
        """(4,) table plane ``a x + b y + c z + d = 0`` in the camera frame, normal toward the camera."""
        n = self.R_tc.T @ np.array([0.0, 0.0, 1.0])
        p0 = self.table_to_camera(np.zeros((1, 3)))[0]
        return np.array([*n, -n @ p0])


def draw_camera(rng: np.random.Generator, height_range, max_tilt_deg: float):
    """A camera over the table: its height, tilt, rotation and where its axis meets the table.

    Returns
    -------
    hc : float
        Camera height above the table, metres.
    tilt : float
        Angle between the optical axis and the table normal, radians.
    R_tc : (3, 3) ndarray
        Rotation camera -> table.
    c_t : (3,) ndarray
        Camera centre in the table frame.
    hit : (3,) ndarray
        Where the optical axis meets the table (table frame).
    """
    hc = rng.uniform(*height_range)
    tilt = np.radians(rng.uniform(0.0, max_tilt_deg))
    az = rng.uniform(0, 2 * np.pi)
    R_base = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # looking straight down
    R_tc = _rot_axis([np.cos(az), np.sin(az), 0.0], tilt) @ R_base
    c_t = np.array([0.0, 0.0, hc])
    axis = R_tc @ np.array([0.0, 0.0, 1.0])
    hit = c_t + axis * (-hc / axis[2])
    return hc, tilt, R_tc, c_t, hit


def random_scene(
    rng,
    g: GarmentRaster,
    camera: CameraIntrinsics,
    height_range=(0.7, 1.2),
    max_tilt_deg=15.0,
    tries: int = 30,
) -> Scene:
    """Draw a camera over the table and a garment pose that keeps the garment in view.

    The whole garment is kept inside the image (10 px margin) when one of
    ``tries`` random poses allows it; otherwise the pose that shows most of
    its outline while keeping the key part and the grasp points 40 px inside
    the image is taken (a shirt with spread sleeves seen from 0.7 m does not
    fit in the view).
    """
    hc, tilt, R_tc, c_t, hit = draw_camera(rng, height_range, max_tilt_deg)
    cv = g.canvas
    rows, cols = np.nonzero(g.cloth)
    g_xy = cv.to_metres(np.stack([cols, rows], 1)).mean(0)
    edge = cv2.findContours(g.cloth.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[
        0
    ]
    outline = cv.to_metres(np.concatenate([e.reshape(-1, 2) for e in edge]))
    kp_rows, kp_cols = np.nonzero(g.keypart)
    key = np.concatenate(
        [cv.to_metres(np.stack([kp_cols, kp_rows], 1)[:: max(1, kp_rows.size // 200)]), g.grasp_xy]
    )
    w, h = camera.width, camera.height
    fallback, best = None, -1.0
    for k in range(tries):
        theta = rng.uniform(-np.pi, np.pi)
        spread = 0.12 if k < tries // 2 else 0.05
        t_xy = hit[:2] + rng.normal(0.0, spread, 2)
        scene = Scene(camera, R_tc, c_t, theta, t_xy, g_xy, float(np.degrees(tilt)))

        def inside(pts, margin):
            uv = camera.project(scene.garment_to_camera(pts))
            return (
                (uv[:, 0] >= margin)
                & (uv[:, 0] <= w - 1 - margin)
                & (uv[:, 1] >= margin)
                & (uv[:, 1] <= h - 1 - margin)
            )

        seen = inside(outline, 10).mean()
        if seen == 1.0:
            return scene
        # The detector needs the key part and a ring around it in view.
        if seen > best and inside(key, 40).all():
            fallback, best = scene, seen
    if fallback is not None:
        return fallback
    # Last resort: centre the key part under the optical axis.
    kc = key.mean(0)
    return Scene(camera, R_tc, c_t, 0.0, hit[:2], kc, float(np.degrees(tilt)))


@dataclass
class RenderResult:
    """Noise-free rendering of a scene.

    Attributes
    ----------
    depth : (H, W) float32
        z in the camera frame, metres.
    garment : (H, W) bool
        The ray meets the cloth.
    gxy : (H, W, 2) float32
        Garment-frame position hit by each ray, metres.
    cell : (H, W, 2) float32
        The same as fractional grid (col, row).
    table_xy : (H, W, 2) float32
        Table-frame x, y of each hit.
    """

    depth: np.ndarray
    garment: np.ndarray
    gxy: np.ndarray
    cell: np.ndarray
    table_xy: np.ndarray


def render(scene: Scene, g: GarmentRaster, iterations: int = 6) -> RenderResult:
    """Cast one ray per pixel onto the table plane lifted by the garment's height field.

    Each ray is intersected with the plane ``z = h`` of the table frame and
    ``h`` is updated from the height field at the hit (fixed-point
    iteration, converging where the height field's slope is below the ray's
    cotangent, i.e. everywhere but the steep sides of a fold, which it
    smooths over a pixel or two).
    """
    cam = scene.camera
    u, v = np.meshgrid(
        np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64)
    )
    r = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], -1)
    d = r @ scene.R_tc.T  # table-frame direction per pixel, scaled so that camera z = 1
    cv = g.canvas
    c, s = np.cos(scene.theta), np.sin(scene.theta)
    # garment-frame g = R(-theta) (xy - t) + g_xy ; cell = (g - origin) / res
    h = np.zeros(u.shape, np.float32)
    cz = scene.c_t[2]
    for it in range(iterations):
        t = (h - cz) / d[..., 2]
        x = scene.c_t[0] + t * d[..., 0] - scene.t_xy[0]
        y = scene.c_t[1] + t * d[..., 1] - scene.t_xy[1]
        gx = c * x + s * y + scene.g_xy[0]
        gy = -s * x + c * y + scene.g_xy[1]
        mx = ((gx - cv.x0) / cv.res).astype(np.float32)
        my = ((gy - cv.y0) / cv.res).astype(np.float32)
        h_new = cv2.remap(
            g.height, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0
        )
        h = h_new if it < 3 else 0.5 * (h + h_new)
    t = (h - cz) / d[..., 2]
    xt = scene.c_t[0] + t * d[..., 0]
    yt = scene.c_t[1] + t * d[..., 1]
    cloth = cv2.remap(g.cloth.astype(np.uint8), mx, my, cv2.INTER_NEAREST, borderValue=0).astype(
        bool
    )
    garment = cloth & (h > 0.0005)
    return RenderResult(
        depth=t.astype(np.float32),
        garment=garment,
        gxy=np.stack([gx, gy], -1).astype(np.float32),
        cell=np.stack([mx, my], -1),
        table_xy=np.stack([xt, yt], -1).astype(np.float32),
    )
