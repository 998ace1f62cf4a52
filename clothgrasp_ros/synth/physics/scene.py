"""One physically simulated, labelled sample: pattern -> mesh -> MuJoCo -> smoothing -> ray cast.

The sample has the procedural engine's format (:func:`clothgrasp_ros.synth.generator.make_sample`,
``io/dataset.py``): an organized cloud, the JSON labels and the garment mask.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ...perception.labels import LABEL_OF_GARMENT
from ...types import CameraIntrinsics, OrganizedCloud
from ..generator import FORMAT, camera_meta
from ..hidden import HIDDEN_KINDS
from ..sensor import SensorModel
from .labels import grasp_labels, keypart_labels
from .look import cloth_colours, render_rgb, sensor_depth, vertex_normals
from .mesh import LAYER_CODES, build_mesh, subdivide, taubin_smooth
from .parts import PART_LABELS, part_image
from .patterns import PHYSICS_KINDS, make_pattern
from .raycast import CLOTH, cast, place_cloth
from .sim import SimSettings, SimulationDiverged, simulate, start_pose

__all__ = [
    "PhysicsConfig",
    "make_physics_sample",
    "make_physics_scene",
    "TEXTILES",
    "ENGINE_VERSION",
    "PHYSICS_SENSOR",
    "physics_sensor",
]

#: Version of the scenes this code makes: bump it whenever the same seed and settings would
#: give other scenes, so that a resumed run does not keep samples of an older engine.
ENGINE_VERSION = 8

TEXTILES = ("towel", "napkin", "blanket")
#: Starting poses and their odds for garments and for textiles. The real frames' garments
#: lie spread or partly folded and fill 34 % of the frame (median; 31-41 % between the
#: quartiles, the 14 garment frames' labelled masks), their height's 90th percentile 28 mm
#: (median over the frames). Version 2's odds (drag 0.35, folds 0.55, drop 0.1, flaps of a
#: third to two thirds) filled 23 % (18-27 %) on seed 2026; mostly spread and dragged
#: (spread 0.35, drag 0.25, folds 0.35) 32 %, but lying flatter than the real ones (90th
#: percentile 13 mm). So: a smaller flap folded over in nearly half the scenes, the rest
#: laid out spread or dragged, a drop one in twenty. Version 8 folds a fifth as laundry is
#: folded (a top's sleeves in along the body, its collar in view: the real polos of session
#: s2 lie so, a sleeve over the body beside the collar), taken from the other poses' shares.
POSE_ODDS = {
    "garment": (
        ("drop", "spread", "drag", "fold1", "fold2", "laundry"),
        (0.05, 0.3, 0.15, 0.2, 0.1, 0.2),
    ),
    "textile": (
        ("drop", "spread", "drag", "fold1", "fold2", "laundry"),
        (0.05, 0.2, 0.2, 0.25, 0.1, 0.2),
    ),
}


#: The physics engine's sensor settings, where they differ from the procedural engine's
#: (:class:`~clothgrasp_ros.synth.sensor.SensorModel`'s defaults). Chosen on the 24 scenes of
#: seed 2026 against the 14 real garment frames (``tools/realism_compare.py --only
#: garments``; docs/synth_physics.md, "Realism, measured"): the real garment frames lose
#: no pixel but the 7 border columns (1.09 %), so no pixel is lost at the folds' depth jumps
#: and thin shadow runs keep their depth (version 5: 1.21 %); their disparity step reads
#: 0.0031 (version 5's 0.0030 read 0.00297); their table noise 2.65 mm at 1 m (version 5:
#: 2.24) and their normals smoother (entropy 4.44 nats, version 5 4.59): less per-pixel and
#: more column-band noise. Of the 13 settings tried, one that brought all four sensor
#: measures closer to real than version 5 and kept its collar basin (5 of the 7 shirts;
#: larger, stronger correlated noise smoothed the normals further but made basins of its
#: own: 2-4 of 7); against the procedural engine, closer on 9 of the 10 garment measures
#: on this seed (10 of 10 on the held-out seed 7).
PHYSICS_SENSOR = dict(
    inv_depth_step=0.00315,
    edge_dropout=0.0,
    shadow_min_px=3,
    noise_iid=0.0003,
    noise_blob=0.0018,
    noise_band=0.0024,
    blob_px=2.5,
)


def physics_sensor() -> SensorModel:
    """The sensor model of the physics scenes (:data:`PHYSICS_SENSOR`)."""
    return SensorModel(**PHYSICS_SENSOR)


@dataclass
class PhysicsConfig:
    """Settings shared by every sample of a physics dataset.

    Attributes
    ----------
    spacing : float
        Mesh edge length for the simulation, metres (4 cm: about 600 vertices
        for a t-shirt; a scene takes about 2.8 s on one core, docs/synth_physics.md).
    sim : SimSettings
    smooth : int
        Taubin iterations on the settled mesh and after each subdivision (half that
        after the first).
    render_spacing : float
        The settled mesh is split into four (midpoints) until its edges are at most
        this long for the ray casting, metres.
    placket_relief : float
        Height of the placket over the front (a double layer), metres; its buttons
        as much again.
    camera : CameraIntrinsics
    height_range : (float, float)
        Camera height above the table, metres.
    max_tilt_deg : float
    sensor : SensorModel
        Default :func:`physics_sensor`.
    """

    spacing: float = 0.04
    sim: SimSettings = field(default_factory=SimSettings)
    smooth: int = 4
    render_spacing: float = 0.0125
    placket_relief: float = 0.0015
    camera: CameraIntrinsics = CameraIntrinsics()
    height_range: tuple = (0.8, 1.2)
    max_tilt_deg: float = 15.0
    sensor: SensorModel = field(default_factory=physics_sensor)

    def as_dict(self) -> dict:
        return {
            "engine_version": ENGINE_VERSION,
            "spacing": self.spacing,
            "timestep": self.sim.timestep,
            "fold_timestep": self.sim.fold_timestep,
            "settle_s": self.sim.duration,
            "settle_window_s": self.sim.settle_window,
            "settle_tol_m": self.sim.settle_tol,
            "min_settle_s": self.sim.min_settle,
            "radius": self.sim.radius,
            "smooth": self.smooth,
            "render_spacing": self.render_spacing,
            "placket_relief": self.placket_relief,
            "collar_young": self.sim.collar_young,
            "rib_young": self.sim.rib_young,
            "waistband_young": self.sim.waistband_young,
            "hem_young": self.sim.hem_young,
            "collar_thickness": self.sim.collar_thickness,
            "height_range": list(self.height_range),
            "max_tilt_deg": self.max_tilt_deg,
        }


def _r(x, nd=5):
    return [round(float(v), nd) for v in np.asarray(x).ravel()]


def _placket_relief(mesh, verts, pattern, height):
    """Raise the placket (and its buttons as much again) along the normals of the front."""
    if pattern.placket is None or height <= 0:
        return verts
    hw, y0, y1 = pattern.placket
    front = np.zeros(len(verts), bool)
    front[np.unique(mesh.tris[mesh.tri_layer == LAYER_CODES["front"]])] = True
    x, y = mesh.rest_xy[:, 0], mesh.rest_xy[:, 1]
    on = front & (np.abs(x) < hw) & (y > y0) & (y < y1)
    ys = y0 + (y1 - y0) * np.array([0.2, 0.5, 0.8])
    button = on & (np.min(np.hypot(x[:, None], y[:, None] - ys), 1) < 0.006)
    lift = height * (on.astype(np.float64) + button)
    return verts + vertex_normals(verts, mesh.tris) * lift[:, None]


def make_physics_sample(kind: str, seed: int, config: PhysicsConfig = None, hidden=None):
    """Simulate and render one labelled scene (:func:`make_physics_scene` without the parts).

    Returns
    -------
    cloud, meta, mask
        As :func:`make_physics_scene`.
    """
    scene = make_physics_scene(kind, seed, config, hidden)
    return scene["cloud"], scene["meta"], scene["mask"]


def make_physics_scene(kind: str, seed: int, config: PhysicsConfig = None, hidden=None) -> dict:
    """Simulate and render one labelled scene: a pure function of its arguments.

    The same arguments give the same bytes (MuJoCo single-threaded, every draw
    from ``seed``), so any engine that maps a function over a list (a process
    pool, Ray's ``remote``, Dask's ``delayed``) can make a dataset's scenes
    apart (docs/synth_physics.md, "At scale").

    Parameters
    ----------
    kind : {'shirt', 'tshirt', 'pants', 'towel', 'napkin', 'blanket'}
    seed : int
        The sample's own seed (:func:`clothgrasp_ros.synth.generator.sample_seed`).
    config : PhysicsConfig, optional
    hidden : {None, 'fold', 'view'}
        For a garment: fold its far part over the key part, or keep the key
        part out of view. The labels say what the rendering shows: a key part
        that still shows has ``keypart.visible`` true.

    Returns
    -------
    dict
        ``cloud`` (:class:`OrganizedCloud`, (480, 640) float32 metres, NaN without
        depth, uint8 rgb), ``meta`` (the sample's JSON, ``clothgrasp-sample/1``),
        ``mask`` ((H, W) bool garment foreground: pixels whose ray hits the cloth),
        ``parts`` ((H, W) uint8 part codes, :data:`~.parts.PART_LABELS`).
    """
    if kind not in PHYSICS_KINDS:
        raise ValueError(f"kind must be one of {PHYSICS_KINDS}, got {kind!r}")
    textile = kind in TEXTILES
    if hidden is not None and (hidden not in HIDDEN_KINDS or textile):
        raise ValueError(
            f"hidden must be None or one of {HIDDEN_KINDS} for a garment, got {hidden!r} for {kind!r}"
        )
    cfg = config or PhysicsConfig()
    rng = np.random.default_rng(int(seed))
    cam = cfg.camera
    pattern = make_pattern(kind, rng)
    mesh = build_mesh(pattern, cfg.spacing, gap=2.0 * cfg.sim.radius + 0.0015)
    if hidden == "fold":
        pose = "hide"
    else:
        poses, odds = POSE_ODDS["textile" if textile else "garment"]
        pose = poses[rng.choice(len(poses), p=odds)]
    start, vel, grip, pose_info = start_pose(mesh, pose, rng, cfg.sim, pattern)
    try:
        settled, sim_info = simulate(mesh, kind, start, vel, grip, cfg.sim, pose)
    except SimulationDiverged:
        # Once more at a quarter of the step (deterministic: the same start, no new draw).
        slow = replace(
            cfg.sim, timestep=cfg.sim.timestep / 4, fold_timestep=cfg.sim.fold_timestep / 4
        )
        try:
            settled, sim_info = simulate(mesh, kind, start, vel, grip, slow, pose)
        except SimulationDiverged:
            # A fold across a stiff part starts it bent by 180 degrees around the rod (MuJoCo's
            # bending rests flat): that start diverges at any step; the part goes soft then.
            settled, sim_info = simulate(mesh, kind, start, vel, grip, cfg.sim.soft(), pose)
            sim_info["soft"] = True
        sim_info["retried"] = True

    # Smooth the settled mesh (faceting, too-sharp creases), split it, smooth again.
    v = taubin_smooth(settled, mesh.tris, cfg.smooth)
    fine = subdivide(mesh, v)
    fine.verts = taubin_smooth(fine.verts, fine.tris, max(1, cfg.smooth // 2))
    while fine.spacing > cfg.render_spacing + 1e-9:
        fine = subdivide(fine)
        fine.verts = taubin_smooth(fine.verts, fine.tris, cfg.smooth)
    fine.verts = _placket_relief(fine, fine.verts, pattern, cfg.placket_relief)
    # What the camera sees is the cloth's top surface, its half-thickness over the simulated
    # mid-surface (the contact radius: a layer lying on the table is 2 r thick).
    fine.verts[:, 2] = np.maximum(fine.verts[:, 2], cfg.sim.radius) + cfg.sim.radius

    key_v = np.flatnonzero(fine.vert_key)
    keep = np.concatenate([fine.grasp, key_v[:: max(1, len(key_v) // 200)]])
    placed, scene, placed_ok = place_cloth(
        fine.verts,
        rng,
        cam,
        cfg.height_range,
        cfg.max_tilt_deg,
        keep=None if hidden == "view" else keep,
        hide=key_v if hidden == "view" else None,
    )
    hits = cast(placed, fine.tris, scene)
    mask = hits.geometry == CLOTH
    colours = cloth_colours(kind, rng, textile)
    rgb, lin = render_rgb(kind, colours, fine, placed, hits, scene, rng, cfg.sensor, pattern)
    depth = sensor_depth(hits.depth, lin, mask, rng, cfg.sensor, cam.fx)
    u, vv = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    cloud = OrganizedCloud(xyz=cam.backproject(u, vv, depth), rgb=rgb, intrinsics=cam)

    if textile:
        keypart = {"label": "none", "polygon_uv": [], "visible": False}
        grasp, share = [], 0.0
    else:
        _, polygon, visible, share = keypart_labels(fine, placed, hits, scene)
        keypart = {"label": LABEL_OF_GARMENT[kind], "polygon_uv": polygon, "visible": visible}
        grasp = grasp_labels(fine, placed, hits, scene)
    meta = {
        "format": FORMAT,
        "class": "none" if textile else kind,
        "keypart": keypart,
        "grasp_points": grasp,
        "camera": camera_meta(cam),
        "table_plane": _r(scene.plane_camera(), 6),
        "generator": {
            "engine": "physics",
            "seed": int(seed),
            "kind": kind,
            "camera_height": round(float(scene.c_t[2]), 5),
            "tilt_deg": round(scene.tilt_deg, 4),
            "garment": {k: round(float(x), 5) for k, x in pattern.params.items()},
            "texture": colours["texture"],
            "table": colours["table"],
            "colour": _r(colours["base"], 4),
            "pose": pose_info,
            "sim": {**sim_info, "vertices": int(len(mesh.verts)), "placed_ok": bool(placed_ok)},
            "physics": cfg.as_dict(),
            "keypart_visible_share": round(float(share), 4),
            "sensor": {k: float(x) for k, x in cfg.sensor.as_dict().items()},
        },
    }
    meta["generator"]["part_labels"] = {str(k): v for k, v in PART_LABELS.items()}
    if textile:
        meta["generator"]["textile"] = kind
    if hidden is not None:
        meta["generator"]["hidden"] = hidden if not keypart["visible"] else None
    parts = part_image(kind, fine, hits, pattern)
    return {"cloud": cloud, "meta": meta, "mask": mask, "parts": parts}
