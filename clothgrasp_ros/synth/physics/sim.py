"""Drop, drag or fold a cloth mesh onto a table with MuJoCo and let it settle.

The cloth is one ``flexcomp`` of ``type="direct"``, ``dim="2"``, with
self-collision (contact ``condim`` 3: without friction the front layer of
pants lying flat slipped through the back one on 10 % of the garment's
pixels), edge equality constraints (``solref`` 0.008 1), MuJoCo's
``discrete`` integrator and the CG solver (30 iterations), an 8 ms step for
every pose. The flex's rest lengths are those of the flat pattern, and
every starting pose is an isometry of each layer (rigid motions, cylindrical
bends, folds around a rod), so the simulation starts with few stretched
edges: only where a second fold turns the first's turn, whose ends lie at
other heights (fold2: 3-12 % of the edges stretched by more than 5 %).

Where the time goes (a t-shirt dragged flat, one core): the contact rows of
the two layers lying on each other, about 5 contacts a vertex, each solved
in every CG iteration. So the cost of a step grows with the vertices (4 cm
spacing, about 600: 17 ms; 2.5 cm, 1,600: 85 ms), and the number of steps
with the step (4 ms to 8 ms halves them; ``discrete`` at 8 ms stretches the
edges less than ``implicitfast`` did: 95th percentile 2 % against 4 %).
Fewer CG iterations (20, 15) let the layers pass through each other; the
Newton solver took 3 times longer per step. A scene stops once it has
settled (:class:`SimSettings`): the cloth's vertices moved less than 1.5 mm
(90th percentile) in the last 80 ms, tested from 0.3 s after the grip lets go.

Starting poses (:data:`POSES`):

* ``"drop"``: held up by a random point, hanging (bent around a vertical
  axis), released a little above the table;
* ``"spread"``: laid out by hand: a flap of 8-20 % of the cloth (a sleeve, a
  leg's end, a corner) turned over around a rod, then one point taken, lifted
  3-10 cm and drawn 8-20 cm, and let go;
* ``"drag"``: lying flat, one point taken, lifted 3-25 cm and dragged 15-40 cm
  across the table, then let go;
* ``"fold1"``, ``"fold2"``: folded once or twice along random lines, then
  nudged by a short drag.
* ``"hide"``: a garment's far part folded over its key part (for hidden
  key parts, :mod:`clothgrasp_ros.synth.hidden`);
* ``"laundry"``: folded as laundry is, the key part in view (a top's sides
  and sleeves folded in, its hem up; pants leg over leg or their legs up; a
  textile in halves: :func:`~.folds.laundry_lines`), then put down with a
  nudge of 2-6 cm.

MuJoCo runs single-threaded here: the same model and the same starting
state give the same bytes.
"""

from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass, replace

import numpy as np

from .collar import PART_CODES
from .folds import fold_line, laundry_lines, rod_fold, rotz
from .stiff import stiff_flexes

__all__ = [
    "POSES",
    "SimSettings",
    "SimulationDiverged",
    "start_pose",
    "simulate",
    "require_mujoco",
]

POSES = ("drop", "spread", "drag", "fold1", "fold2", "hide", "laundry")
#: Poses folded before they are let go: they run at the smaller time step.
FOLDED_POSES = ("fold1", "fold2", "hide", "laundry")
#: Mass of each kind, kg (a cotton t-shirt weighs about 0.15-0.2 kg, jeans 0.5-0.7 kg).
MASS = {"shirt": 0.22, "tshirt": 0.18, "pants": 0.45, "towel": 0.3, "napkin": 0.05, "blanket": 0.9}
#: A gripper's lift before it drags (m), unless the pose asks for another: drawn uniformly.
DRAG_LIFT = (0.03, 0.25)


_LOG = logging.getLogger(__name__)


@contextlib.contextmanager
def _warnings_to_log(mujoco):
    """MuJoCo's warnings go to this module's logger (debug) instead of stderr, meanwhile.

    A divergence is read from ``data.warning`` and the scene simulated again
    (:mod:`.scene`), so MuJoCo's own text ("Nan, Inf or huge value in QACC ...
    The simulation is unstable") only alarmed the user: ``synth`` printed 30 of
    them for 300 scenes that all came out whole. The handler is process-wide;
    the previous one is put back.
    """
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda text: _LOG.debug("MuJoCo: %s", text.strip()))
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


class SimulationDiverged(RuntimeError):
    """The simulation blew up (non-finite state, or MuJoCo's bad position, velocity or acceleration warning)."""


def require_mujoco():
    """Import MuJoCo, or raise ImportError naming the ``physics`` extra."""
    try:
        # MuJoCo is the physics extra's: require_mujoco says so in one line when it is missing
        import mujoco
    except ImportError:
        raise ImportError(
            "the physics engine needs MuJoCo: pip install 'clothgrasp_ros[physics]' "
            "(or pip install mujoco)"
        ) from None
    return mujoco


@dataclass
class SimSettings:
    """Simulation settings.

    Attributes
    ----------
    timestep : float
        Seconds; folded starting poses use at most ``fold_timestep``.
    fold_timestep : float
    duration : float
        Most simulated seconds after the last grip is let go.
    radius : float
        Contact half-thickness of the cloth, metres.
    settle_window : float
        Seconds between two looks at the cloth for the settle test (0: no test, always
        ``duration``).
    settle_tol : float
        The cloth has settled when the 90th percentile of the vertices' displacement
        over ``settle_window`` is below this, metres. (Their speed is no test: the
        contact solver leaves a jitter of a few cm/s that does not move the cloth.)
    min_settle : float
        Least simulated seconds after the last grip is let go before the test applies.
    collar_young : float
        Young's modulus of the collar's stand and fall, Pa (plate bending only, MuJoCo's
        ``elastic2d="bend"`` on a second flex over their triangles; 0: none).
    rib_young, waistband_young, hem_young : float
        The same for a t-shirt's rib neck, for the waistband of pants (a stiff double
        layer) and for the hems and cuffs (a turned-up double layer), Pa.
    collar_thickness : float
        The stiff parts' thickness for the bending rigidity ``E t^3 / (12 (1 - nu^2))``,
        metres (two layers and an interlining).
    """

    timestep: float = 0.008
    fold_timestep: float = 0.008
    duration: float = 1.2
    radius: float = 0.0025
    settle_window: float = 0.08
    settle_tol: float = 0.0015
    min_settle: float = 0.3
    collar_young: float = 2.0e5
    rib_young: float = 1.0e5
    waistband_young: float = 2.0e5
    hem_young: float = 1.0e5
    collar_thickness: float = 0.002

    def soft(self) -> "SimSettings":
        """These settings with every stiff part soft (the four Young's moduli above set to 0)."""
        return replace(self, collar_young=0.0, rib_young=0.0, waistband_young=0.0, hem_young=0.0)


def start_pose(
    mesh, pose: str, rng: np.random.Generator, settings: SimSettings = None, pattern=None
):
    """Where the cloth starts, and how a gripper moves it.

    Parameters
    ----------
    mesh : ClothMesh
        At rest (flat, stacked layers).
    pose : str
        One of :data:`POSES`.
    rng : numpy.random.Generator
    settings : SimSettings, optional
    pattern : Pattern, optional
        The cloth's pattern (:func:`~.patterns.make_pattern`): ``"laundry"``
        folds by its kind and dimensions, the other poses do not need it.

    Returns
    -------
    start : (N, 3) float64
        Starting positions, metres, table at z = 0.
    velocity : (N, 3) float64
        Starting velocities, m/s.
    grip : dict or None
        ``{"vertex": i, "path": callable(t) -> (3,) position, "until": t_release}``.
    info : dict
        What was drawn (for the sample's JSON).
    """
    if pose not in POSES:
        raise ValueError(f"pose must be one of {POSES}, got {pose!r}")
    if pose == "laundry" and pattern is None:
        raise ValueError("pattern is needed for pose 'laundry' (its folds depend on it)")
    st = settings or SimSettings()
    v = mesh.verts.copy()
    v[:, 2] += st.radius + 0.0005 - v[:, 2].min()
    centre = v[:, :2].mean(0)
    vel = np.zeros_like(v)
    info = {"pose": pose}
    grip = None
    # A hand takes the body, not a stiff part (the collar band, a rib neck, a waistband, a hem): a
    # vertex moved by the hand there would bend the part around one point.
    body = (
        np.unique(mesh.tris[mesh.tri_part == 0])
        if mesh.tri_part is not None
        else np.arange(len(v))
    )
    if pose == "drop":
        k = int(body[rng.integers(len(body))])
        d = centre - v[k, :2]
        d = d / max(np.linalg.norm(d), 1e-9)
        e = np.array([-d[1], d[0]])
        rel = v[:, :2] - v[k, :2]
        down, across = rel @ d, rel @ e
        normal_off = v[:, 2] - v[k, 2]
        # A bend of at most 160 degrees each side, so the cloth never wraps onto itself.
        radius = np.abs(across).max() / rng.uniform(0.8, 2.8) * rng.choice([-1.0, 1.0])
        az = rng.uniform(-np.pi, np.pi)
        h = np.array([np.cos(az), np.sin(az), 0.0])
        w = np.array([-h[1], h[0], 0.0])
        ang = across / radius
        # Bent around a vertical axis (isometric), the layers' offsets along the bend's normal;
        # the cloth on the far side of the held point hangs down too, folded at the hand,
        # 1.2 cm behind the rest (a short jump at the fold, so the halves start apart).
        behind = down < 0
        down = np.abs(down)
        r_eff = radius - normal_off - np.where(behind, 0.012 * np.sign(radius), 0.0)
        x_h = r_eff * np.sin(ang)
        x_w = radius - r_eff * np.cos(ang)
        clearance = rng.uniform(0.03, 0.15)
        top = down.max() + clearance + st.radius
        v = x_h[:, None] * h + x_w[:, None] * w
        v[:, 2] = top - down
        v[:, :2] += centre
        vel[:] = rng.normal(0.0, 0.15, 3) * [1.0, 1.0, 0.0]
        info.update({"held_vertex": k, "bend_radius": float(radius), "release_height": float(top)})
    elif pose in ("drag", "spread"):
        k = int(body[rng.integers(len(body))])
        v = rotz(v, rng.uniform(-np.pi, np.pi), centre)
        if pose == "drag":
            grip = _drag_grip(v, k, rng, (0.15, 0.4))
            info.update({"held_vertex": k, "drag": grip["length"]})
        else:
            # Laid out by hand, a sleeve, a leg's end or a corner turned over.
            n, c = fold_line(v[:, :2], rng, flap=(0.8, 0.92))
            v = rod_fold(v, n, c, rng.uniform(0.004, 0.012))
            grip = _drag_grip(v, k, rng, (0.08, 0.2), (0.03, 0.1))
            info.update(
                {
                    "held_vertex": k,
                    "drag": grip["length"],
                    "fold_lines": [[round(float(x), 5) for x in (*n, c)]],
                }
            )
    elif pose == "laundry":
        lines = []
        for n, c in laundry_lines(v[:, :2], mesh.vert_key, pattern, rng):
            v = rod_fold(v, n, c, rng.uniform(0.003, 0.008))
            lines.append([round(float(x), 5) for x in (*n, c)])
        # Put down by hand: a nudge, the hand barely lifting (a lift of the fold drags
        # its flap back open).
        v, grip = _turned_and_nudged(v, body, rng, (0.02, 0.06), (0.005, 0.02))
        info.update({"fold_lines": lines, "held_vertex": grip["vertex"], "drag": grip["length"]})
    else:
        folds = {"fold1": 1, "fold2": 2, "hide": 1}[pose]
        lines = []
        for i in range(folds):
            hide = np.flatnonzero(mesh.vert_key) if pose == "hide" else None
            n, c = fold_line(mesh.rest_xy, rng, hide)
            if i == 1:  # the second fold's line through what lies on the table now
                n, c = fold_line(v[:, :2], rng)
            v = rod_fold(v, n, c, rng.uniform(0.004, 0.012))
            lines.append([round(float(x), 5) for x in (*n, c)])
        v, grip = _turned_and_nudged(v, body, rng, (0.03, 0.12))
        info.update({"fold_lines": lines, "held_vertex": grip["vertex"], "drag": grip["length"]})
    return v, vel, grip, info


def _turned_and_nudged(v, body, rng, length_range, lift_range=DRAG_LIFT):
    """A folded cloth turned about its centre at random, then taken by a vertex of its body's
    upper layers (top 30 % in height) and drawn a little (:func:`_drag_grip`)."""
    v = rotz(v, rng.uniform(-np.pi, np.pi), v[:, :2].mean(0))
    top = body[v[body, 2] >= np.quantile(v[body, 2], 0.7)]
    k = int(top[rng.integers(len(top))])
    return v, _drag_grip(v, k, rng, length_range, lift_range)


def _drag_grip(v, k, rng, length_range, lift_range=DRAG_LIFT):
    """A gripper that takes vertex ``k``, lifts it, drags it along the table and lets go."""
    p0 = v[k].copy()
    ang = rng.uniform(-np.pi, np.pi)
    length = float(rng.uniform(*length_range))
    lift = float(rng.uniform(*lift_range))  # lifted higher, the cloth bunches as it is dragged
    t_up, t_move = 0.15, float(length / rng.uniform(0.4, 0.8))
    d = np.array([np.cos(ang), np.sin(ang), 0.0]) * length

    def path(t):
        if t < t_up:
            return p0 + np.array([0.0, 0.0, lift * t / t_up])
        f = min(1.0, (t - t_up) / t_move)
        f = 0.5 - 0.5 * np.cos(np.pi * f)  # smooth start and stop
        return p0 + np.array([0.0, 0.0, lift]) + d * f

    return {"vertex": int(k), "path": path, "until": t_up + t_move, "length": length}


def _mjcf(mesh, settings, timestep, mass, skip=()):
    pts = " ".join(f"{x:.6f}" for x in mesh.verts.ravel())
    elems = " ".join(str(int(i)) for i in mesh.tris.ravel())
    return f"""<mujoco model="cloth">
  <option timestep="{timestep}" integrator="discrete" solver="CG" iterations="30"
          tolerance="1e-6"/>
  <size memory="200M"/>
  <worldbody>
    <geom name="table" type="plane" size="3 3 0.1" condim="3" friction="0.9 0.005 0.0001"/>
    <flexcomp name="cloth" type="direct" dim="2" radius="{settings.radius}" mass="{mass}"
              point="{pts}" element="{elems}">
      <contact condim="3" selfcollide="auto" solref="0.004 1"/>
      <edge equality="true" solref="0.008 1"/>
    </flexcomp>
  </worldbody>
{stiff_flexes(mesh, settings, skip)}
</mujoco>"""


def _compile(mujoco, mesh, settings, timestep, mass):
    """The MuJoCo model of the cloth, and the stiff parts left soft to build it.

    MuJoCo refuses some pairs of bending flexes that share vertices ("constant metric
    factor is rank-deficient": a pants' front and back waistband meeting at the side
    seams, 1 scene in about 300 while the flexes held the mesh's slivers, which they no
    longer do; each alone compiled). Then the first part (in
    :data:`~.mesh.PART_CODES` order) whose removal lets the model compile goes soft,
    else every stiff part: deterministic, and the scenes that compile are unchanged.
    """
    try:
        return mujoco.MjModel.from_xml_string(_mjcf(mesh, settings, timestep, mass)), []
    except ValueError as exc:
        if "rank-deficient" not in str(exc) or mesh.tri_part is None:
            raise
    present = [
        name for name, code in PART_CODES.items()
        if code != PART_CODES["body"] and np.count_nonzero(mesh.tri_part == code) >= 2
    ]  # fmt: skip
    for name in present:
        try:
            xml = _mjcf(mesh, settings, timestep, mass, skip=(name,))
            return mujoco.MjModel.from_xml_string(xml), [name]
        except ValueError as exc:
            if "rank-deficient" not in str(exc):
                raise
    xml = _mjcf(mesh, settings, timestep, mass, skip=tuple(present))
    return mujoco.MjModel.from_xml_string(xml), present


def simulate(mesh, kind: str, start, velocity, grip, settings: SimSettings = None, pose="drop"):
    """Run the cloth from its starting pose until it has settled on the table.

    Parameters
    ----------
    mesh : ClothMesh
        At rest (its positions define the rest lengths).
    kind : str
        Garment or textile kind (its mass, :data:`MASS`).
    start, velocity : (N, 3) float64
        From :func:`start_pose`.
    grip : dict or None
    settings : SimSettings, optional
    pose : str
        Folded poses use the smaller time step.

    Returns
    -------
    verts : (N, 3) float64
        Settled positions, metres, table at z = 0.
    info : dict
        ``steps`` run, ``timestep``, ``settled`` (whether the settle test stopped
        it before ``duration``), ``max_speed`` at the end (m/s), and ``soft_parts``
        where MuJoCo could not build a stiff part's bending (:func:`_compile`).

    Raises
    ------
    SimulationDiverged
        The state became non-finite or MuJoCo flagged a bad acceleration.
    """
    mujoco = require_mujoco()
    st = settings or SimSettings()
    start = np.asarray(start, np.float64)
    if start.shape != mesh.verts.shape:
        raise ValueError(f"start must have shape {mesh.verts.shape}, got {start.shape}")
    dt = st.fold_timestep if pose in FOLDED_POSES else st.timestep
    model, soft_parts = _compile(mujoco, mesh, st, dt, MASS.get(kind, 0.2))
    data = mujoco.MjData(model)
    n = len(mesh.verts)
    data.qpos[:] = (start - mesh.verts).ravel()
    data.qvel[:] = np.asarray(velocity, np.float64).ravel()
    until = grip["until"] if grip else 0.0
    steps = int(np.ceil((until + st.duration) / dt))
    qpos = data.qpos.reshape(n, 3)
    qvel = data.qvel.reshape(n, 3)
    # The settle test: every ``window`` steps once the grip has let go for ``min_settle`` s.
    window = int(round(st.settle_window / dt)) if st.settle_window > 0 else 0
    first = int(np.ceil((until + st.min_settle) / dt))
    last, settled, done = None, False, steps
    kinds = mujoco.mjtWarning
    bad = (kinds.mjWARN_BADQPOS, kinds.mjWARN_BADQVEL, kinds.mjWARN_BADQACC)
    with _warnings_to_log(mujoco):
        for i in range(steps):
            t = i * dt
            if grip and t < until:
                k = grip["vertex"]
                target = grip["path"](t + dt)
                qvel[k] = (target - grip["path"](t)) / dt
                qpos[k] = grip["path"](t) - mesh.verts[k]
            mujoco.mj_step(model, data)
            # MuJoCo resets an unstable simulation to its rest state and goes on (a flat cloth,
            # silently): a bad position, velocity or acceleration warning is a divergence here
            # (a velocity past 1e10 m/s is caught as such before any acceleration is).
            if any(data.warning[k].number for k in bad):
                raise SimulationDiverged(
                    f"the cloth simulation diverged at t = {t:.3f} s (dt {dt})"
                )
            if window and i + 1 >= first - window and (i + 1 - first) % window == 0:
                if last is not None:
                    moved = np.linalg.norm(qpos - last, axis=1)
                    if np.percentile(moved, 90) < st.settle_tol:
                        settled, done = True, i + 1
                        break
                last = qpos.copy()
    verts = mesh.verts + data.qpos.reshape(n, 3)
    speed = float(np.linalg.norm(data.qvel.reshape(n, 3), axis=1).max())
    if not np.all(np.isfinite(verts)):
        raise SimulationDiverged("the cloth simulation diverged (non-finite positions)")
    info = {"steps": done, "timestep": dt, "settled": settled, "max_speed": round(speed, 4)}
    if soft_parts:
        info["soft_parts"] = soft_parts  # only then: the other scenes' bytes are unchanged
    return verts, info
