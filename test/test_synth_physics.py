"""``clothgrasp synth --engine physics``: format, determinism, labels, resuming.

Two small, coarse scenes (6 cm mesh, 0.6 s settling: seconds each), never the
full generation. Skipped where MuJoCo (the ``physics`` extra) is missing,
but for the checks that need no simulation.
"""

import filecmp
import os

import cv2
import numpy as np
import pytest

from clothgrasp_ros.cli import main
from clothgrasp_ros.io.dataset import iter_dataset, list_samples, load_sample, validate_meta

try:
    import mujoco  # noqa: F401

    HAVE_MUJOCO = True
except ImportError:
    HAVE_MUJOCO = False

needs_mujoco = pytest.mark.skipif(
    not HAVE_MUJOCO,
    reason="MuJoCo is not installed (pip install -e '.[physics]'; tools/setup.sh installs it)",
)

# Coarse and short: the labels and the files are what is tested here, not the cloth's look.
COARSE = ["--spacing", "0.06", "--settle", "0.6"]
# Sample 0 a shirt (folded twice; seed 2 chosen so that its collar and one grasp point show),
# sample 1 a towel (sample_plan with textiles 0.5).
ARGS = ["--count", "2", "--seed", "2", "--textiles", "0.5", "--hidden", "0", "--quiet"]


def _synth(out, *extra):
    return main(["synth", "--engine", "physics", "--out", str(out), *ARGS, *COARSE, *extra])


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    if not HAVE_MUJOCO:
        pytest.skip("MuJoCo is not installed (pip install -e '.[physics]')")
    out = tmp_path_factory.mktemp("physics") / "ds"
    assert _synth(out) == 0
    return out


@needs_mujoco
def test_files_in_the_dataset_format(dataset):
    names = list_samples(dataset)
    assert names == ["synth_000000", "synth_000001"]
    assert sorted(os.listdir(dataset)) == sorted(
        n + ext for n in names for ext in (".pcd", ".json", "_mask.png", "_parts.png")
    )  # no temporary folder left behind
    samples = [load_sample(dataset / (n + ".pcd")) for n in names]
    assert [s.meta["class"] for s in samples] == ["shirt", "none"]
    for s in samples:
        validate_meta(s.meta, s.name)
        assert s.cloud.shape == (480, 640) and s.cloud.rgb is not None
        assert s.meta["camera"]["fx"] == 525.0 and s.meta["camera"]["fy"] == 525.0
        assert s.mask is not None and s.mask.sum() > 2000
        gen = s.meta["generator"]
        assert gen["engine"] == "physics" and 0.8 <= gen["camera_height"] <= 1.2
        assert gen["tilt_deg"] <= 15.0
        # the sensor model: disparity steps and the invalid band at the left border
        assert np.isnan(s.cloud.depth[:, :7]).all()
        assert np.isfinite(s.cloud.depth[:, 20:]).mean() > 0.9
        # the physics engine's own sensor settings, recorded with the sample
        from clothgrasp_ros.synth.physics.scene import PHYSICS_SENSOR

        for k, v in PHYSICS_SENSOR.items():
            assert gen["sensor"][k] == pytest.approx(v), k
    towel = samples[1]
    assert towel.meta["keypart"] == {"label": "none", "polygon_uv": [], "visible": False}
    assert towel.meta["grasp_points"] == []


def _check_labels(s):
    """Key part within the garment, visible grasp points on visible cloth with depth."""
    cam = s.camera
    kp = s.meta["keypart"]
    if kp["polygon_uv"]:
        poly = np.round(np.array(kp["polygon_uv"]) * 16).astype(np.int32)
        img = np.zeros(s.mask.shape, np.uint8)
        cv2.fillPoly(img, [poly.reshape(-1, 1, 2)], 1, shift=4)
        assert (img.astype(bool) & s.mask).sum() >= 0.85 * max(1, img.sum()), s.name
    if kp["visible"]:
        assert len(kp["polygon_uv"]) >= 3
    for gp in s.meta["grasp_points"]:
        np.testing.assert_allclose(cam.project(np.array(gp["xyz"])), gp["uv"], atol=0.02)
        if not gp["visible"]:
            continue
        ui, vi = int(round(gp["uv"][0])), int(round(gp["uv"][1]))
        assert 0 <= ui < 640 and 0 <= vi < 480
        assert s.mask[vi, ui], (s.name, gp)
        win = np.s_[max(vi - 1, 0) : vi + 2, max(ui - 1, 0) : ui + 2]
        z = s.cloud.depth[win][s.mask[win]]  # the cloth's pixels (a neck's end is on its edge)
        assert np.isfinite(z).any(), (s.name, gp)
        # the cloth seen there is the cloth at the point (sensor noise, a 3 cm mesh here)
        assert abs(float(np.nanmedian(z)) - gp["xyz"][2]) < 0.02, (s.name, gp)


@needs_mujoco
def test_labels_consistent(dataset):
    for s in iter_dataset(dataset):
        _check_labels(s)
    shirt = load_sample(dataset / "synth_000000.pcd")
    assert len(shirt.meta["grasp_points"]) == 2
    # the visible branch is exercised: the collar and one of the points show (seed 2)
    assert shirt.meta["keypart"]["visible"]
    assert [gp["visible"] for gp in shirt.meta["grasp_points"]].count(True) == 1


@needs_mujoco
def test_hidden_key_part_is_not_visible():
    from clothgrasp_ros.synth.physics import PhysicsConfig, make_physics_sample
    from clothgrasp_ros.synth.physics.sim import SimSettings

    cfg = PhysicsConfig(spacing=0.06, sim=SimSettings(duration=0.6))
    cloud, meta, mask = make_physics_sample("pants", 4, cfg, hidden="view")
    validate_meta(meta)
    assert meta["class"] == "pants" and meta["keypart"]["label"] == "waist"
    assert meta["keypart"]["visible"] is False and meta["generator"]["hidden"] == "view"
    assert not any(gp["visible"] for gp in meta["grasp_points"])
    assert mask.sum() > 2000  # the garment is in view, its waist is not


@needs_mujoco
def test_same_seed_same_bytes_whatever_jobs(dataset, tmp_path):
    again = tmp_path / "again"
    assert _synth(again, "--jobs", "2") == 0
    for f in sorted(os.listdir(dataset)):
        assert filecmp.cmp(dataset / f, again / f, shallow=False), f


@needs_mujoco
def test_resumes_complete_scenes_and_redoes_interrupted_ones(dataset, tmp_path, capsys):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(dataset, copy)
    before = {f: os.stat(copy / f).st_mtime_ns for f in os.listdir(copy)}
    # An interrupted scene: its PCD written, its JSON (written last) missing, a temporary folder.
    os.remove(copy / "synth_000001.json")
    os.makedirs(copy / ".partial-synth_000001-1")
    assert main(["synth", "--engine", "physics", "--out", str(copy), *ARGS[:-1], *COARSE]) == 0
    err = capsys.readouterr().err
    assert "kept 1 complete samples" in err and "wrote 1 samples" in err
    for f in ("synth_000000.pcd", "synth_000000.json", "synth_000000_mask.png"):
        assert os.stat(copy / f).st_mtime_ns == before[f], f  # skipped, not rewritten
    for f in before:
        assert filecmp.cmp(dataset / f, copy / f, shallow=False), f
    assert sorted(os.listdir(copy)) == sorted(before)  # the temporary folder removed


@needs_mujoco
def test_preview_sheet_of_a_physics_dataset(dataset, tmp_path):
    png = tmp_path / "sheet.png"
    assert main(["synth", "--preview", str(png), "--dataset", str(dataset), "--quiet"]) == 0
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 100


def test_physics_without_mujoco_names_the_extra(tmp_path, monkeypatch, capsys):
    from clothgrasp_ros.synth.physics import sim

    def missing():
        raise ImportError(
            "the physics engine needs MuJoCo: pip install 'clothgrasp_ros[physics]' "
            "(or pip install mujoco)"
        )

    monkeypatch.setattr(sim, "require_mujoco", missing)
    assert _synth(tmp_path / "x") == 2
    err = capsys.readouterr().err
    assert "clothgrasp_ros[physics]" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_procedural_stays_the_default(tmp_path):
    from clothgrasp_ros.synth.generator import generate_dataset

    a, b = tmp_path / "cli", tmp_path / "api"
    assert main(["synth", "--out", str(a), "--count", "2", "--seed", "11", "--quiet"]) == 0
    generate_dataset(b, 2, 11, textiles=0.15, hidden=0.10)
    assert sorted(os.listdir(a)) == sorted(os.listdir(b))
    for f in os.listdir(a):
        assert filecmp.cmp(a / f, b / f, shallow=False), f


def test_physics_options_checked(tmp_path, capsys):
    if not HAVE_MUJOCO:
        pytest.skip("MuJoCo is not installed (the options are checked after the import)")
    assert _synth(tmp_path / "y", "--spacing", "0.001") == 2
    assert "--spacing" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["shirt", "tshirt", "pants", "towel", "napkin", "blanket"])
def test_meshes_sewn_and_labelled(kind):
    from clothgrasp_ros.synth.physics.mesh import LAYER_CODES, build_mesh
    from clothgrasp_ros.synth.physics.patterns import make_pattern

    for seed in range(5):
        m = build_mesh(make_pattern(kind, np.random.default_rng(seed)), 0.025)
        # every vertex in a triangle: MuJoCo's flexcomp drops the others (a crash, once)
        assert np.array_equal(np.unique(m.tris), np.arange(len(m.verts)))
        edges = np.sort(
            np.concatenate([m.tris[:, [0, 1]], m.tris[:, [1, 2]], m.tris[:, [2, 0]]]), 1
        )
        _, uses = np.unique(edges, axis=0, return_counts=True)
        layers = set(np.unique(m.tri_layer).tolist())
        if kind in ("towel", "napkin", "blanket"):
            assert layers == {LAYER_CODES["front"]} and not m.vert_key.any()
            assert len(m.grasp) == 0
            continue
        assert {LAYER_CODES["front"], LAYER_CODES["back"]} <= layers
        assert (kind == "shirt") == (LAYER_CODES["collar"] in layers)
        # sewn: most edges are shared by two triangles, only the openings' are not
        assert (uses == 2).mean() > 0.9
        # the key part: a band along the neck or waist, a few percent of the cloth
        assert 0.01 < m.vert_key.mean() < 0.25
        # ... and only there: nothing of it beyond the opening's half width and a collar
        # (a back cuff's outline points were once taken for back cloth seen through the neck)
        p = make_pattern(kind, np.random.default_rng(seed))
        half = p.params.get("neck_half_width", p.params.get("waist_half_width"))
        assert np.abs(m.verts[m.vert_key, 0]).max() < half + 0.08
        assert len(m.grasp) == 2 and m.vert_key[m.grasp].all() == (kind == "pants")


@needs_mujoco
def test_a_diverged_simulation_is_run_again_at_a_smaller_step(monkeypatch):
    from clothgrasp_ros.synth.physics import scene
    from clothgrasp_ros.synth.physics.sim import SimSettings, SimulationDiverged

    real, steps = scene.simulate, []

    def flaky(mesh, kind, start, vel, grip, settings, pose):
        steps.append(settings.timestep)
        if len(steps) == 1:
            raise SimulationDiverged("test")
        return real(mesh, kind, start, vel, grip, settings, pose)

    monkeypatch.setattr(scene, "simulate", flaky)
    cfg = scene.PhysicsConfig(spacing=0.08, sim=SimSettings(duration=0.1))
    _, meta, _ = scene.make_physics_sample("napkin", 1, cfg)
    dt = SimSettings().timestep
    assert steps == [dt, dt / 4] and meta["generator"]["sim"]["retried"] is True


@needs_mujoco
def test_a_settled_cloth_stops_early_and_not_before_min_settle():
    from clothgrasp_ros.synth.physics.mesh import build_mesh
    from clothgrasp_ros.synth.physics.patterns import make_pattern
    from clothgrasp_ros.synth.physics.sim import SimSettings, simulate

    mesh = build_mesh(make_pattern("napkin", np.random.default_rng(0)), 0.08)
    start = mesh.verts + [0.0, 0.0, 0.003]  # flat, just above the table: nothing to do
    vel = np.zeros_like(start)
    st = SimSettings(duration=2.0, min_settle=0.4)
    v, info = simulate(mesh, "napkin", start, vel, None, st)
    assert info["settled"] and info["steps"] * st.timestep < 0.6
    assert info["steps"] * st.timestep >= 0.4
    # without the test it runs the whole duration; the early stop only cuts the run short
    full = SimSettings(duration=2.0, settle_window=0.0)
    v_full, info_full = simulate(mesh, "napkin", start, vel, None, full)
    assert not info_full["settled"] and info_full["steps"] == int(np.ceil(2.0 / full.timestep))
    assert np.abs(v - v_full).max() < 0.005


@needs_mujoco
def test_samples_of_another_engine_version_are_not_kept(dataset, monkeypatch):
    from clothgrasp_ros.synth.physics import scene
    from clothgrasp_ros.synth.physics.dataset import is_complete
    from clothgrasp_ros.synth.physics.sim import SimSettings

    cfg = scene.PhysicsConfig(spacing=0.06, sim=SimSettings(duration=0.6))
    seed = load_sample(dataset / "synth_000000.pcd").meta["generator"]["seed"]
    assert is_complete(dataset, "synth_000000", seed, cfg)
    monkeypatch.setattr(scene, "ENGINE_VERSION", scene.ENGINE_VERSION + 1)
    assert not is_complete(dataset, "synth_000000", seed, cfg)


def test_collar_band_is_a_closed_ring_that_stands():
    from clothgrasp_ros.synth.physics.mesh import LAYER_CODES, PART_CODES, build_mesh
    from clothgrasp_ros.synth.physics.patterns import make_pattern

    pat = make_pattern("shirt", np.random.default_rng(3))
    m = build_mesh(pat, 0.06)
    collar = m.tri_layer == LAYER_CODES["collar"]
    assert set(np.unique(m.tri_part[collar])) == {
        PART_CODES[f"collar_{a}_{b}"] for a in ("stand", "fall") for b in ("front", "back")
    }
    # off the collar: the body, and the hems and cuffs (the triangles that touch one)
    hems = {PART_CODES["hem_front"], PART_CODES["hem_back"]}
    assert set(np.unique(m.tri_part[~collar])) == {PART_CODES["body"]} | hems
    on_hem = m.hem_dist[m.tris].min(1) < 0.02
    np.testing.assert_array_equal(np.isin(m.tri_part, list(hems)), on_hem & ~collar)
    # closed: every edge of the band's outer rim is used by one triangle and the rim is a loop
    t = m.tris[collar]
    edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), 1)
    e, uses = np.unique(edges, axis=0, return_counts=True)
    rim = e[uses == 1]
    _, deg = np.unique(rim, return_counts=True)
    assert (deg == 2).all()  # boundary loops only: no open end at a shoulder
    p = m.verts[t]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    assert area.min() > 1e-6  # no sliver (they made the bending diverge)
    # it stands: the band rises by its stand's height (to a row, 1 cm) over the neckline
    rise = m.verts[np.unique(t), 2].max() - m.verts[np.unique(m.tris[~collar]), 2].max()
    assert pat.collar * pat.collar_stand - 0.011 < rise <= pat.collar * pat.collar_stand
    # the grasp points are on the body, not on the collar unrolled over the shoulders
    assert (m.tri_layer[np.any(np.isin(m.tris, m.grasp), 1)] != LAYER_CODES["collar"]).all()


@needs_mujoco
def test_collar_is_stiff_and_still_stands_after_settling():
    import mujoco

    from clothgrasp_ros.synth.physics.mesh import build_mesh
    from clothgrasp_ros.synth.physics.patterns import make_pattern
    from clothgrasp_ros.synth.physics.sim import SimSettings, _mjcf, simulate

    m = build_mesh(make_pattern("shirt", np.random.default_rng(0)), 0.06, 0.0065)
    st = SimSettings(duration=0.6)
    model = mujoco.MjModel.from_xml_string(_mjcf(m, st, st.timestep, 0.2))
    assert model.nflex == 7  # the cloth, the collar's four bending flexes, the hems' two
    assert np.abs(model.flex_bending).sum() > 0
    soft = SimSettings(duration=0.6, collar_young=0.0, hem_young=0.0)
    assert mujoco.MjModel.from_xml_string(_mjcf(m, soft, st.timestep, 0.2)).nflex == 1
    # the waistband of pants, the rib neck of a t-shirt and the hems: one stiff flex per layer
    for kind in ("pants", "tshirt"):
        k = build_mesh(make_pattern(kind, np.random.default_rng(1)), 0.06, 0.0065)
        assert mujoco.MjModel.from_xml_string(_mjcf(k, st, st.timestep, 0.2)).nflex == 5, kind
        no_hem = SimSettings(hem_young=0.0)
        assert mujoco.MjModel.from_xml_string(_mjcf(k, no_hem, 0.008, 0.2)).nflex == 3, kind
    v, info = simulate(m, "shirt", m.verts + [0, 0, 0.003], np.zeros_like(m.verts), None, st)
    collar = np.unique(m.tris[m.tri_part > 0])
    assert np.percentile(v[collar, 2], 90) > 0.018  # lying flat, the band stands 2 cm high


@needs_mujoco
def test_stiff_parts_mujoco_cannot_bend_together_go_soft_one_by_one(monkeypatch):
    import mujoco

    from clothgrasp_ros.synth.generator import sample_seed
    from clothgrasp_ros.synth.physics import sim, stiff
    from clothgrasp_ros.synth.physics.mesh import build_mesh
    from clothgrasp_ros.synth.physics.patterns import make_pattern

    # sample 320 of seed 2026 (pants): with its slivers in the bending flexes (as before engine
    # version 7), MuJoCo refuses its two waistband flexes together and builds each alone
    st = sim.SimSettings()
    rng = np.random.default_rng(int(sample_seed(2026, 320)))
    m = build_mesh(make_pattern("pants", rng), 0.04, 2.0 * st.radius + 0.0015)
    model, soft = sim._compile(mujoco, m, st, st.timestep, 0.3)
    assert soft == [] and model.nflex == 5  # the slivers left out: it builds whole
    monkeypatch.setattr(stiff, "MIN_STIFF_AREA", 0.0)
    with pytest.raises(ValueError, match="rank-deficient"):
        mujoco.MjModel.from_xml_string(sim._mjcf(m, st, st.timestep, 0.3))
    model, soft = sim._compile(mujoco, m, st, st.timestep, 0.3)
    # the cloth, the back band, the hems' two
    assert soft == ["waistband_front"] and model.nflex == 4


@needs_mujoco
def test_part_labels_follow_the_hit_triangles(dataset):
    from clothgrasp_ros.synth.physics.parts import PART_LABELS, load_parts

    shirt = load_sample(dataset / "synth_000000.pcd")
    parts = load_parts(dataset, "synth_000000")
    assert parts.shape == shirt.mask.shape and parts.dtype == np.uint8
    assert np.array_equal(parts > 0, shirt.mask)  # every garment pixel has a part, no other
    assert shirt.meta["generator"]["part_labels"] == {str(k): v for k, v in PART_LABELS.items()}
    code = {v: k for k, v in PART_LABELS.items()}
    assert (parts == code["collar"]).sum() > 100
    # the collar is key part: its pixels lie in the key part's outline
    poly = np.round(np.array(shirt.meta["keypart"]["polygon_uv"]) * 16).astype(np.int32)
    img = np.zeros(parts.shape, np.uint8)
    cv2.fillPoly(img, [poly.reshape(-1, 1, 2)], 1, shift=4)
    collar = parts == code["collar"]
    assert (collar & (img > 0)).sum() > 0.5 * collar.sum()
    towel = load_parts(dataset, "synth_000001")
    assert set(np.unique(towel)) <= {code["none"], code["body"]}
    assert load_parts(dataset, "no_such_sample") is None


@needs_mujoco
def test_scene_function_is_the_dataset_sample(dataset, tmp_path):
    from clothgrasp_ros.synth.garments import GARMENT_CLASSES
    from clothgrasp_ros.synth.physics import PhysicsConfig
    from clothgrasp_ros.synth.physics.dataset import physics_scene, write_scene
    from clothgrasp_ros.synth.physics.sim import SimSettings

    cfg = PhysicsConfig(spacing=0.06, sim=SimSettings(duration=0.6))
    scene = physics_scene(2, 1, GARMENT_CLASSES, 0.5, 0.0, cfg)  # the towel: fast
    assert write_scene(tmp_path, scene) == "synth_000001"
    for f in sorted(os.listdir(tmp_path)):
        assert filecmp.cmp(dataset / f, tmp_path / f, shallow=False), f
    assert len(os.listdir(tmp_path)) == 4
    with pytest.raises(ValueError, match="index"):
        physics_scene(2, -1, config=cfg)


def test_plan_of_a_prefix_is_the_prefix_of_the_plan():
    from clothgrasp_ros.synth.plan import sample_plan

    full = sample_plan(50, textiles=0.15, hidden=0.1)
    assert [sample_plan(i + 1, textiles=0.15, hidden=0.1)[i] for i in range(50)] == full


def test_part_image_codes_per_hit_triangle():
    from clothgrasp_ros.synth.physics.mesh import LAYER_CODES, build_mesh, subdivide
    from clothgrasp_ros.synth.physics.parts import PART_LABELS, part_image
    from clothgrasp_ros.synth.physics.patterns import make_pattern
    from clothgrasp_ros.synth.physics.raycast import CLOTH, TABLE, Hits

    pat = make_pattern("shirt", np.random.default_rng(1))
    m = subdivide(build_mesh(pat, 0.06))
    hw, y0, y1 = pat.placket
    centre = np.einsum("tkd->td", m.rest_xy[m.tris]) / 3.0
    front = m.tri_layer == LAYER_CODES["front"]
    placket = np.flatnonzero(
        front & (np.abs(centre[:, 0]) < hw) & (centre[:, 1] > y0) & (centre[:, 1] < y1)
    )
    body = np.flatnonzero(front & (centre[:, 1] > y1 + 0.1) & (m.hem_dist[m.tris].min(1) > 0.05))
    collar = np.flatnonzero(m.tri_layer == LAYER_CODES["collar"])
    hem = np.flatnonzero(front & (m.hem_dist[m.tris].mean(1) < 0.015))
    tri = np.array([[placket[0], body[0], collar[0], hem[0], -1]])
    geo = np.where(tri >= 0, CLOTH, TABLE)
    hits = Hits(
        depth=np.ones(tri.shape, np.float32),
        geometry=geo,
        triangle=tri,
        bary=np.full(tri.shape + (3,), 1 / 3, np.float32),
        points=np.zeros(tri.shape + (3,), np.float32),
    )
    names = [PART_LABELS[int(c)] for c in part_image("shirt", m, hits, pat)[0]]
    assert names == ["placket", "body", "collar", "hem", "none"]
    assert [PART_LABELS[int(c)] for c in part_image("towel", m, hits, pat)[0]] == [
        "body",
        "body",
        "body",
        "body",
        "none",
    ]


def test_tables_light_or_dark_under_a_matching_cloth():
    from clothgrasp_ros.synth.physics.tables import (
        MATCH_SHARE,
        TABLE_KINDS,
        draw_table,
        table_colour,
    )

    rng = np.random.default_rng(0)
    draws = [draw_table(rng, np.array([0.1, 0.1, 0.1])) for _ in range(400)]
    matched = [d for d in draws if d["matched"]]
    assert abs(len(matched) / 400 - MATCH_SHARE) < 0.06
    assert {d["kind"] for d in matched} == {"dark"}  # dark on dark
    light = [draw_table(rng, np.array([0.9, 0.9, 0.88])) for _ in range(200)]
    assert {d["kind"] for d in light if d["matched"]} == {"white"}
    assert {d["kind"] for d in draws} == set(TABLE_KINDS)
    pts = np.random.default_rng(1).uniform(-0.5, 0.5, (40, 50, 3)).astype(np.float32)
    wood = next(d for d in draws if d["kind"] == "wood")
    img = table_colour(wood, pts, np.random.default_rng(2))
    assert img.shape == (40, 50, 3) and img.dtype == np.float32
    assert 0.01 < img.mean(-1).std() / img.mean() < 0.06  # a visible grain, not a stripe pattern


@needs_mujoco
def test_a_start_that_diverges_at_any_step_goes_soft(monkeypatch):
    from clothgrasp_ros.synth.physics import scene
    from clothgrasp_ros.synth.physics.sim import SimulationDiverged

    real, seen = scene.simulate, []

    def stiff_diverges(mesh, kind, start, vel, grip, settings, pose):
        seen.append((settings.timestep, settings.waistband_young))
        if settings.waistband_young > 0:
            raise SimulationDiverged("test")
        return real(mesh, kind, start, vel, grip, settings, pose)

    monkeypatch.setattr(scene, "simulate", stiff_diverges)
    cfg = scene.PhysicsConfig(spacing=0.08, sim=scene.SimSettings(duration=0.1))
    _, meta, _ = scene.make_physics_sample("pants", 1, cfg)
    dt = cfg.sim.timestep
    assert [s[0] for s in seen] == [dt, dt / 4, dt] and seen[-1][1] == 0.0
    assert meta["generator"]["sim"]["soft"] is True


@needs_mujoco
def test_a_blown_up_simulation_raises_and_mujoco_prints_nothing(capfd):
    # MuJoCo resets a simulation whose velocity passes 1e10 to its rest state and goes on: that
    # returned a flat cloth as if settled. It is a divergence, and MuJoCo's own warning text goes
    # to the logger, not to stderr.
    from clothgrasp_ros.synth.physics.mesh import build_mesh
    from clothgrasp_ros.synth.physics.patterns import make_pattern
    from clothgrasp_ros.synth.physics.sim import SimSettings, SimulationDiverged, simulate

    mesh = build_mesh(make_pattern("napkin", np.random.default_rng(0)), 0.08)
    start = mesh.verts + [0.0, 0.0, 0.003]
    vel = np.zeros_like(start)
    vel[0] = [1e12, 0.0, 0.0]
    with pytest.raises(SimulationDiverged, match="diverged"):
        simulate(mesh, "napkin", start, vel, None, SimSettings(duration=0.2))
    assert "WARNING" not in capfd.readouterr().err
    # and the handler is put back: the next simulation of a sane start runs as before
    v, info = simulate(
        mesh, "napkin", start, np.zeros_like(start), None, SimSettings(duration=0.2)
    )
    assert np.isfinite(v).all() and info["steps"] > 0
