"""Degenerate but valid scenes: a clean "no detection" (label None + reason) or a detection, never an exception.

The scenes are rendered with the synthetic generator's ray caster
(``clothgrasp_ros.synth.render``) so camera height, tilt and garment placement
are exact: an empty table, an all-NaN frame, a garment cut by the image
border, two garments, a garment 2 m away, a camera tilted 30 degrees, plus
hand-made clouds (unorganized, tiny, constant depth, all-equal points, zeros,
Inf).  Each goes through ``GraspDetector().detect`` and its JSON must be
strict JSON (no NaN); a few go through ``clothgrasp detect`` as PCD files.
The README's "Robustness" table lists what each scene gives.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from clothgrasp_ros.io.pcd import write_pcd
from clothgrasp_ros.perception.pipeline import GraspDetector
from clothgrasp_ros.synth.garments import make_garment
from clothgrasp_ros.synth.relief import add_crumpling, add_wrinkles
from clothgrasp_ros.synth.render import Scene, _rot_axis, render
from clothgrasp_ros.types import CameraIntrinsics, OrganizedCloud

CAM = CameraIntrinsics()
LABELS = {None, "neck_shirt", "neck_tshirt", "waist"}


def _garment(cls, seed):
    rng = np.random.default_rng(seed)
    g = make_garment(cls, rng, 0.002)
    add_crumpling(g, rng, 0.006)
    add_wrinkles(g, rng, "medium")
    return g


def _scene(g, height=1.0, tilt_deg=0.0, shift=(0.0, 0.0), theta=0.3, azimuth=0.0):
    """Camera ``height`` m over the table, tilted about the axis at ``azimuth``; garment centroid ``shift`` m
    (table frame) from where the optical axis meets the table."""
    R_base = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    R_tc = _rot_axis([np.cos(azimuth), np.sin(azimuth), 0.0], np.radians(tilt_deg)) @ R_base
    c_t = np.array([0.0, 0.0, height])
    axis = R_tc @ np.array([0.0, 0.0, 1.0])
    hit = c_t + axis * (-height / axis[2])
    rows, cols = np.nonzero(g.cloth)
    g_xy = g.canvas.to_metres(np.stack([cols, rows], 1)).mean(0)
    return Scene(CAM, R_tc, c_t, theta, hit[:2] + np.asarray(shift), g_xy, float(tilt_deg))


def _cloud(depth, noise_seed=0):
    rng = np.random.default_rng(noise_seed)
    depth = depth + rng.normal(0, 0.0005, depth.shape).astype(np.float32)  # a little sensor noise
    u, v = np.meshgrid(np.arange(CAM.width), np.arange(CAM.height))
    return OrganizedCloud(
        xyz=CAM.backproject(u, v, depth), rgb=np.full((CAM.height, CAM.width, 3), 128, np.uint8)
    )


def _render(cls, seed, **kw):
    g = _garment(cls, seed)
    return render(_scene(g, **kw), g).depth


def _plane(height=1.0, tilt_deg=10.0):
    """Depth of an empty table: the render of a garment placed far outside the view."""
    g = _garment("tshirt", 0)
    return render(_scene(g, height=height, tilt_deg=tilt_deg, shift=(5.0, 5.0)), g).depth


def scene_empty_table():
    return _cloud(_plane())


def scene_all_nan():
    return OrganizedCloud(xyz=np.full((CAM.height, CAM.width, 3), np.nan, np.float32))


def scene_border():
    # centroid 0.3 m off the axis at 0.8 m: the garment runs over the image's right edge
    return _cloud(_render("shirt", 1, height=0.8, shift=(0.3, 0.0)))


def scene_two_garments():
    a = _render("tshirt", 2, height=1.2, shift=(-0.2, 0.0))
    b = _render("pants", 3, height=1.2, shift=(0.25, 0.05), theta=1.2)
    return _cloud(np.minimum(a, b))  # the nearer surface per pixel


def scene_far():
    return _cloud(_render("tshirt", 4, height=2.0))


def scene_tilted():
    return _cloud(_render("pants", 5, height=1.0, tilt_deg=30.0, azimuth=0.7))


def scene_unorganized():
    c = _cloud(_render("tshirt", 6))
    return OrganizedCloud(xyz=c.xyz.reshape(1, -1, 3), rgb=c.rgb.reshape(1, -1, 3))


def scene_tiny():
    return OrganizedCloud(xyz=_cloud(_render("tshirt", 6)).xyz[200:210, 300:310].copy())


def scene_constant_depth():
    """A fronto-parallel wall at exactly 1 m (no noise): every pixel has z = 1."""
    u, v = np.meshgrid(np.arange(CAM.width), np.arange(CAM.height))
    return OrganizedCloud(xyz=CAM.backproject(u, v, np.full((CAM.height, CAM.width), 1.0)))


def scene_all_equal():
    return OrganizedCloud(
        xyz=np.broadcast_to(np.float32([0.1, -0.05, 1.0]), (CAM.height, CAM.width, 3)).copy()
    )


def scene_zeros():
    return OrganizedCloud(xyz=np.zeros((CAM.height, CAM.width, 3), np.float32))


def scene_inf():
    c = _cloud(_render("tshirt", 7))
    xyz = c.xyz.copy()
    rng = np.random.default_rng(0)
    xyz[rng.random(xyz.shape[:2]) < 0.05] = np.inf
    xyz[rng.random(xyz.shape[:2]) < 0.02, 2] = -np.inf
    return OrganizedCloud(xyz=xyz, rgb=c.rgb)


def scene_all_inf():
    return OrganizedCloud(xyz=np.full((CAM.height, CAM.width, 3), np.inf, np.float32))


def scene_few_points():
    xyz = np.full((CAM.height, CAM.width, 3), np.nan, np.float32)
    xyz[240:243, 320:323] = [0.0, 0.0, 1.0]
    return OrganizedCloud(xyz=xyz)


def scene_behind_camera():
    c = _cloud(_plane())
    return OrganizedCloud(xyz=-c.xyz)


def scene_huge_values():
    """Finite but absurd coordinates (1e20 m, random bytes in a message) on a garment scene."""
    xyz = _cloud(_render("tshirt", 8)).xyz.copy()
    rng = np.random.default_rng(8)
    xyz[rng.random(xyz.shape[:2]) < 0.03] = 1e20
    xyz[rng.random(xyz.shape[:2]) < 0.01, 0] = -3e38
    return OrganizedCloud(xyz=xyz)


def scene_millimetres():
    """The same scene in millimetres instead of metres: every point is beyond MAX_RANGE_M."""
    return OrganizedCloud(xyz=_cloud(_render("tshirt", 8)).xyz * 1000)


SCENES = {
    "empty_table": scene_empty_table,
    "all_nan": scene_all_nan,
    "border": scene_border,
    "two_garments": scene_two_garments,
    "far_2m": scene_far,
    "tilted_30deg": scene_tilted,
    "unorganized": scene_unorganized,
    "tiny_10x10": scene_tiny,
    "constant_depth": scene_constant_depth,
    "all_equal_points": scene_all_equal,
    "zeros": scene_zeros,
    "inf_values": scene_inf,
    "all_inf": scene_all_inf,
    "few_points": scene_few_points,
    "behind_camera": scene_behind_camera,
    "huge_values": scene_huge_values,
    "millimetres": scene_millimetres,
}
#: Scenes where the answer must be "no detection" (nothing there to detect), with
#: the reason's key words.
NOTHING = {
    "empty_table": "garment",
    "all_nan": "valid",
    "unorganized": "organized",
    "tiny_10x10": "small",
    "constant_depth": "garment",
    "all_equal_points": "garment",
    "zeros": "",
    "all_inf": "valid",
    "few_points": "",
    "behind_camera": "",
    "millimetres": "millimetres",
}


@pytest.fixture(scope="module")
def detector():
    return GraspDetector()


def check_detection(det, cloud):
    assert det.label in LABELS
    out = det.to_json_dict()
    json.dumps(out, allow_nan=False)  # strict JSON: no NaN / Infinity anywhere
    if det.label is None:
        assert det.reason, "no detection without a reason"
        assert out["grasp_points"] == []
    else:
        assert det.grasp.rc.shape[0] in (0, 2)
        assert np.isfinite(det.grasp.xyz).all() and np.isfinite(det.grasp.normals).all()
        h, w = cloud.shape
        assert ((det.grasp.rc >= 0) & (det.grasp.rc < [h, w])).all()
        assert det.keypart.mask.shape == cloud.shape
    return out


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("name", sorted(SCENES))
def test_degenerate_scene(detector, name):
    cloud = SCENES[name]()
    det = detector.detect(cloud)
    out = check_detection(det, cloud)
    if name in NOTHING:
        assert det.label is None, (name, det.label)
        assert NOTHING[name] in det.reason, det.reason
    print(name, out["label"], out.get("reason"))


def test_scenes_are_what_they_claim():
    """The renders hold what their names say (so the test above tests something)."""
    table = scene_empty_table()
    assert table.valid.all()
    border = scene_border()
    assert (
        np.nanmin(border.depth[:, -5:]) < np.nanmax(border.depth) - 0.01
    )  # cloth at the right edge
    far = scene_far()
    assert 1.9 < np.nanmedian(far.depth) < 2.1
    tilted = scene_tilted()
    # a 30 degree table: depth changes by tan(30 deg) * pixel footprint across the image
    rows = np.nanmedian(tilted.depth, axis=1)
    cols = np.nanmedian(tilted.depth, axis=0)
    assert max(np.ptp(rows), np.ptp(cols)) > 0.3
    two = scene_two_garments()
    above = two.depth < np.nanmax(two.depth) - 0.01
    from scipy import ndimage

    _, n = ndimage.label(above)
    assert n >= 2


@pytest.mark.parametrize(
    "name", ["all_nan", "two_garments", "tiny_10x10", "unorganized", "inf_values"]
)
def test_degenerate_scene_through_cli(tmp_path, capsys, name):
    from clothgrasp_ros import cli

    path = tmp_path / f"{name}.pcd"
    write_pcd(path, SCENES[name](), encoding="binary_compressed")
    capsys.readouterr()
    rc = cli.main(["detect", "--json", str(path)])
    out, err = capsys.readouterr()
    assert rc == 0 and err == "", err
    res = json.loads(out)
    assert res["file"] == str(path) and res["label"] in LABELS
    if res["label"] is None:
        assert res["reason"]


def test_inf_points_are_never_garment():
    """height_above_plane is NaN at points with an inf coordinate, so segment_garment never keeps them."""
    from clothgrasp_ros.perception.scene.segmentation import height_above_plane, segment_garment

    xyz = np.array(
        [
            [
                [0.0, 0.0, 1.0],
                [0.0, 0.0, -np.inf],
                [np.inf, 0.0, 1.0],
                [0.0, np.nan, 1.0],
                [np.inf, -np.inf, np.inf],
            ]
        ],
        np.float32,
    )
    h = height_above_plane(xyz, [0.0, 0.0, -1.0, 1.0])  # the plane z = 1, normal toward the camera
    assert h[0, 0] == 0.0 and np.isnan(h[0, 1:]).all()
    table = scene_empty_table().xyz.copy()
    table[100:140, 200:260, 2] = -np.inf  # a block of bad readings on an empty table is no garment
    table[300:340, 400:460, 0] = np.inf
    assert not segment_garment(table).any()


def test_sanitize_cloud_and_mask_shape(detector):
    from clothgrasp_ros.perception.scene.cloud_check import MAX_RANGE_M, sanitize_cloud

    cloud = scene_huge_values()
    clean = sanitize_cloud(cloud)
    far = (np.abs(cloud.xyz) > MAX_RANGE_M).any(2)
    assert far.any() and not clean.valid[far].any()
    assert np.array_equal(clean.xyz[~far], cloud.xyz[~far], equal_nan=True)
    ok = scene_empty_table()
    assert sanitize_cloud(ok) is ok  # nothing to change: no copy
    with pytest.raises(ValueError, match="garment_mask"):
        detector.detect(ok, garment_mask=np.ones((10, 10), bool))


def test_region_of_outliers_metres_apart_has_no_descriptor():
    """A region whose points spread over tens of metres gives None, not the voxel grid's overflow error."""
    from clothgrasp_ros.perception.keypart.paper.descriptor import region_descriptor

    rng = np.random.default_rng(0)
    xyz = rng.uniform(-0.05, 0.05, (40, 40, 3)).astype(np.float32) + np.float32([0, 0, 1])
    xyz[::5, ::5] = rng.uniform(-50, 50, (8, 8, 3))
    assert region_descriptor(xyz, np.ones((40, 40), bool)) is None


def test_random_bytes_inside_a_scene(detector):
    """Garment scenes where 4-14 % of the points are random float32 bit patterns: no exception."""
    rng = np.random.default_rng(5)
    base = _cloud(_render("tshirt", 9)).xyz
    for frac in (0.04, 0.1, 0.14):
        xyz = base.copy()
        m = rng.random(xyz.shape[:2]) < frac
        xyz[m] = rng.integers(0, 256, (int(m.sum()), 12), dtype=np.uint8).view(np.float32)
        check_detection(detector.detect(OrganizedCloud(xyz=xyz)), OrganizedCloud(xyz=xyz))
    noise = rng.integers(0, 256, (120, 160, 12), dtype=np.uint8).view(np.float32).copy()
    check_detection(detector.detect(OrganizedCloud(xyz=noise)), OrganizedCloud(xyz=noise))
