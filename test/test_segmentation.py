"""Table plane (RANSAC) and garment segmentation on hand-built scenes and real frames."""

import cv2
import numpy as np
import pytest

from clothgrasp_ros import OrganizedCloud
from clothgrasp_ros.io.pcd import read_pcd
from clothgrasp_ros.perception.scene.segmentation import (
    fit_table_plane,
    height_above_plane,
    segment_garment,
)
from clothgrasp_ros.types import CameraIntrinsics

CAM = CameraIntrinsics(fx=300, fy=300, cx=79.5, cy=59.5, width=160, height=120)


def scene(tilt=(0.05, -0.08), table_z=1.0, objects=(), noise=0.0, seed=0):
    """Organized cloud of a tilted table plane with boxes of given heights on it.

    ``objects``: (r0, r1, c0, c1, height) pixel rectangles raised by ``height`` m
    towards the camera (along the table's normal).
    """
    v, u = np.mgrid[: CAM.height, : CAM.width].astype(np.float64)
    rays = np.stack([(u - CAM.cx) / CAM.fx, (v - CAM.cy) / CAM.fy, np.ones_like(u)], -1)
    n = np.array([tilt[0], tilt[1], -1.0])
    n /= np.linalg.norm(n)  # points towards the camera (negative z)
    d = table_z * -n[2]  # plane n.p + d = 0 through (0, 0, table_z); d > 0
    off = np.zeros(u.shape)
    for r0, r1, c0, c1, hgt in objects:
        off[r0:r1, c0:c1] = hgt
    # point on the plane n.p + d - off = 0 along each ray
    t = -(d - off) / (rays @ n)
    p = rays * t[..., None]
    if noise:
        p += np.random.default_rng(seed).normal(scale=noise, size=p.shape) * [0, 0, 1]
    return p.astype(np.float32), np.concatenate([n, [d]])


def test_plane_exact_and_oriented():
    xyz, truth = scene(objects=[(30, 80, 40, 120, 0.05)])
    plane, inliers = fit_table_plane(xyz, distance=0.005)
    assert plane.dtype == np.float64 and plane.shape == (4,)
    assert plane[3] > 0  # camera on the positive side
    np.testing.assert_allclose(plane, truth, atol=1e-6)
    expect = np.ones((120, 160), bool)
    expect[30:80, 40:120] = False
    np.testing.assert_array_equal(inliers, expect)


def test_plane_deterministic_and_noise():
    xyz, truth = scene(objects=[(10, 60, 10, 60, 0.03)], noise=0.002, seed=1)
    xyz[::7, ::5] = np.nan
    a, ia = fit_table_plane(OrganizedCloud(xyz), seed=3)
    b, ib = fit_table_plane(xyz, seed=3)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ia, ib)
    assert np.degrees(np.arccos(abs(a[:3] @ truth[:3]))) < 0.5
    assert abs(a[3] - truth[3]) < 2e-3
    assert not ia[::7, ::5].any()


def test_height_above_plane():
    xyz, truth = scene(objects=[(30, 80, 40, 120, 0.05)])
    xyz[0, 0] = np.nan
    h = height_above_plane(xyz, truth)
    assert h.dtype == np.float32 and np.isnan(h[0, 0])
    np.testing.assert_allclose(h[40:70, 50:110], 0.05, atol=1e-5)
    np.testing.assert_allclose(h[90:, :], 0.0, atol=1e-5)
    # the sign convention of the given plane does not matter
    np.testing.assert_array_equal(height_above_plane(xyz, -truth), h)
    with pytest.raises(ValueError, match="plane"):
        height_above_plane(xyz, [0, 0, 0, 1])


def test_segment_garment_keeps_openings_fills_dropouts():
    # a garment 3 cm high with: a neck opening showing the table (10 x 10 px),
    # a sensor dropout (NaN) of 12 x 12 px, a 2-px speckle and a small far blob
    xyz, truth = scene(objects=[(20, 100, 20, 140, 0.03)])
    table, _ = scene()
    xyz[40:50, 40:50] = table[40:50, 40:50]  # opening: table visible
    xyz[60:72, 100:112] = np.nan  # dropout on the cloth
    raised, _ = scene(objects=[(5, 7, 150, 152, 0.03), (108, 116, 5, 13, 0.03)])
    xyz[5:7, 150:152] = raised[5:7, 150:152]  # speckle
    xyz[108:116, 5:13] = raised[108:116, 5:13]  # 64-px blob
    m = segment_garment(xyz, min_height=0.008, plane=truth, min_area=100)
    expect = np.zeros((120, 160), bool)
    expect[20:100, 20:140] = True
    expect[40:50, 40:50] = False
    np.testing.assert_array_equal(m, expect)
    # with the fitted plane: the same
    np.testing.assert_array_equal(segment_garment(xyz, min_height=0.008, min_area=100), expect)
    # small table-showing holes count as noise and are filled
    m2 = segment_garment(xyz, plane=truth, min_area=100, max_hole_area=100)
    expect[40:50, 40:50] = True
    np.testing.assert_array_equal(m2, expect)


def test_segment_garment_components_and_heights():
    xyz, truth = scene(
        objects=[(10, 50, 10, 70, 0.02), (60, 110, 80, 150, 0.04), (70, 75, 20, 25, 0.02)]
    )
    m = segment_garment(xyz, plane=truth, min_area=100, min_fraction=0.2)
    assert m[10:50, 10:70].all() and m[60:110, 80:150].all() and not m[70:75, 20:25].any()
    assert m.sum() == 40 * 60 + 50 * 70
    # only the bigger one when the smaller is under min_fraction of it
    m = segment_garment(xyz, plane=truth, min_area=100, min_fraction=0.9)
    assert m.sum() == 50 * 70
    # max_height cuts the 4 cm part
    m = segment_garment(xyz, plane=truth, min_area=100, max_height=0.03)
    assert m.sum() == 40 * 60
    # below min_height: nothing
    assert not segment_garment(xyz, plane=truth, min_height=0.05).any()


def test_segment_garment_empty_cases():
    table, _ = scene(noise=0.001)
    assert not segment_garment(table).any()  # nothing above
    assert not segment_garment(np.full((20, 30, 3), np.nan, np.float32)).any()  # all NaN
    few = np.full((20, 30, 3), np.nan, np.float32)
    few[0, :5] = [0, 0, 1]
    assert not segment_garment(few).any()  # too few points
    with pytest.raises(ValueError, match="too few"):
        fit_table_plane(few)


def test_input_checks():
    xyz, _ = scene()
    with pytest.raises(ValueError, match="cloud"):
        segment_garment(np.zeros((4, 4)))
    with pytest.raises(TypeError, match="cloud"):
        fit_table_plane(np.zeros((4, 4, 3), int))
    with pytest.raises(ValueError, match="distance"):
        fit_table_plane(xyz, distance=0)
    with pytest.raises(ValueError, match="iterations"):
        fit_table_plane(xyz, iterations=0)
    with pytest.raises(ValueError, match="min_height"):
        segment_garment(xyz, min_height=-1)
    with pytest.raises(ValueError, match="min_area"):
        segment_garment(xyz, min_area=-1)
    with pytest.raises(ValueError, match="min_fraction"):
        segment_garment(xyz, min_fraction=2)


@pytest.mark.realdata
def test_real_frames_plane_matches_open3d(realdata):
    """Same table as Open3D's segment_plane (measured on all 29 frames: < 0.2 deg, < 1 mm)."""
    import open3d as o3d

    for path in realdata[::7]:
        cloud = read_pcd(path)
        plane, inliers = fit_table_plane(cloud)
        pc = o3d.geometry.PointCloud(
            o3d.utility.Vector3dVector(cloud.xyz[cloud.valid].astype(np.float64))
        )
        o3d.utility.random.seed(0)
        ref, _ = pc.segment_plane(0.01, 3, 1000)
        ref = np.asarray(ref) / np.linalg.norm(ref[:3])
        ref = ref if ref[3] > 0 else -ref
        assert np.degrees(np.arccos(min(1.0, abs(ref[:3] @ plane[:3])))) < 0.5
        assert abs(ref[3] - plane[3]) < 2e-3
        mask = segment_garment(cloud)
        assert 0.005 < mask.mean() < 0.7
        # the mask is what stands above the table, except filled dropouts / tiny holes
        with np.errstate(invalid="ignore"):
            assert (height_above_plane(cloud, plane)[mask] > 0.008).mean() > 0.95


@pytest.mark.parametrize("connectivity", [4, 8])
def test_label_components_equals_opencv_with_stats(connectivity):
    from clothgrasp_ros.perception.scene.segmentation import label_components

    rng = np.random.default_rng(3)
    for _ in range(5):
        m = cv2.GaussianBlur(rng.random((60, 90)).astype(np.float32), (0, 0), 2.0) > 0.5
        n, labels, areas = label_components(m, connectivity)
        n2, labels2, stats, _ = cv2.connectedComponentsWithStats(
            m.view(np.uint8), connectivity=connectivity
        )
        assert n == n2
        np.testing.assert_array_equal(labels, labels2)
        np.testing.assert_array_equal(areas, stats[:, cv2.CC_STAT_AREA])
    n, labels, areas = label_components(np.zeros((4, 5), bool))
    assert n == 1 and areas.tolist() == [20]


def test_bounding_box_of_a_mask():
    from clothgrasp_ros.perception.scene.segmentation import bounding_box

    m = np.zeros((6, 9), bool)
    assert bounding_box(m) is None
    m[2, 3] = m[4, 7] = True
    assert bounding_box(m) == (2, 5, 3, 8)
