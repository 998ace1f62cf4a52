"""Fold lines and folded starting poses of the physics engine (``synth/physics/folds.py``).

Pure geometry (no simulation) but for one scene: the folds are isometries, a
laundry fold leaves the key part in view, a towel folded in half covers half
its area.
"""

import numpy as np
import pytest

from clothgrasp_ros.synth.physics.folds import LAUNDRY_KINDS, laundry_lines, rod_fold
from clothgrasp_ros.synth.physics.mesh import build_mesh
from clothgrasp_ros.synth.physics.patterns import make_pattern
from clothgrasp_ros.synth.physics.sim import POSES, start_pose

try:
    import mujoco  # noqa: F401

    HAVE_MUJOCO = True
except ImportError:
    HAVE_MUJOCO = False


def _mesh(kind, seed):
    pattern = make_pattern(kind, np.random.default_rng(seed))
    return build_mesh(pattern, 0.03), pattern


def _edge_lengths(mesh, v):
    e = np.concatenate([mesh.tris[:, [0, 1]], mesh.tris[:, [1, 2]], mesh.tris[:, [2, 0]]])
    return np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)


def test_rod_fold_hand_built():
    # A point 0.1 m beyond the line x = 0 at z = 0, the rod 0.01 above it: a half turn of
    # radius 0.01 (arc pi * 0.01), then flat for the rest, 0.1 - pi * 0.01, back across.
    p = np.array([[0.1, 0.0, 0.0], [-0.2, 0.3, 0.0]])
    q = rod_fold(p, np.array([1.0, 0.0]), 0.0, 0.01)
    np.testing.assert_allclose(q[0], [-(0.1 - np.pi * 0.01), 0.0, 0.02], atol=1e-12)
    np.testing.assert_allclose(q[1], p[1])  # on the near side: unmoved


def _covered(mesh, v):
    """Share of the key part's vertices with a vertex of the rest of the cloth above them."""
    key = mesh.vert_key
    d = np.linalg.norm(v[key][:, None, :2] - v[~key][None, :, :2], axis=2)
    return ((d < 0.01) & (v[~key][None, :, 2] > v[key][:, None, 2] + 0.004)).any(1).mean()


@pytest.mark.parametrize("kind", LAUNDRY_KINDS)
def test_laundry_pose_is_an_isometry_that_keeps_the_key_part_in_view(kind):
    stretched, stretched_fold2 = [], []
    for seed in range(8):
        mesh, pattern = _mesh(kind, seed)
        rng = np.random.default_rng(100 + seed)
        start, vel, grip, info = start_pose(mesh, "laundry", rng, pattern=pattern)
        assert info["pose"] == "laundry" and 1 <= len(info["fold_lines"]) <= 3
        # Each layer folded around a rod, an isometry of its surface: the edges across a
        # fold's turn are shortened (their chord cuts the arc), and only those a later fold
        # turns at another radius than their ends' are stretched: none by a sheet's single
        # fold, and over the seeds no more than by two random folds (fold2).
        now, rest = _edge_lengths(mesh, start), _edge_lengths(mesh, mesh.verts)
        stretched.append(np.mean(now > 1.05 * rest))
        two, *_ = start_pose(mesh, "fold2", np.random.default_rng(100 + seed))
        stretched_fold2.append(np.mean(_edge_lengths(mesh, two) > 1.05 * rest))
        if mesh.band == 0 and len(info["fold_lines"]) == 1:
            assert np.all(now <= rest + 1e-9)
        if mesh.band == 0:
            continue
        # No fold lays cloth over the key part: its vertices with other cloth above them
        # (within 1 cm in the plane) are no more than lying flat (a neck's back band under
        # the front's shoulders). Pants laid leg over leg are not asked: the waist's half
        # lies on its other half, and a line a few degrees off the seam lays the hip's
        # cloth over the band's ends.
        if kind == "pants" and any(abs(line[0]) > 0.9 for line in info["fold_lines"]):
            continue
        assert _covered(mesh, start) <= _covered(mesh, mesh.verts) + 0.02, (kind, seed)
    assert np.mean(stretched) <= np.mean(stretched_fold2)


def test_top_folds_its_sides_between_the_neck_and_the_side_seams():
    for seed in range(10):
        mesh, pattern = _mesh("shirt", seed)
        xy = mesh.verts[:, :2]  # the collar lies elsewhere on its pattern (rest_xy)
        lines = laundry_lines(xy, mesh.vert_key, pattern, np.random.default_rng(seed))
        sides = [(n, c) for n, c in lines if abs(n[0]) > 0.9]
        assert 1 <= len(sides) <= 2 and len(lines) - len(sides) <= 1
        neck = np.abs(xy[mesh.vert_key, 0]).max()
        for n, c in sides:
            # beyond the collar, at most a little past the side seam (a short sleeve sticking
            # out sideways folded in alone), and across cloth: something turns over
            assert neck < c / abs(n[0]) < pattern.params["half_width"] + 0.05
            assert (xy @ n > c).mean() > 0.02
        for n, c in lines:
            assert not (xy[mesh.vert_key] @ n > c).any()  # nothing of the key part moves


def test_textile_folded_in_half_covers_half_its_area():
    mesh, pattern = _mesh("towel", 0)
    rng = np.random.default_rng(3)
    lines = laundry_lines(mesh.rest_xy, mesh.vert_key, pattern, rng)
    w, h = np.ptp(mesh.rest_xy, axis=0)
    v = mesh.verts.copy()
    for n, c in lines:
        v = rod_fold(v, n, c, 0.005)
    fw, fh = np.ptp(v[:, :2], axis=0)
    assert np.isclose(fw * fh, w * h / 2 ** len(lines), rtol=0.12)


def test_laundry_pose_checks_its_arguments():
    mesh, pattern = _mesh("shirt", 0)
    assert "laundry" in POSES
    with pytest.raises(ValueError, match="pattern is needed"):
        start_pose(mesh, "laundry", np.random.default_rng(0))
    pattern.kind = "sock"
    with pytest.raises(ValueError, match="pattern.kind must be one of"):
        laundry_lines(mesh.rest_xy, mesh.vert_key, pattern, np.random.default_rng(0))


@pytest.mark.skipif(not HAVE_MUJOCO, reason="MuJoCo is not installed (the 'physics' extra)")
def test_a_shirt_folded_as_laundry_settles_with_its_collar_in_view(monkeypatch):
    from clothgrasp_ros.synth.physics import scene  # beside the monkeypatch: the module's odds

    monkeypatch.setattr(scene, "POSE_ODDS", {"garment": (("laundry",), (1.0,))})
    cfg = scene.PhysicsConfig(spacing=0.05, sim=scene.SimSettings(duration=0.6))
    out = scene.make_physics_scene("shirt", 11, cfg)
    assert out["meta"]["keypart"]["visible"]
    assert out["meta"]["generator"]["pose"]["pose"] == "laundry"
    assert out["meta"]["generator"]["keypart_visible_share"] > 0.5
