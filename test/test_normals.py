"""Image-space normals: exact on planes, radial on a sphere, orientation, NaN handling.

Against Open3D (``estimate_normals(KDTreeSearchParamKNN(30))`` oriented to the
camera) on real 640 x 480 frames, defaults (smoothing 2, step 2): median
angular difference 4.6 deg (polo01_1_fold) and 4.7 deg (s2_polo01_2_fold),
90th percentile 10 deg; ours ~6-10 ms against Open3D 0.5-0.9 s (2-core machine).
"""

import numpy as np
import pytest

from clothgrasp_ros import OrganizedCloud
from clothgrasp_ros.io.pcd import read_pcd
from clothgrasp_ros.perception.scene.normals import estimate_normals
from clothgrasp_ros.types import CameraIntrinsics

CAM = CameraIntrinsics(fx=525, fy=525, cx=31.5, cy=23.5, width=64, height=48)


def _rays(cam):
    v, u = np.mgrid[: cam.height, : cam.width].astype(np.float64)
    return np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], axis=-1)


def render_plane(normal, d, cam=CAM):
    """Organized cloud of the plane n . p + d = 0 seen by the pinhole camera."""
    rays = _rays(cam)
    t = -d / (rays @ np.asarray(normal, float))
    return (rays * t[..., None]).astype(np.float32)


def render_sphere(center, radius, cam=CAM):
    rays = _rays(cam)
    c = np.asarray(center, float)
    a = (rays**2).sum(-1)
    b = -2 * rays @ c
    cc = c @ c - radius**2
    disc = b**2 - 4 * a * cc
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    p = rays * t[..., None]
    p[disc < 0] = np.nan
    return p.astype(np.float32)


@pytest.mark.parametrize("normal", [(0, 0, -1), (0.3, -0.2, -1), (-0.5, 0.4, -0.8)])
def test_plane_exact(normal):
    n = np.asarray(normal, float)
    n /= np.linalg.norm(n)
    xyz = render_plane(n, 1.0 * abs(n[2]))  # passes near z = 1 m
    xyz[10:14, 20:25] = np.nan  # a hole: neighbours still fine where defined
    out = estimate_normals(xyz)
    ok = np.isfinite(out).all(axis=2)
    assert ok.mean() > 0.7
    # towards the camera: n . p < 0; the plane's own normal n has n . p = -d < 0
    np.testing.assert_allclose(
        out[ok], np.broadcast_to(n, out[ok].shape).astype(np.float32), atol=2e-4
    )
    assert out.dtype == np.float32


def test_orientation_towards_camera_even_when_plane_normal_given_away():
    xyz = render_plane((0.2, 0.1, 1.0), -1.0)  # same plane family, normal pointing away
    out = estimate_normals(xyz)
    ok = np.isfinite(out).all(axis=2)
    assert ((out[ok] * xyz[ok]).sum(axis=1) < 0).all()
    np.testing.assert_allclose(np.linalg.norm(out[ok], axis=1), 1.0, atol=1e-6)


def test_sphere_radial():
    """Tolerance: median 0.5 deg, max 3 deg at pixels 4 px inside the silhouette."""
    c = np.array([0.0, 0.0, 0.8])
    xyz = render_sphere(c, 0.03)
    out = estimate_normals(xyz, smoothing=1, step=1)
    inside = np.isfinite(xyz).all(axis=2)
    import cv2

    core = cv2.erode(inside.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    assert core.sum() > 100
    expect = (xyz[core] - c) / np.linalg.norm(xyz[core] - c, axis=1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip((out[core] * expect).sum(1), -1, 1)))
    assert np.isfinite(ang).all()
    assert np.median(ang) < 0.5 and ang.max() < 3.0


def test_nan_handling():
    xyz = render_plane((0, 0, -1), 1.0)
    xyz[20, 30] = np.nan
    xyz[5, 5, 0] = np.nan  # one coordinate is enough to be invalid
    out = estimate_normals(xyz, smoothing=1, step=2)
    assert np.isnan(out[20, 30]).all() and np.isnan(out[5, 5]).all()
    # the centre pixels whose difference points are invalid: (20, 28), (20, 32), (18, 30), (22, 30)
    for rc in [(20, 28), (20, 32), (18, 30), (22, 30)]:
        assert np.isnan(out[rc]).all()
    # border within step
    assert np.isnan(out[:2]).all() and np.isnan(out[:, -2:]).all()
    assert np.isfinite(out[10, 10]).all()
    # all NaN
    assert np.isnan(estimate_normals(np.full((8, 9, 3), np.nan, np.float32))).all()
    # NaN is the same in all three components
    nanmask = np.isnan(out)
    assert (nanmask.all(axis=2) == nanmask.any(axis=2)).all()


def test_depth_discontinuity():
    xyz = render_plane((0, 0, -1), 1.0)
    xyz[:, 32:] *= 1.2  # a step of 20 cm at column 32
    out = estimate_normals(xyz, smoothing=1, step=2, max_depth_step=0.01)
    assert np.isnan(out[10:40, 30:34]).all()
    assert np.isfinite(out[10:40, 10:28]).all() and np.isfinite(out[10:40, 38:60]).all()


def test_accepts_cloud_and_checks():
    xyz = render_plane((0, 0, -1), 1.0)
    np.testing.assert_array_equal(estimate_normals(OrganizedCloud(xyz)), estimate_normals(xyz))
    with pytest.raises(ValueError, match="xyz"):
        estimate_normals(np.zeros((4, 4)))
    with pytest.raises(TypeError, match="xyz"):
        estimate_normals(np.zeros((4, 4, 3), int))
    with pytest.raises(ValueError, match="smoothing"):
        estimate_normals(xyz, smoothing=-1)
    with pytest.raises(ValueError, match="step"):
        estimate_normals(xyz, step=0)
    with pytest.raises(ValueError, match="max_depth_step"):
        estimate_normals(xyz, max_depth_step=0)
    with pytest.raises(ValueError, match="min_valid_fraction"):
        estimate_normals(xyz, min_valid_fraction=0)


@pytest.mark.realdata
def test_real_frame_against_open3d(realdata):
    import open3d as o3d

    cloud = read_pcd(realdata[2])
    out = estimate_normals(cloud.xyz)
    v = cloud.valid
    pts = cloud.xyz[v].astype(np.float64)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(30))
    pc.orient_normals_towards_camera_location(np.zeros(3))
    ref = np.asarray(pc.normals)
    n = out[v]
    ok = np.isfinite(n).all(axis=1)
    assert ok.mean() > 0.95
    ang = np.degrees(np.arccos(np.clip((n[ok] * ref[ok]).sum(1), -1, 1)))
    assert np.median(ang) < 6.0  # measured 4.6
    assert ((n[ok] * pts[ok]).sum(1) < 0).all()


def _box(mask):
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    return rows[0], rows[-1] + 1, cols[0], cols[-1] + 1


@pytest.mark.parametrize("smoothing, step", [(2, 2), (0, 1), (3, 1)])
def test_within_equals_the_full_frame_in_the_box(smoothing, step):
    rng = np.random.default_rng(smoothing * 10 + step)
    xyz = render_sphere((0.01, -0.02, 0.5), 0.2)
    xyz = xyz + rng.normal(scale=1e-3, size=xyz.shape).astype(np.float32)
    xyz[rng.random(xyz.shape[:2]) < 0.1] = np.nan
    full = estimate_normals(xyz, smoothing=smoothing, step=step)
    for box in [
        (10, 30, 15, 40),
        (0, 12, 0, 9),
        (40, 48, 50, 64),
        (0, 48, 0, 64),
        (20, 21, 33, 34),
    ]:
        within = np.zeros(xyz.shape[:2], bool)
        r0, r1, c0, c1 = box
        within[r0:r1, c0:c1] = rng.random((r1 - r0, c1 - c0)) < 0.5
        within[r0, c0] = within[r1 - 1, c1 - 1] = True  # the box is exactly this one
        out = estimate_normals(xyz, smoothing=smoothing, step=step, within=within)
        b0, b1, a0, a1 = _box(within)
        inside = np.zeros_like(within)
        inside[b0:b1, a0:a1] = True
        np.testing.assert_array_equal(out[inside].view(np.uint32), full[inside].view(np.uint32))
        assert np.isnan(out[~inside]).all()
    assert np.isnan(estimate_normals(xyz, within=np.zeros(xyz.shape[:2], bool))).all()
    with pytest.raises(ValueError, match="within must have shape"):
        estimate_normals(xyz, within=np.ones((3, 3), bool))


@pytest.mark.realdata
def test_within_the_garment_box_on_real_frames(realdata):
    from clothgrasp_ros.perception.scene.segmentation import segment_garment

    for path in realdata[::4]:
        cloud = read_pcd(path)
        garment = segment_garment(cloud)
        if not garment.any():
            continue
        full = estimate_normals(cloud.xyz)
        out = estimate_normals(cloud.xyz, within=garment)
        np.testing.assert_array_equal(
            out[garment].view(np.uint32), full[garment].view(np.uint32), err_msg=str(path)
        )
