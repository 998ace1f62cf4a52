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
from tqdm import tqdm

from ..io.dataset import save_sample
from ..perception.labels import LABEL_OF_GARMENT
from ..types import CameraIntrinsics, OrganizedCloud
from .appearance import TABLES, garment_albedo, shading, textile_albedo
from .garments import GARMENT_CLASSES, make_garment
from .hidden import HIDDEN_KINDS, hidden_view_scene, hide_by_fold
from .plan import sample_plan
from .relief import add_crumpling, add_wrinkles, fold_count, fold_over
from .render import random_scene, render
from .sensor import (
    SensorModel,
    apply_depth_noise,
    depth_dropout,
    projector_shadow,
    quantise_depth,
    shade_rgb,
)
from .textiles import (
    TEXTILE_KINDS,
    fold_textile,
    make_textile,
    textile_fold_count,
    textile_texture,
)

__all__ = [
    "FORMAT",
    "SynthConfig",
    "sample_seed",
    "make_sample",
    "sample_name",
    "sample_plan",
    "generate_dataset",
    "SAMPLE_KINDS",
]

FORMAT = "clothgrasp-sample/1"
#: What :func:`make_sample` can draw: the garments, then the textiles of class ``none``.
SAMPLE_KINDS = GARMENT_CLASSES + TEXTILE_KINDS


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


def make_sample(cls: str, seed: int, config: SynthConfig = None, hidden=None):
    """Generate one labelled scene.

    Parameters
    ----------
    cls : {'shirt', 'tshirt', 'pants', 'towel', 'napkin', 'blanket'}
        A garment, or a textile without a key part (:mod:`.textiles`; class ``none``).
    seed : int
        The sample's own seed (see :func:`sample_seed`).
    config : SynthConfig, optional
    hidden : {None, 'fold', 'view'}
        For a garment: hide its key part under a flap folded over it, or out of the
        view (:mod:`.hidden`); ``keypart.visible`` is then false.

    Returns
    -------
    cloud : OrganizedCloud
        (H, W) organized, float32 metres, NaN where the sensor has no depth, uint8 rgb.
    meta : dict
        The sample's JSON (format ``clothgrasp-sample/1``, see ``io/dataset.py``).
    mask : (H, W) bool
        Garment foreground.
    """
    if cls not in SAMPLE_KINDS:
        raise ValueError(f"cls must be one of {SAMPLE_KINDS}, got {cls!r}")
    textile = cls in TEXTILE_KINDS
    if hidden is not None and (hidden not in HIDDEN_KINDS or textile):
        raise ValueError(
            f"hidden must be None or one of {HIDDEN_KINDS} for a garment, got {hidden!r} for {cls!r}"
        )
    cfg = config or SynthConfig()
    rng = np.random.default_rng(int(seed))
    cam = cfg.camera
    if textile:
        g = make_textile(cls, rng, cfg.res)
        texture = textile_texture(cls, rng)
        albedo, base_colour = textile_albedo(g, rng, texture)
    else:
        g = make_garment(cls, rng, cfg.res)
        albedo, texture, base_colour = garment_albedo(g, rng, cls)
    g.albedo = albedo
    crumple = float(rng.uniform(0.003, 0.010))
    add_crumpling(g, rng, crumple)
    wrinkles = add_wrinkles(g, rng, cfg.wrinkle)
    pre_fold = g.height.copy()
    covered = np.zeros(g.cloth.shape, bool)
    folds = []
    n_folds = textile_fold_count(rng) if textile else fold_count(rng, cfg.folds)
    for _ in range(n_folds):
        f = fold_textile(g, rng, covered) if textile else fold_over(g, rng, covered)
        if f is not None:
            folds.append(f)
    if hidden == "fold":
        f = hide_by_fold(g, rng, covered)
        if f is not None:
            f["hides_keypart"] = True
            folds.append(f)
    g.albedo = g.albedo * shading(g, rng)[..., None]

    scene = None
    if hidden == "view":
        scene = hidden_view_scene(rng, g, cam, cfg.height_range, cfg.max_tilt_deg)
    view_hidden = scene is not None
    for attempt in range(1 if view_hidden else 5):
        if not view_hidden:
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
    tcol = np.array(TABLES[rng.integers(len(TABLES))], np.float32) * rng.uniform(0.92, 1.05)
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
    invalid = projector_shadow(rr.depth, cam.fx, sensor.baseline, sensor.shadow_min_px)
    invalid |= depth_dropout(rr.depth, rr.garment & (rgb_lin.mean(-1) < 0.1), rng, sensor)
    depth[invalid] = np.nan
    xyz = cam.backproject(u, v, depth)
    cloud = OrganizedCloud(xyz=xyz, rgb=rgb, intrinsics=cam)

    # Labels.
    mask = rr.garment
    kp_cov = float((covered & g.keypart).sum() / max(1, g.keypart.sum()))
    if textile:
        keypart = {"label": "none", "polygon_uv": [], "visible": False}
    elif view_hidden:  # the key part lies beyond the image border
        keypart = {"label": LABEL_OF_GARMENT[cls], "polygon_uv": [], "visible": False}
    else:
        keypart = {
            "label": LABEL_OF_GARMENT[cls],
            "polygon_uv": _keypart_polygon(g, scene, cam),
            "visible": kp_cov < 0.5,
        }
    grasp = []
    for k in range(len(guv)):
        uu, vv = np.clip(np.round(guv[k]).astype(int), 0, [cam.width - 1, cam.height - 1])
        in_view = bool(np.all((guv[k] >= 0) & (guv[k] <= [cam.width - 1, cam.height - 1])))
        seen = (
            in_view
            and (not hid[k])
            and bool(mask[vv, uu])
            and abs(float(rr.depth[vv, uu]) - gxyz[k, 2]) < 0.004
        )
        grasp.append({"uv": _r(guv[k], 2), "xyz": _r(gxyz[k], 5), "visible": bool(seen)})
    meta = {
        "format": FORMAT,
        "class": "none" if textile else cls,
        "keypart": keypart,
        "grasp_points": grasp,
        "camera": camera_meta(cam),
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
    if textile:
        meta["generator"]["textile"] = cls
    if hidden is not None:
        hides = view_hidden or any(f.get("hides_keypart") for f in folds)
        meta["generator"]["hidden"] = hidden if hides and not keypart["visible"] else None
    return cloud, meta, mask


def _keypart_polygon(g, scene, cam) -> list:
    """The key part's outline projected into the image: [[u, v], ...] pixels (2 decimals)."""
    cnts = cv2.findContours(g.keypart.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[
        0
    ]
    cnt = max(cnts, key=cv2.contourArea)
    cnt = cv2.approxPolyDP(cnt, 1.0, True).reshape(-1, 2)
    kxy = g.canvas.to_metres(cnt)
    kh = g.height[
        np.clip(cnt[:, 1], 0, g.cloth.shape[0] - 1), np.clip(cnt[:, 0], 0, g.cloth.shape[1] - 1)
    ]
    return [_r(p, 2) for p in cam.project(scene.garment_to_camera(kxy, kh))]


def _job(args):
    out, index, (cls, hidden), seed, cfg = args

    cv2.setNumThreads(1)
    cloud, meta, mask = make_sample(cls, sample_seed(seed, index), cfg, hidden=hidden)
    meta["generator"]["index"] = index
    meta["generator"]["dataset_seed"] = int(seed)
    name = sample_name(index)
    save_sample(out, name, cloud, meta, mask)
    return name


def camera_meta(cam) -> dict:
    """The sample JSON's ``camera`` (``io/dataset.py``): intrinsics, pixels."""
    return {
        "fx": cam.fx,
        "fy": cam.fy,
        "cx": cam.cx,
        "cy": cam.cy,
        "width": cam.width,
        "height": cam.height,
    }


def check_dataset_args(count, jobs, classes) -> list:
    """``classes`` as a list, after checking a dataset's ``count``, ``jobs`` and ``classes``.

    Raises
    ------
    ValueError
        ``count`` or ``jobs`` < 1, or ``classes`` empty or not among ``GARMENT_CLASSES``.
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
    return classes


def generate_dataset(
    out,
    count: int,
    seed: int,
    classes=GARMENT_CLASSES,
    config: SynthConfig = None,
    jobs: int = 1,
    progress: bool = False,
    textiles: float = 0.0,
    hidden: float = 0.0,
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
    textiles, hidden : float
        Shares of the samples that are textiles of class ``none`` and garments
        with a hidden key part (:func:`sample_plan`; default 0 here, ``clothgrasp
        synth`` defaults to 0.15 and 0.10).

    Returns
    -------
    list of str
        Sample names, in index order.
    """
    classes = check_dataset_args(count, jobs, classes)
    plan = sample_plan(count, classes, textiles, hidden)
    cfg = config or SynthConfig()
    os.makedirs(out, exist_ok=True)
    tasks = [(os.fspath(out), i, plan[i], int(seed), cfg) for i in range(int(count))]
    bar = None
    if progress:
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
