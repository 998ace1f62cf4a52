"""One labelled synthetic sample, and a whole dataset folder (``clothgrasp synth``).

A sample is drawn from a per-sample seed: the garment's shape
(:mod:`.garments`), its colours, crumpling, wrinkles and fold-overs
(:mod:`.relief`), a camera and table pose (:mod:`.render`), then the sensor
model (:mod:`.sensor`). The per-sample seed comes from ``(seed, index)`` by
:class:`numpy.random.SeedSequence`, so the output does not depend on the
number of worker processes.
"""

from __future__ import annotations

import gc
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from ..perception.labels import LABEL_OF_GARMENT
from ..types import CameraIntrinsics, OrganizedCloud
from .garments import GARMENT_CLASSES, PART_CODES, make_garment
from .relief import add_crumpling, add_wrinkles, fold_count, fold_over
from .render import random_scene, render
from .sensor import SensorModel, apply_depth_noise, projector_shadow, quantise_depth, shade_rgb

__all__ = [
    "FORMAT",
    "SynthConfig",
    "sample_seed",
    "make_sample",
    "sample_name",
    "generate_dataset",
]

FORMAT = "clothgrasp-sample/1"

_PALETTE = {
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
_TABLES = [
    (0.86, 0.86, 0.84),
    (0.80, 0.80, 0.82),
    (0.78, 0.66, 0.50),
    (0.90, 0.88, 0.80),
    (0.62, 0.50, 0.38),
]
_TEXTURES = ("solid", "stripes", "checks")


@dataclass
class SynthConfig:
    """Generator settings shared by every sample of a dataset."""

    wrinkle: str = "medium"
    folds: object = "some"
    camera: CameraIntrinsics = CameraIntrinsics()
    height_range: tuple = (0.7, 1.2)
    max_tilt_deg: float = 15.0
    res: float = 0.002
    sensor: SensorModel = None

    def __post_init__(self):
        if self.sensor is None:
            self.sensor = SensorModel()


def sample_seed(seed: int, index: int) -> int:
    """Per-sample seed (uint32) from the dataset seed and the sample index, via SeedSequence."""
    if int(seed) < 0 or int(index) < 0:
        raise ValueError(
            f"seed and index must be non-negative, got seed={seed!r}, index={index!r}"
        )
    return int(
        np.random.SeedSequence(entropy=int(seed), spawn_key=(int(index),)).generate_state(1)[0]
    )


def sample_name(index: int) -> str:
    return f"synth_{index:06d}"


def _albedo(g, rng, cls):
    """Fabric colour with a simple texture, on the garment grid, (rows, cols, 3) float32 in [0, 1]."""
    base = np.array(_PALETTE[cls][rng.integers(len(_PALETTE[cls]))], np.float32)
    base = np.clip(base * rng.uniform(0.9, 1.08) + rng.normal(0, 0.02, 3), 0.02, 1.0).astype(
        np.float32
    )
    X, Y = g.canvas.grid()
    tex = _TEXTURES[rng.choice(3, p=[0.5, 0.3, 0.2] if cls != "pants" else [0.85, 0.1, 0.05])]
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


def _shading(g, rng):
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


def _sample_bilinear(img, cell):
    return cv2.remap(
        img,
        cell[..., 0],
        cell[..., 1],
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )


def _r(x, nd=6):
    return [round(float(v), nd) for v in np.asarray(x).ravel()]


def make_sample(cls: str, seed: int, config: SynthConfig = None):
    """Generate one labelled scene.

    Parameters
    ----------
    cls : {'shirt', 'tshirt', 'pants'}
    seed : int
        The sample's own seed (see :func:`sample_seed`).
    config : SynthConfig, optional

    Returns
    -------
    cloud : OrganizedCloud
        (H, W) organized, float32 metres, NaN where the sensor has no depth, uint8 rgb.
    meta : dict
        The sample's JSON (format ``clothgrasp-sample/1``, see INTERFACES.md).
    mask : (H, W) bool
        Garment foreground.
    """
    if cls not in GARMENT_CLASSES:
        raise ValueError(f"cls must be one of {GARMENT_CLASSES}, got {cls!r}")
    cfg = config or SynthConfig()
    rng = np.random.default_rng(int(seed))
    cam = cfg.camera
    g = make_garment(cls, rng, cfg.res)
    albedo, texture, base_colour = _albedo(g, rng, cls)
    g.albedo = albedo
    crumple = float(rng.uniform(0.003, 0.010))
    add_crumpling(g, rng, crumple)
    wrinkles = add_wrinkles(g, rng, cfg.wrinkle)
    pre_fold = g.height.copy()
    covered = np.zeros(g.cloth.shape, bool)
    folds = []
    for _ in range(fold_count(rng, cfg.folds)):
        f = fold_over(g, rng, covered)
        if f is not None:
            folds.append(f)
    g.albedo = g.albedo * _shading(g, rng)[..., None]

    for attempt in range(5):
        scene = random_scene(rng, g, cam, cfg.height_range, cfg.max_tilt_deg)
        gcell = g.canvas.to_cell(g.grasp_xy)
        ci = np.clip(np.round(gcell).astype(int), 0, [g.cloth.shape[1] - 1, g.cloth.shape[0] - 1])
        hid = covered[ci[:, 1], ci[:, 0]]
        h_top = g.height[ci[:, 1], ci[:, 0]]
        h_pre = pre_fold[ci[:, 1], ci[:, 0]]
        gxyz = scene.garment_to_camera(g.grasp_xy, np.where(hid, h_pre, h_top))
        guv = cam.project(gxyz)
        if np.all((guv >= 2) & (guv <= [cam.width - 3, cam.height - 3])):
            break
    rr = render(scene, g)

    # Colour: garment albedo x shading, table colour with a soft light falloff.
    sensor = cfg.sensor
    gcol = _sample_bilinear(g.albedo, rr.cell)
    tcol = np.array(_TABLES[rng.integers(len(_TABLES))], np.float32) * rng.uniform(0.92, 1.05)
    tx, ty = rr.table_xy[..., 0], rr.table_xy[..., 1]
    grain = 1.0 + 0.02 * np.sin(tx * rng.uniform(60, 140) + 3 * np.sin(ty * 9.0))
    table = np.clip(tcol[None, None, :] * grain[..., None], 0, 1)
    rgb_lin = np.where(rr.garment[..., None], gcol, table)
    u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    cu, cv_ = rng.uniform(0.3, 0.7) * cam.width, rng.uniform(0.3, 0.7) * cam.height
    light = 1.05 - 0.35 * (((u - cu) / cam.width) ** 2 + ((v - cv_) / cam.height) ** 2)
    rgb = shade_rgb(rgb_lin, light.astype(np.float32), rng, sensor)

    # Depth: noise, disparity quantisation, invalid pixels.
    depth = quantise_depth(apply_depth_noise(rr.depth, rng, sensor), sensor)
    invalid = projector_shadow(rr.depth, cam.fx, sensor.baseline)
    jump = np.zeros(depth.shape, bool)
    dz = np.abs(np.diff(rr.depth, axis=1)) > 0.015
    jump[:, 1:] |= dz
    jump[:, :-1] |= dz
    dzv = np.abs(np.diff(rr.depth, axis=0)) > 0.015
    jump[1:] |= dzv
    jump[:-1] |= dzv
    invalid |= jump & (rng.random(depth.shape) < sensor.edge_dropout)
    lum = rgb_lin.mean(-1)
    dark = rr.garment & (lum < 0.1)
    if dark.any():
        blobs = cv2.GaussianBlur(rng.random(depth.shape).astype(np.float32), (0, 0), 2.0)
        thr = (
            np.quantile(blobs[dark], 1.0 - sensor.dark_dropout)
            if sensor.dark_dropout > 0
            else np.inf
        )
        invalid |= dark & (blobs > thr)
    invalid[:, : sensor.nan_columns] = True
    depth[invalid] = np.nan
    xyz = cam.backproject(u, v, depth)
    cloud = OrganizedCloud(xyz=xyz, rgb=rgb, intrinsics=cam)

    # Labels.
    mask = rr.garment
    cnts = cv2.findContours(g.keypart.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[
        0
    ]
    cnt = max(cnts, key=cv2.contourArea)
    cnt = cv2.approxPolyDP(cnt, 1.0, True).reshape(-1, 2)
    kxy = g.canvas.to_metres(cnt)
    kh = g.height[
        np.clip(cnt[:, 1], 0, g.cloth.shape[0] - 1), np.clip(cnt[:, 0], 0, g.cloth.shape[1] - 1)
    ]
    kuv = cam.project(scene.garment_to_camera(kxy, kh))
    kp_cov = float((covered & g.keypart).sum() / max(1, g.keypart.sum()))
    grasp = []
    for k in range(2):
        uu, vv = np.clip(np.round(guv[k]).astype(int), 0, [cam.width - 1, cam.height - 1])
        seen = (
            (not hid[k])
            and bool(mask[vv, uu])
            and abs(float(rr.depth[vv, uu]) - gxyz[k, 2]) < 0.004
        )
        grasp.append({"uv": _r(guv[k], 2), "xyz": _r(gxyz[k], 5), "visible": bool(seen)})
    meta = {
        "format": FORMAT,
        "class": cls,
        "keypart": {
            "label": LABEL_OF_GARMENT[cls],
            "polygon_uv": [_r(p, 2) for p in kuv],
            "visible": kp_cov < 0.5,
        },
        "grasp_points": grasp,
        "camera": {
            "fx": cam.fx,
            "fy": cam.fy,
            "cx": cam.cx,
            "cy": cam.cy,
            "width": cam.width,
            "height": cam.height,
        },
        "table_plane": _r(scene.plane_camera(), 6),
        "generator": {
            "seed": int(seed),
            "wrinkle": cfg.wrinkle,
            "folds": cfg.folds,
            "res": cfg.res,
            "camera_height": round(float(scene.c_t[2]), 5),
            "tilt_deg": round(scene.tilt_deg, 4),
            "garment": {
                k: (_r(v, 5) if isinstance(v, list) else round(float(v), 5))
                for k, v in g.params.items()
            },
            "texture": texture,
            "colour": _r(base_colour, 4),
            "crumple": round(crumple, 5),
            "wrinkle_count": len(wrinkles),
            "fold_overs": folds,
            "keypart_covered_fraction": round(kp_cov, 4),
            "sensor": {k: float(v) for k, v in sensor.as_dict().items()},
        },
    }
    return cloud, meta, mask


def _job(args):
    out, index, cls, seed, cfg = args
    from ..io.dataset import save_sample

    cv2.setNumThreads(1)
    cloud, meta, mask = make_sample(cls, sample_seed(seed, index), cfg)
    meta["generator"]["index"] = index
    meta["generator"]["dataset_seed"] = int(seed)
    name = sample_name(index)
    save_sample(out, name, cloud, meta, mask)
    return name


def generate_dataset(
    out,
    count: int,
    seed: int,
    classes=GARMENT_CLASSES,
    config: SynthConfig = None,
    jobs: int = 1,
    progress: bool = False,
):
    """Write ``count`` samples into folder ``out``; classes round-robin (balanced).

    Parameters
    ----------
    out : str or os.PathLike
        Output folder (created).
    count : int
        Number of samples (>= 1).
    seed : int
        Dataset seed (>= 0). Same seed -> same bytes, whatever ``jobs``.
    classes : sequence of str
    config : SynthConfig, optional
    jobs : int
        Worker processes (>= 1).
    progress : bool
        Show a tqdm bar on stderr.

    Returns
    -------
    list of str
        Sample names, in index order.
    """
    if int(count) < 1:
        raise ValueError(f"count must be >= 1, got {count!r}")
    if int(jobs) < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs!r}")
    classes = list(classes)
    bad = [c for c in classes if c not in GARMENT_CLASSES]
    if not classes or bad:
        raise ValueError(
            f"classes must be a non-empty subset of {GARMENT_CLASSES}, got {classes!r}"
        )
    cfg = config or SynthConfig()
    os.makedirs(out, exist_ok=True)
    tasks = [
        (os.fspath(out), i, classes[i % len(classes)], int(seed), cfg) for i in range(int(count))
    ]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), unit="sample", desc="synth")
    names = []
    try:
        if jobs == 1:
            for t in tasks:
                names.append(_job(t))
                if bar:
                    bar.update(1)
        else:
            # ProcessPoolExecutor ends its workers with a sentinel, not SIGTERM,
            # which a process with rclpy's signal handlers installed would catch.
            # gc.freeze: a forked worker leaves the parent's objects to the parent (collecting
            # an rclpy handle the parent left as garbage crashes the child).
            with ProcessPoolExecutor(int(jobs), initializer=gc.freeze) as pool:
                for name in pool.map(_job, tasks, chunksize=1):
                    names.append(name)
                    if bar:
                        bar.update(1)
    finally:
        if bar:
            bar.close()
    return names
