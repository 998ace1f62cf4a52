"""compute_vfh: bin-for-bin parity with PCL 1.13 pcl_vfh_estimation, hand-built cases, input checks.

Golden fixtures: test/fixtures/vfh, made by tools/make_vfh_fixtures.sh (see COMMANDS.txt there).
Histogram mass: f1, f2, f3 blocks each 100 * n_valid / (N - 1), f4 block 0, viewpoint block 100,
so about 400 in all.  The parity bound on this 400-unit histogram is L1 < 1.
"""

import pathlib

import numpy as np
import pytest

from clothgrasp_ros.perception.keypart.paper.patch_normals import estimate_patch_normals
from clothgrasp_ros.perception.keypart.paper.vfh import (
    NR_BINS_F,
    NR_BINS_VP,
    VFH_SIZE,
    compute_vfh,
)
from clothgrasp_ros.perception.keypart.paper.voxel import voxel_grid_filter

FIX = pathlib.Path(__file__).resolve().parent / "fixtures" / "vfh"
F1, F2, F3, F4, VP = (
    slice(0, 45),
    slice(45, 90),
    slice(90, 135),
    slice(135, 180),
    slice(180, 308),
)
PATCHES = [
    "real_polo01_1_fold",
    "real_s1_sweater01_1_fold",
    "real_robe01_1_fold",
    "syn_plane",
    "syn_sphere_cap",
    "syn_ridge",
    "syn_cylinder",
]
RADIUS, LEAF = 0.012, 0.005  # the arguments of tools/make_vfh_fixtures.sh


def read_ascii_pcd(path):
    """{field: (N,) float32} of an ASCII PCD; a COUNT > 1 field gives (N, COUNT)."""
    lines = pathlib.Path(path).read_text().splitlines()
    head = {}
    for i, line in enumerate(lines):
        key, *vals = line.split()
        head[key] = vals
        if key == "DATA":
            assert vals == ["ascii"], path
            body = lines[i + 1 :]
            break
    arr = np.array([[float(t) for t in ln.split()] for ln in body if ln.strip()], dtype=np.float32)
    out, col = {}, 0
    for name, cnt in zip(head["FIELDS"], map(int, head["COUNT"])):
        out[name] = arr[:, col] if cnt == 1 else arr[:, col : col + cnt]
        col += cnt
    return out


def load_pn(path):
    d = read_ascii_pcd(path)
    p = np.column_stack([d["x"], d["y"], d["z"]])
    n = np.column_stack([d["normal_x"], d["normal_y"], d["normal_z"]]) if "normal_x" in d else None
    return p, n


def load_vfh(path):
    return read_ascii_pcd(path)["vfh"].ravel()


def fixture_cases():
    cases = [(f"{n}_ne.pcd", f"{n}_vfh.pcd") for n in PATCHES]
    cases += [(f"{n}_vg_ne.pcd", f"{n}_vg_vfh.pcd") for n in PATCHES]
    cases += [
        ("scaled_sphere_cap_ne.pcd", "scaled_sphere_cap_vfh.pcd"),
        ("tiny_two_points_ne.pcd", "tiny_two_points_vfh.pcd"),
    ]
    return cases


@pytest.mark.parametrize("ne_file,vfh_file", fixture_cases())
def test_parity_with_pcl_given_pcl_normals(ne_file, vfh_file):
    p, n = load_pn(FIX / ne_file)
    ref = load_vfh(FIX / vfh_file)
    h = compute_vfh(p, n)
    assert h.shape == (VFH_SIZE,) and h.dtype == np.float32
    # Bin for bin: the same bins are occupied, and the values agree to the 8 significant
    # digits PCL's ASCII writer keeps (we reproduce PCL's float32 accumulation).
    np.testing.assert_array_equal(h > 0, ref > 0)
    np.testing.assert_allclose(h, ref, rtol=2e-7, atol=1e-6)
    assert np.abs(h - ref).sum() < 1.0  # the parity bound, met by far
    npts = p.shape[0]
    # Mass: 100 * N / (N - 1) per angular block (all pairs valid here), 100 for the viewpoint.
    for blk in (F1, F2, F3):
        assert h[blk].sum() == pytest.approx(100.0 * npts / (npts - 1), rel=1e-4)  # float32 sums
    assert h[VP].sum() == pytest.approx(100.0, rel=1e-4)
    assert not h[F4].any()


def test_sweater_fixture_exercises_a_nan_normal():
    # pcl_normal_estimation wrote one NaN normal (a point with < 3 neighbours); PCL bins it as
    # f1 = f2 = bin 0 and viewpoint bin 127, which the parity test above reproduces.
    p, n = load_pn(FIX / "real_s1_sweater01_1_fold_vg_ne.pcd")
    assert np.isnan(n).any(axis=1).sum() == 1
    ref = load_vfh(FIX / "real_s1_sweater01_1_fold_vg_vfh.pcd")
    incr_f, incr_vp = 100.0 / (p.shape[0] - 1), 100.0 / p.shape[0]
    assert ref[0] == pytest.approx(incr_f, rel=1e-6) and ref[45] == pytest.approx(incr_f, rel=1e-6)
    assert ref[180 + 127] == pytest.approx(incr_vp, rel=1e-5)


@pytest.mark.parametrize("name", PATCHES)
def test_end_to_end_chain_matches_pcl_tools(name):
    """Our voxel grid + our normals + our VFH against pcl_voxel_grid -> pcl_normal_estimation ->
    pcl_vfh_estimation.  Our normals differ from PCL's by ~1e-5 (float64 eigh vs float32 eigen33),
    which can move a feature across a bin edge only when it lies within ~1e-5 of it: a moved pair
    costs 2 * 100 / (N - 1) ~ 0.5 of L1 for N ~ 400, so L1 < 1 allows one such event per patch;
    measured: 0 on every fixture."""
    p, _ = load_pn(FIX / f"{name}.pcd")
    q = voxel_grid_filter(p, LEAF)
    n = estimate_patch_normals(q, radius=RADIUS)
    ref = load_vfh(FIX / f"{name}_vg_vfh.pcd")
    assert np.abs(compute_vfh(q, n) - ref).sum() < 1.0


def test_scaled_normals_are_not_normalised_like_pcl():
    p, n = load_pn(FIX / "syn_sphere_cap_ne.pcd")
    scaled = load_vfh(FIX / "scaled_sphere_cap_vfh.pcd")
    unit = load_vfh(FIX / "syn_sphere_cap_vfh.pcd")
    assert np.abs(scaled - unit).sum() > 10  # PCL's answer changes with |n| ...
    np.testing.assert_allclose(
        compute_vfh(p, 1.5 * n), scaled, rtol=2e-7, atol=1e-6
    )  # ... and ours


# ---------------------------------------------------------------- hand-built cases


def _bin_of_zero():
    # floor(45 * ((0 + pi) * d_pi_)) = floor(22.5) = 22
    return 22


def test_perfect_plane_all_pairs_in_one_bin():
    # 5 x 5 grid in the plane z = 1 centred on the optical axis, normals towards the camera.
    g = (np.arange(5) - 2) * 0.01
    x, y = np.meshgrid(g, g)
    p = np.column_stack([x.ravel(), y.ravel(), np.ones(25)])
    n = np.tile([0.0, 0.0, -1.0], (25, 1))
    h = compute_vfh(p, n)
    # The centre point coincides with the centroid: computePairFeatures rejects it (f4 == 0),
    # so 24 pairs of increment 100 / 24 -> exactly 100 per block, all f = 0 -> bin 22.
    b = _bin_of_zero()
    for off in (0, 45, 90):
        expect = np.zeros(45, np.float32)
        expect[b] = 100.0
        np.testing.assert_allclose(h[off : off + 45], expect, rtol=1e-6)
    assert not h[F4].any()
    # Viewpoint: d_vp_p = ((0,0,0,0) - (0,0,1,1)) / sqrt(2) (the centroid's w = 1 is normalised
    # too), n . d = 1/sqrt(2), bin floor(128 * (1 + 0.7071) / 2) = 109, not the last bin 127.
    expect_vp = np.zeros(NR_BINS_VP, np.float32)
    expect_vp[109] = 100.0
    np.testing.assert_allclose(h[VP], expect_vp, rtol=1e-5)


def test_point_on_centroid_is_skipped_but_counted():
    p = np.array([[-0.01, 0.0, 1.0], [0.0, 0.0, 1.0], [0.01, 0.0, 1.0]])
    n = np.tile([0.0, 0.0, -1.0], (3, 1))
    h = compute_vfh(p, n)
    # hist_incr = 100 / (N - 1) = 50, two valid pairs -> 100 in bin 22; all 3 normals in vp.
    assert h[22] == pytest.approx(100.0) and h[45 + 22] == pytest.approx(100.0)
    assert h[F1].sum() == pytest.approx(100.0)
    assert h[180 + 109] == pytest.approx(100.0, rel=1e-6)


def test_two_points_hand_computed():
    # Two points 1 cm apart on z = 1 with parallel normals: both pairs valid, increment
    # 100 / (2 - 1) = 100 each, so each angular block holds 200 (total 700, not 400).
    p = np.array([[0.0, 0.0, 1.0], [0.01, 0.0, 1.0]])
    n = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    h = compute_vfh(p, n)
    for off in (0, 45, 90):
        assert h[off + 22] == pytest.approx(200.0)
    assert h.sum() == pytest.approx(700.0)


def test_known_f3_bin_and_full_range():
    # Normal of the single non-centroid-side point along d: f3 = +-1 -> bin 29 under PCL's
    # [-pi, pi] binning (floor(45 * (1 + pi) / (2 pi)) = 29), bin 44 over [-1, 1].
    assert int(np.floor(45 * (1 + np.pi) / (2 * np.pi))) == 29
    rng = np.random.default_rng(7)
    p = rng.normal(size=(300, 3)) * 0.03 + [0, 0, 1]
    n = rng.normal(size=(300, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    h = compute_vfh(p, n)
    hf = compute_vfh(p, n, full_range=True)
    # PCL wastes bins: f2, f3 in [-1, 1] only reach bins 15..29 of their block.
    for blk in (F2, F3):
        occupied = np.flatnonzero(h[blk])
        assert occupied.min() >= 15 and occupied.max() <= 29
        assert hf[blk].sum() == pytest.approx(h[blk].sum(), rel=1e-5)
        assert np.count_nonzero(hf[blk]) > np.count_nonzero(h[blk])
    np.testing.assert_array_equal(hf[F1], h[F1])  # f1 already spans [-pi, pi]
    np.testing.assert_array_equal(hf[VP], h[VP])


def test_long_normal_facing_away_wraps_to_last_viewpoint_bin():
    # n . d_vp_p < -1 needs |n| > 1: alpha < 0, PCL's size_t cast wraps -> bin 127, not 0.
    p = np.array([[-0.01, 0.0, 1.0], [0.01, 0.0, 1.0]])
    n = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 2.0]])
    h = compute_vfh(p, n)
    assert h[180 + 127] == pytest.approx(100.0) and h[180] == 0


def test_nan_normal_binned_like_pcl():
    g = (np.arange(4) - 1.5) * 0.01
    x, y = np.meshgrid(g, g)
    p = np.column_stack([x.ravel(), y.ravel(), np.ones(16)])
    n = np.tile([0.0, 0.0, -1.0], (16, 1))
    n[3] = np.nan
    h = compute_vfh(p, n)
    incr = 100.0 / 15
    assert h[0] == pytest.approx(incr) and h[45] == pytest.approx(incr)  # f1, f2 -> bin 0
    assert h[90 + 22] == pytest.approx(16 * incr)  # f3 finite
    assert h[180 + 127] == pytest.approx(100.0 / 16)  # vp -> bin 127


def test_viewpoint_moves_only_the_viewpoint_block():
    p, n = load_pn(FIX / "syn_ridge_ne.pcd")
    a = compute_vfh(p, n)
    b = compute_vfh(p, n, viewpoint=(0.3, -0.2, 0.1))
    np.testing.assert_array_equal(a[:180], b[:180])
    assert np.abs(a[VP] - b[VP]).sum() > 1


def test_float64_input_same_as_float32():
    p, n = load_pn(FIX / "syn_cylinder_ne.pcd")
    np.testing.assert_array_equal(
        compute_vfh(p.astype(np.float64), n.astype(np.float64)), compute_vfh(p, n)
    )


# ---------------------------------------------------------------- input checks


@pytest.mark.parametrize(
    "points,normals,match",
    [
        (np.zeros((5, 2)), np.zeros((5, 3)), "points"),
        (np.zeros((5, 3)), np.zeros((4, 3)), "normals"),
        (np.zeros((5, 3)), np.zeros((5, 3, 1)), "normals"),
        (np.zeros((1, 3)), np.zeros((1, 3)), "at least 2"),
        (np.zeros((0, 3)), np.zeros((0, 3)), "at least 2"),
        (np.array([[0, 0, np.nan], [0, 0, 1.0]]), np.zeros((2, 3)), "points"),
        (np.array([[0, 0, 1.0], [0, 0, 2.0]]), np.array([[0, 0, np.inf], [0, 0, 1.0]]), "normals"),
    ],
)
def test_bad_input_raises_value_error(points, normals, match):
    with pytest.raises(ValueError, match=match):
        compute_vfh(points, normals)


def test_bad_types_and_viewpoint():
    p = np.array([[0, 0, 1.0], [0.01, 0, 1.0]])
    n = np.tile([0, 0, -1.0], (2, 1))
    with pytest.raises(TypeError, match="points"):
        compute_vfh(np.array([["a", "b", "c"]] * 2), n)
    with pytest.raises(ValueError, match="viewpoint"):
        compute_vfh(p, n, viewpoint=(0, 0))
    with pytest.raises(ValueError, match="viewpoint"):
        compute_vfh(p, n, viewpoint=(0, 0, np.nan))


def test_layout_constants():
    assert (NR_BINS_F, NR_BINS_VP, VFH_SIZE) == (45, 128, 308)
