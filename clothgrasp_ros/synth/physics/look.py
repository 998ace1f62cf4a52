"""Colour and sensor output of a ray-cast scene, with the procedural engine's models.

The colours are those of :mod:`clothgrasp_ros.synth.appearance` (garment and
textile palettes, stripes and checks, table colours), drawn on the pattern
(each pixel's rest coordinates, so a stripe follows the cloth's folds);
shading is Lambertian from the smoothed mesh's normals with a cast shadow
(one more ray per pixel toward the light). The depth goes through the
sensor model of :mod:`clothgrasp_ros.synth.sensor` exactly as in
:func:`clothgrasp_ros.synth.generator.make_sample`: correlated noise,
disparity quantisation, the projector's shadow, dropouts at depth jumps and
on dark cloth, the invalid left columns.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..appearance import PALETTE, TEXTILE_PALETTE, TEXTURES
from ..sensor import (
    SensorModel,
    apply_depth_noise,
    depth_dropout,
    projector_shadow,
    quantise_depth,
    shade_rgb,
)
from .mesh import LAYER_CODES, pixel_key
from .raycast import CLOTH, Hits, occluded
from .tables import draw_table, table_colour

__all__ = ["cloth_colours", "render_rgb", "sensor_depth", "vertex_normals"]


def vertex_normals(verts, tris) -> np.ndarray:
    """(N, 3) float64 unit area-weighted vertex normals."""
    v = np.asarray(verts, np.float64)
    fn = np.cross(v[tris[:, 1]] - v[tris[:, 0]], v[tris[:, 2]] - v[tris[:, 0]])
    n = np.zeros_like(v)
    for i in range(3):
        np.add.at(n, tris[:, i], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def cloth_colours(kind: str, rng: np.random.Generator, textile: bool):
    """Draw a cloth's colours: ``{"base", "second", "texture", "period"}`` (float32 RGB in [0, 1])."""
    pal = TEXTILE_PALETTE if textile else PALETTE[kind]
    base = np.array(pal[rng.integers(len(pal))], np.float32)
    base = np.clip(base * rng.uniform(0.9, 1.08) + rng.normal(0, 0.02, 3), 0.02, 1.0)
    if textile:
        texture = ("terry", "plain", "checks")[rng.integers(3)]
        second = np.clip(1.0 - base * 0.5, 0, 1)
        period = rng.uniform(0.02, 0.05)
    else:
        p = [0.5, 0.3, 0.2] if kind != "pants" else [0.85, 0.1, 0.05]
        texture = TEXTURES[rng.choice(3, p=p)]
        second = np.clip(base * rng.uniform(0.45, 0.75) + rng.uniform(0, 0.25, 3), 0, 1)
        if rng.random() < 0.5:
            second = np.clip(1.0 - base * 0.6, 0, 1)
        period = rng.uniform(0.012, 0.04)
    return {
        "base": base.astype(np.float32),
        "second": second.astype(np.float32),
        "texture": texture,
        "period": float(period),
        "button": float(rng.choice([0.92, 0.15])),
        "stripe_duty": float(rng.uniform(0.3, 0.6)),
    }


def _albedo(kind, colours, mesh, hits: Hits, outward, pattern):
    """(H, W, 3) float32 albedo of the cloth pixels (zero elsewhere)."""
    cloth = hits.geometry == CLOTH
    tri = np.where(cloth, hits.triangle, 0)
    t = mesh.tris[tri]
    rest = (mesh.rest_xy[t] * hits.bary[..., None]).sum(-2)  # (H, W, 2) pattern metres
    x, y = rest[..., 0], rest[..., 1]
    per = colours["period"]
    tex = colours["texture"]
    if tex == "stripes":
        w = np.mod(y, per) < per * colours["stripe_duty"]
    elif tex == "checks":
        w = (np.mod(x, per) < per / 2) ^ (np.mod(y, per) < per / 2)
    else:
        w = np.zeros(x.shape, bool)
    alb = np.where(w[..., None], colours["second"], colours["base"]).astype(np.float32)
    if tex == "checks" and kind in ("towel", "napkin", "blanket"):
        alb = np.where(w[..., None], 0.5 * colours["base"] + 0.5 * colours["second"], alb)
    layer = mesh.tri_layer[tri]
    key = pixel_key(mesh, hits.triangle, hits.bary) & (layer != LAYER_CODES["collar"])
    alb[key] *= 0.85 if kind == "tshirt" else 0.95  # ribbed neckline / waistband
    alb[layer == LAYER_CODES["collar"]] *= 0.95
    if pattern.placket is not None:
        hw, y0, y1 = pattern.placket
        front = layer == LAYER_CODES["front"]
        plk = front & (np.abs(x) < hw) & (y > y0) & (y < y1)
        alb[plk] *= 0.97
        ys = y0 + (y1 - y0) * np.array([0.2, 0.5, 0.8])
        btn = front & (np.min(np.hypot(x[..., None], y[..., None] - ys), -1) < 0.006)
        alb[btn] = colours["button"]
    # The inside of the garment (seen through the neck, in a fold turned over) gets less light.
    alb[~outward & (layer != LAYER_CODES["collar"])] *= 0.8
    return np.where(cloth[..., None], alb, 0.0).astype(np.float32)


def render_rgb(kind, colours, mesh, verts, hits: Hits, scene, rng, sensor: SensorModel, pattern):
    """The colour image of a ray-cast scene.

    Parameters
    ----------
    kind : str
        Garment or textile kind (its key part's shade).
    colours : dict
        From :func:`cloth_colours`.
    mesh : ClothMesh
        The rendered mesh; ``verts`` (N, 3) float64 its placed vertices, table frame, metres.
    hits : Hits
        From :func:`~.raycast.cast` on ``verts``.
    scene : Scene
    rng : numpy.random.Generator
    sensor : SensorModel
        Its colour noise.
    pattern : Pattern
        The placket and buttons of a shirt.

    Returns
    -------
    rgb : (H, W, 3) uint8
        Shaded, shadowed, noisy colour image.
    albedo : (H, W, 3) float32
        Linear albedo in [0, 1] (cloth and table), for the sensor's dark-cloth dropouts.
    """
    cam = scene.camera
    h, w = cam.height, cam.width
    cloth = (hits.geometry == CLOTH).reshape(h, w)
    tri = np.where(cloth, hits.triangle, 0)
    vn = vertex_normals(verts, mesh.tris)
    n = (vn[mesh.tris[tri]] * hits.bary[..., None]).sum(-2)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    n = np.where(cloth[..., None], n, np.array([0.0, 0.0, 1.0]))
    # Outward normals: front triangles face up at rest, so a face's own normal tells the side.
    v = verts[mesh.tris[tri]]
    fn = np.cross(v[..., 1, :] - v[..., 0, :], v[..., 2, :] - v[..., 0, :])
    ray = hits.points - scene.c_t
    outward = (fn * ray).sum(-1) < 0
    alb = _albedo(kind, colours, mesh, hits, outward, pattern)
    sigma = 0.09 if colours["texture"] == "terry" else 0.03
    weave = 1.0 + sigma * rng.standard_normal((h, w)).astype(np.float32)
    if colours["texture"] == "terry":
        weave = cv2.GaussianBlur(weave, (0, 0), 0.7)
    alb = np.clip(alb * weave[..., None], 0, 1)

    ang = rng.uniform(0, 2 * np.pi)
    elev = np.radians(rng.uniform(50, 75))
    light = np.array([np.cos(ang) * np.cos(elev), np.sin(ang) * np.cos(elev), np.sin(elev)])
    lam = np.abs(n @ light) / light[2]  # two-sided: the cloth's inside is lit too
    shade = 0.25 + 0.75 * np.clip(lam, 0, 1.3)
    origin = hits.points + 0.002 * n
    finite = np.isfinite(hits.depth)
    shadow = np.zeros((h, w), bool)
    shadow[finite] = occluded(verts, mesh.tris, origin[finite], light)
    shade = np.where(shadow, shade * 0.6, shade)

    tab = draw_table(rng, colours["base"])
    colours["table"] = tab["kind"]
    table = table_colour(tab, hits.points, rng)
    lin = np.where(cloth[..., None], alb, table).astype(np.float32)
    u, vv = np.meshgrid(np.arange(w), np.arange(h))
    cu, cv_ = rng.uniform(0.3, 0.7) * w, rng.uniform(0.3, 0.7) * h
    fall = 1.05 - 0.35 * (((u - cu) / w) ** 2 + ((vv - cv_) / h) ** 2)
    rgb = shade_rgb(
        lin * shade[..., None].astype(np.float32), fall.astype(np.float32), rng, sensor
    )
    return rgb, lin


def sensor_depth(depth, lin, cloth, rng, sensor: SensorModel, fx: float) -> np.ndarray:
    """Noisy, quantised depth with the sensor's invalid pixels (NaN).

    The steps of :func:`clothgrasp_ros.synth.generator.make_sample`, on a
    ray-cast depth image.

    Parameters
    ----------
    depth : (H, W) float32
        Clean camera z, metres (``inf`` where no ray hit: no depth there).
    lin : (H, W, 3) float32
        Linear albedo (:func:`render_rgb`).
    cloth : (H, W) bool
        Garment pixels.
    rng : numpy.random.Generator
    sensor : SensorModel
    fx : float
        Focal length, pixels (the projector's shadow).

    Returns
    -------
    (H, W) float32
        Metres, NaN without depth.
    """
    clean = np.where(np.isfinite(depth), depth, 10.0).astype(np.float32)
    out = quantise_depth(apply_depth_noise(clean, rng, sensor), sensor)
    invalid = projector_shadow(clean, fx, sensor.baseline, sensor.shadow_min_px)
    invalid |= ~np.isfinite(depth)
    invalid |= depth_dropout(clean, cloth & (lin.mean(-1) < 0.1), rng, sensor)
    out[invalid] = np.nan
    return out
