"""estimate_patch_normals: parity with PCL 1.13 pcl_normal_estimation (-radius, -k), exact cases."""

import pathlib

import numpy as np
import pytest
from scipy.spatial import cKDTree

from clothgrasp_ros.perception.keypart.paper.patch_normals import estimate_patch_normals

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
RADIUS, KNN = 0.012, 16  # -radius / -k of tools/make_vfh_fixtures.sh


def read_fields(path, names):
    lines = pathlib.Path(path).read_text().splitlines()
    fields = next(ln.split()[1:] for ln in lines if ln.startswith("FIELDS"))
    start = next(i for i, ln in enumerate(lines) if ln.startswith("DATA")) + 1
    arr = np.array(
        [[float(t) for t in ln.split()] for ln in lines[start:] if ln.strip()], np.float32
    )
    return arr[:, [fields.index(k) for k in names]]


def load(path):
    p = read_fields(path, ("x", "y", "z"))
    n = read_fields(path, ("normal_x", "normal_y", "normal_z"))
    c = read_fields(path, ("curvature",))[:, 0]
    return p, n, c


@pytest.mark.parametrize("name", PATCHES + [f"{n}_vg" for n in PATCHES])
def test_radius_parity_with_pcl(name):
    p, ref, refc = load(FIX / f"{name}_ne.pcd")
    n, c = estimate_patch_normals(p, radius=RADIUS, return_curvature=True)
    assert n.dtype == np.float32 and n.shape == p.shape
    np.testing.assert_array_equal(np.isnan(n[:, 0]), np.isnan(ref[:, 0]))  # < 3 neighbours
    ok = ~np.isnan(ref[:, 0])
    # PCL: float32 covariance + closed-form eigen33; here float64 eigh: measured max 8e-5.
    np.testing.assert_allclose(n[ok], ref[ok], atol=2e-4)
    np.testing.assert_allclose(c[ok], refc[ok], atol=2e-4)


@pytest.mark.parametrize(
    "name", ["real_polo01_1_fold", "real_s1_sweater01_1_fold", "real_robe01_1_fold", "syn_ridge"]
)
def test_knn_parity_with_pcl_where_neighbours_are_unambiguous(name):
    """Real crops lie on a pixel grid with quantised depth, so the k-th and (k+1)-th neighbours are
    often equidistant and FLANN and cKDTree break the tie differently; compare the points where
    the k-th neighbour is unique (relative gap of squared distances > 1e-4), and require those
    to be the large majority."""
    p, ref, _ = load(FIX / f"{name}_nek.pcd")
    n = estimate_patch_normals(p, k=KNN)
    d, _ = cKDTree(p.astype(np.float64)).query(p.astype(np.float64), k=KNN + 1)
    unique = (d[:, KNN] ** 2 - d[:, KNN - 1] ** 2) > 1e-4 * d[:, KNN] ** 2
    ok = unique & ~np.isnan(ref[:, 0])
    assert ok.mean() > 0.5
    np.testing.assert_allclose(n[ok], ref[ok], atol=2e-4)
    if name == "syn_ridge":  # random points: hardly any near-ties
        assert ok.mean() > 0.98


def test_plane_normals_exact_and_flipped_to_viewpoint():
    g = np.arange(6) * 0.01
    x, y = np.meshgrid(g, g)
    p = np.column_stack([x.ravel(), y.ravel(), np.full(36, 1.0)])
    n, c = estimate_patch_normals(p, radius=0.015, return_curvature=True)
    np.testing.assert_allclose(n, np.tile([0, 0, -1.0], (36, 1)), atol=1e-6)  # towards origin
    np.testing.assert_allclose(c, 0, atol=1e-6)
    up = estimate_patch_normals(p, k=5, viewpoint=(0, 0, 5))
    np.testing.assert_allclose(up, np.tile([0, 0, 1.0], (36, 1)), atol=1e-6)


def test_sphere_normals_radial():
    rng = np.random.default_rng(11)
    v = rng.normal(size=(3000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v = v[v[:, 2] < -0.5]  # cap facing the origin
    p = v * 0.1 + [0, 0, 1.0]
    n = estimate_patch_normals(p, k=20)
    cosang = np.abs(np.sum(n * v, axis=1))
    assert np.median(cosang) > 0.999
    assert np.all(np.sum(n * (-p), axis=1) >= 0)  # all face the viewpoint


def test_fewer_than_three_neighbours_nan():
    p = np.array([[0, 0, 1.0], [0.001, 0, 1.0], [1, 1, 1.0], [1.001, 1, 1.0], [1, 1.001, 1.0]])
    n = estimate_patch_normals(p, radius=0.01)
    assert np.isnan(n[:2]).all() and np.isfinite(n[2:]).all()
    assert np.isfinite(estimate_patch_normals(p[:3], k=5)).all()  # k > N: all N points used


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        (dict(points=np.zeros((4, 2)), radius=0.1), ValueError, "points"),
        (dict(points=np.zeros((4, 3))), ValueError, "exactly one"),
        (dict(points=np.zeros((4, 3)), radius=0.1, k=3), ValueError, "exactly one"),
        (dict(points=np.zeros((4, 3)), radius=-0.1), ValueError, "radius"),
        (dict(points=np.zeros((4, 3)), k=0), ValueError, "k must"),
        (dict(points=np.zeros((4, 3)), k=2.5), ValueError, "k must"),
        (dict(points=np.array([[np.nan, 0, 0]] * 4), k=3), ValueError, "points"),
        (dict(points=np.zeros((4, 3)), k=3, viewpoint=(0, 0)), ValueError, "viewpoint"),
        (dict(points=np.array([["a", "b", "c"]]), k=3), TypeError, "points"),
    ],
)
def test_input_checks(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        estimate_patch_normals(**kwargs)
