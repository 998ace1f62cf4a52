"""The settled cloth under an overhead camera: placement, and ray casting with Open3D.

The table is the plane z = 0 of the simulation's world frame (the *table*
frame of :mod:`clothgrasp_ros.synth.render`); the camera is drawn by
:func:`~clothgrasp_ros.synth.render.draw_camera` (0.8-1.2 m up, tilted by up
to 15 degrees) and the cloth is turned and moved under it. One ray per
pixel is cast with :class:`open3d.t.geometry.RaycastingScene` (about 0.1 s
for 640 x 480): each hit gives the triangle and its barycentric
coordinates, from which the labels and the colours are read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...types import CameraIntrinsics
from ..render import Scene, draw_camera

__all__ = ["Hits", "place_cloth", "cast", "occluded", "project"]

#: Geometry ids in the ray-casting scene.
CLOTH, TABLE = 0, 1


@dataclass
class Hits:
    """What each pixel's ray meets.

    Attributes
    ----------
    depth : (H, W) float32
        Camera z of the hit, metres (inf where nothing is hit).
    geometry : (H, W) int64
        :data:`CLOTH`, :data:`TABLE` or -1.
    triangle : (H, W) int64
        Index of the cloth triangle hit (-1 elsewhere).
    bary : (H, W, 3) float32
        Barycentric weights of the hit in its triangle's three vertices.
    points : (H, W, 3) float32
        Hit points in the table frame, metres.
    """

    depth: np.ndarray
    geometry: np.ndarray
    triangle: np.ndarray
    bary: np.ndarray
    points: np.ndarray


def project(scene: Scene, p_table) -> tuple:
    """(N, 3) table-frame points -> camera-frame points (N, 3) and pixels (N, 2)."""
    pc = scene.table_to_camera(p_table)
    return pc, scene.camera.project(pc)


def _inside(uv, cam, margin):
    return (
        (uv[:, 0] >= margin)
        & (uv[:, 0] <= cam.width - 1 - margin)
        & (uv[:, 1] >= margin)
        & (uv[:, 1] <= cam.height - 1 - margin)
    )


def place_cloth(
    verts,
    rng: np.random.Generator,
    camera: CameraIntrinsics,
    height_range=(0.8, 1.2),
    max_tilt_deg: float = 15.0,
    keep=None,
    hide=None,
    tries: int = 40,
):
    """Turn and move the settled cloth on the table under a random overhead camera.

    Parameters
    ----------
    verts : (N, 3) float64
        Settled positions, table frame (z up, table at 0), metres.
    rng : numpy.random.Generator
    camera : CameraIntrinsics
    height_range : (float, float)
        Camera height above the table, metres.
    max_tilt_deg : float
        Largest angle between the optical axis and the table normal, degrees.
    keep : (K,) int, optional
        Vertices to keep 40 px inside the image (the key part, the grasp points).
    hide : (K,) int, optional
        Vertices to keep out of the image (a key part out of view): at most 5 %
        of them inside, at least 35 % of the cloth inside.
    tries : int

    Returns
    -------
    verts : (N, 3) float64
        The placed cloth.
    scene : Scene
        The camera (``theta``, ``t_xy``, ``g_xy`` zero: the cloth is placed by ``verts``).
    ok : bool
        Whether the ``keep`` / ``hide`` condition was met (else the best pose).
    """
    hc, tilt, R_tc, c_t, hit = draw_camera(rng, height_range, max_tilt_deg)
    scene = Scene(camera, R_tc, c_t, 0.0, np.zeros(2), np.zeros(2), float(np.degrees(tilt)))
    v = np.asarray(verts, np.float64)
    centre = v[:, :2].mean(0)
    sub = np.arange(0, len(v), max(1, len(v) // 800))
    best, best_score = None, -np.inf
    for k in range(tries):
        theta = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(theta), np.sin(theta)
        spread = 0.08 if k < tries // 2 else 0.03
        d = v[:, :2] - centre
        p = v.copy()
        p[:, 0] = c * d[:, 0] - s * d[:, 1]
        p[:, 1] = s * d[:, 0] + c * d[:, 1]
        shift = hit[:2] + rng.normal(0.0, spread, 2)
        if hide is not None and len(hide):
            # Move the cloth so that the hidden part lies just beyond the image border.
            kdir = p[hide, :2].mean(0)
            kdir = kdir / max(np.linalg.norm(kdir), 1e-9)
            half = 0.5 * hc * np.array([camera.width / camera.fx, camera.height / camera.fy])
            edge = min(half[0] / max(abs(kdir[0]), 1e-6), half[1] / max(abs(kdir[1]), 1e-6))
            shift = hit[:2] + kdir * (edge * rng.uniform(0.45, 0.9))
        p[:, :2] += shift
        _, uv = project(scene, p[sub])
        seen = float(_inside(uv, camera, 10).mean())
        if hide is not None and len(hide):
            _, kuv = project(scene, p[hide])
            inside = float(_inside(kuv, camera, 0).mean())
            ok = inside <= 0.05 and seen >= 0.35
            score = seen - 10.0 * inside
        else:
            ok = True
            if keep is not None and len(keep):
                _, kuv = project(scene, p[keep])
                ok = bool(_inside(kuv, camera, 40).all())
            score = seen + (1.0 if ok else 0.0)
            ok = ok and seen >= 0.9
        if ok:
            return p, scene, True
        if score > best_score:
            best, best_score = p, score
    return best, scene, False


def _rays(scene: Scene):
    cam = scene.camera
    u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height))
    r = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], -1)
    d = r @ scene.R_tc.T  # table-frame directions, camera z = 1 along each
    o = np.broadcast_to(scene.c_t, d.shape)
    return np.concatenate([o, d], -1).astype(np.float32)


def _scene(verts, tris, table: bool, centre):
    # open3d takes ~1 s to import: only the ray casting of a physics scene needs it
    import open3d as o3d

    rs = o3d.t.geometry.RaycastingScene()
    rs.add_triangles(
        o3d.core.Tensor(np.asarray(verts, np.float32)),
        o3d.core.Tensor(np.asarray(tris, np.uint32)),
    )
    if table:
        a = 4.0
        cx, cy = centre
        tv = np.array(
            [[cx - a, cy - a, 0], [cx + a, cy - a, 0], [cx + a, cy + a, 0], [cx - a, cy + a, 0]],
            np.float32,
        )
        rs.add_triangles(
            o3d.core.Tensor(tv), o3d.core.Tensor(np.array([[0, 1, 2], [0, 2, 3]], np.uint32))
        )
    return rs


def cast(verts, tris, scene: Scene, table: bool = True) -> Hits:
    """Cast one ray per pixel at the cloth (and the table).

    Parameters
    ----------
    verts : (N, 3) float64
        Cloth vertices, table frame, metres.
    tris : (T, 3) int
    scene : Scene
    table : bool
        Add the table (the plane z = 0, 8 m across).

    Returns
    -------
    Hits
    """
    # open3d takes ~1 s to import: only the ray casting of a physics scene needs it
    import open3d as o3d

    cam = scene.camera
    rs = _scene(verts, tris, table, scene.c_t[:2])
    rays = _rays(scene)
    ans = rs.cast_rays(o3d.core.Tensor(rays))
    t = ans["t_hit"].numpy()
    gid = ans["geometry_ids"].numpy().astype(np.int64)
    miss = ~np.isfinite(t)
    gid[miss] = -1
    prim = ans["primitive_ids"].numpy().astype(np.int64)
    prim[gid != CLOTH] = -1
    uv = ans["primitive_uvs"].numpy()
    bary = np.stack([1.0 - uv[..., 0] - uv[..., 1], uv[..., 0], uv[..., 1]], -1).astype(np.float32)
    pts = rays[..., :3] + rays[..., 3:] * np.where(miss, 0.0, t)[..., None]
    return Hits(
        depth=np.where(miss, np.inf, t).astype(np.float32).reshape(cam.height, cam.width),
        geometry=gid,
        triangle=prim,
        bary=bary,
        points=pts.astype(np.float32),
    )


def occluded(verts, tris, origins, direction) -> np.ndarray:
    """(M,) bool: whether a ray from each origin (M, 3) along ``direction`` (3,) meets the cloth."""
    # open3d takes ~1 s to import: only the ray casting of a physics scene needs it
    import open3d as o3d

    rs = _scene(verts, tris, False, (0.0, 0.0))
    o = np.asarray(origins, np.float32).reshape(-1, 3)
    rays = np.concatenate([o, np.broadcast_to(np.asarray(direction, np.float32), o.shape)], 1)
    t = rs.cast_rays(o3d.core.Tensor(np.ascontiguousarray(rays)))["t_hit"].numpy()
    return np.isfinite(t)
