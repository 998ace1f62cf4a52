"""voxel_grid_filter: parity with PCL 1.13 pcl_voxel_grid (values and order), hand-built cases."""

import pathlib

import numpy as np
import pytest

from clothgrasp_ros.perception.keypart.paper.voxel import voxel_grid_filter

FIX = pathlib.Path(__file__).resolve().parent / "fixtures" / "vfh"
PATCHES = [
    "real_polo01_1_fold",
    "real_s1_sweater01_1_fold",
    "real_robe01_1_fold",
    "syn_plane",
    "syn_sphere_cap",
    "syn_ridge",
    "syn_cylinder",
]
LEAF = 0.005  # -leaf of tools/make_vfh_fixtures.sh


def read_xyz(path):
    lines = pathlib.Path(path).read_text().splitlines()
    fields = next(ln.split()[1:] for ln in lines if ln.startswith("FIELDS"))
    start = next(i for i, ln in enumerate(lines) if ln.startswith("DATA")) + 1
    arr = np.array(
        [[float(t) for t in ln.split()] for ln in lines[start:] if ln.strip()], np.float32
    )
    return arr[:, [fields.index(k) for k in ("x", "y", "z")]]


@pytest.mark.parametrize("name", PATCHES)
def test_parity_with_pcl_voxel_grid_including_order(name):
    p = read_xyz(FIX / f"{name}.pcd")
    ref = read_xyz(FIX / f"{name}_vg.pcd")
    out = voxel_grid_filter(p, LEAF)
    assert out.dtype == np.float32 and out.shape == ref.shape
    # Same leaves in the same order (PCL sorts by leaf index); the centroids agree to float32
    # rounding (PCL sums in float, in its own order; its ASCII output keeps 8 digits).
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-6)


def test_nan_points_dropped_and_order_by_leaf_index():
    # Leaf 1: x fastest, then y, then z, relative to the bounding box minimum.
    p = np.array(
        [
            [0.15, 0.05, 0.05],  # leaf (1, 0, 0)
            [0.05, 0.05, 0.15],  # leaf (0, 0, 1)
            [np.nan, 0.0, 0.0],
            [0.05, 0.15, 0.05],  # leaf (0, 1, 0)
            [0.05, 0.05, 0.05],  # leaf (0, 0, 0)
            [0.07, 0.03, 0.01],
        ]
    )  # leaf (0, 0, 0)
    out, idx = voxel_grid_filter(p, 0.1, return_index=True)
    expect = np.array(
        [[0.06, 0.04, 0.03], [0.15, 0.05, 0.05], [0.05, 0.15, 0.05], [0.05, 0.05, 0.15]],
        np.float32,
    )
    np.testing.assert_allclose(out, expect, atol=1e-7)
    np.testing.assert_array_equal(idx, [1, 3, -1, 2, 0, 0])


def test_normals_averaged_not_renormalised_and_min_points():
    p = np.array([[0.01, 0.01, 1.0], [0.02, 0.02, 1.0], [0.5, 0.5, 1.0]])
    n = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    out, nout = voxel_grid_filter(p, 0.1, normals=n)
    np.testing.assert_allclose(nout, [[0.5, 0.5, 0.0], [0.0, 0.0, 1.0]])
    only = voxel_grid_filter(p, 0.1, min_points_per_voxel=2)
    np.testing.assert_allclose(only, [[0.015, 0.015, 1.0]], atol=1e-7)


def test_anisotropic_leaf_and_negative_coordinates():
    p = np.array([[-0.05, 0.0, 0.0], [-0.01, 0.0, 0.0], [0.01, 0.0, 0.0]])
    # floor(-0.05 / 0.04) = -2, floor(-0.01 / 0.04) = -1, floor(0.01 / 0.04) = 0: three leaves
    assert voxel_grid_filter(p, (0.04, 1.0, 1.0)).shape == (3, 3)
    # along x of 0.1: floor(-0.5) = floor(-0.1) = -1, floor(0.1) = 0
    np.testing.assert_allclose(
        voxel_grid_filter(p, (0.1, 1.0, 1.0)), [[-0.03, 0, 0], [0.01, 0, 0]], atol=1e-7
    )


def test_all_nan_and_empty():
    assert voxel_grid_filter(np.full((4, 3), np.nan), 0.01).shape == (0, 3)
    assert voxel_grid_filter(np.zeros((0, 3)), 0.01).shape == (0, 3)


def test_overflow_check_like_pcl():
    p = np.array([[0.0, 0.0, 0.0], [10.0, 10.0, 10.0]])
    # (10 / 1e-3 + 1) ** 3 ~ 1e12 > INT32_MAX: PCL warns "Integer indices would overflow".
    with pytest.raises(ValueError, match="overflow"):
        voxel_grid_filter(p, 1e-3)
    assert voxel_grid_filter(p, 1e-2).shape == (2, 3)


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        (dict(points=np.zeros((3, 2)), leaf_size=0.01), ValueError, "points"),
        (dict(points=np.zeros((3, 3)), leaf_size=0.0), ValueError, "leaf_size"),
        (dict(points=np.zeros((3, 3)), leaf_size=(0.01, 0.01)), ValueError, "leaf_size"),
        (dict(points=np.zeros((3, 3)), leaf_size=-1), ValueError, "leaf_size"),
        (
            dict(points=np.zeros((3, 3)), leaf_size=0.01, normals=np.zeros((2, 3))),
            ValueError,
            "normals",
        ),
        (
            dict(points=np.zeros((3, 3)), leaf_size=0.01, min_points_per_voxel=-1),
            ValueError,
            "min_points",
        ),
        (dict(points=np.array([["a", "b", "c"]]), leaf_size=0.01), TypeError, "points"),
    ],
)
def test_input_checks(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        voxel_grid_filter(**kwargs)


def test_property_every_point_inside_its_leaf_bounds():
    rng = np.random.default_rng(3)
    p = rng.uniform(-0.2, 0.2, (2000, 3)).astype(np.float32)
    out, idx = voxel_grid_filter(p, 0.03, return_index=True)
    # Each output is the mean of its members; members of one leaf share floor(p / leaf).
    for j in range(out.shape[0]):
        members = p[idx == j]
        np.testing.assert_allclose(out[j], members.mean(axis=0), atol=2e-7)
        keys = np.floor(members * np.float32(1 / 0.03))
        assert (keys == keys[0]).all()
