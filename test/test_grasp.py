import numpy as np
import pytest

from clothgrasp_ros.perception.grasp.paper import select_grasp_neck, select_grasp_waist
from clothgrasp_ros.perception.grasp.select import grasp_orientations, grasp_points_3d
from clothgrasp_ros.perception.keypart.geometry import contour_extremes, neck_geometry


def _ring(shape=(100, 100), centre=(50, 50), r_in=10, r_out=20):
    rr, cc = np.mgrid[: shape[0], : shape[1]]
    d = np.hypot(rr - centre[0], cc - centre[1])
    return (d >= r_in) & (d <= r_out)


def _rect(shape, centre, length, width, angle_deg):
    """Bool mask of a rectangle of (length x width) rotated by angle (about the centre)."""
    rr, cc = np.mgrid[: shape[0], : shape[1]].astype(float)
    a = np.deg2rad(angle_deg)
    u = (cc - centre[1]) * np.cos(a) + (rr - centre[0]) * np.sin(a)
    v = -(cc - centre[1]) * np.sin(a) + (rr - centre[0]) * np.cos(a)
    return (np.abs(u) <= length / 2) & (np.abs(v) <= width / 2)


def test_neck_geometry_ring_centre_and_contour():
    m = _ring()
    contour, centre = neck_geometry(m)
    np.testing.assert_allclose(centre, [50, 50], atol=1e-6)  # symmetric ring
    d = np.hypot(contour[:, 0] - 50, contour[:, 1] - 50)
    assert np.all(np.abs(d - 20) <= 1.0)  # outer boundary only (the hole's is not returned)
    assert m[contour[:, 0], contour[:, 1]].all()
    # Integer label-coded masks work too.
    c2, centre2 = neck_geometry(m.astype(np.uint8) * 2)
    np.testing.assert_array_equal(contour, c2)
    # Empty.
    c3, centre3 = neck_geometry(np.zeros((5, 5), bool))
    assert c3.shape == (0, 2) and np.isnan(centre3).all()


def test_neck_centre_of_c_shaped_band_stays_in_opening():
    m = _ring()
    m[:, 62:] = False  # one side of the band hidden
    _, centre = neck_geometry(m)
    assert np.hypot(centre[0] - 50, centre[1] - 50) < 10  # inside the opening (r_in = 10)


def test_select_neck_chooses_pair_straddling_centre():
    m = _ring()  # outer radius 20, ring of 6 px: candidates at radius 21..26
    cands = np.array(
        [
            [50, 74],  # 0: right
            [50, 26],  # 1: left   -> 0-1 passes through the centre exactly
            [26, 52],  # 2: top, slightly off the vertical
            [74, 55],  # 3: bottom, off: 2-3 passes ~1.5 px from the centre
            [34, 67],  # 4: top-right (near 0 and 2)
            [5, 5],  # 5: far outside the ring
            [50, 50],  # 6: at the centre, inside the region (not in the ring)
        ]
    )
    pair = select_grasp_neck(cands, m, ring_px=6)
    assert pair == (0, 1)
    # Without 1, the best is 2-3.
    pair = select_grasp_neck(np.delete(cands, 1, axis=0), m, ring_px=6)
    assert pair == (1, 2)  # indices shift after the deletion: 2 -> 1, 3 -> 2


def test_select_neck_true_minimum_not_last_pair():
    # The paper's printed loop never updates min_dist (it would keep the last
    # pair below the initial bound); the best pair here comes first.
    m = _ring()

    def polar(deg, r=23.0):
        a = np.deg2rad(deg)
        return [round(50 - r * np.sin(a)), round(50 + r * np.cos(a))]

    # 0-1 through the centre; 60-250 about 2 px off; 130-330 about 4 px off.
    cands = np.array([polar(0), polar(180), polar(60), polar(250), polar(130), polar(330)])
    pair = select_grasp_neck(cands, m, ring_px=6)
    assert pair == (0, 1)


def test_select_neck_ties_by_score_then_index():
    m = _ring()
    cands = np.array([[50, 74], [50, 26], [26, 50], [74, 50]])  # two pairs both through the centre
    assert select_grasp_neck(cands, m, ring_px=6) == (0, 1)
    assert select_grasp_neck(cands, m, ring_px=6, scores=[0.1, 0.1, 0.5, 0.5]) == (2, 3)


def test_select_neck_min_separation_and_fallbacks():
    m = _ring()
    # Two neighbours on the same side: distance 4 < equivalent radius 20 -> no pair.
    assert select_grasp_neck(np.array([[50, 72], [54, 72]]), m, ring_px=6) is None
    assert select_grasp_neck(np.array([[50, 72], [54, 72]]), m, ring_px=6, min_separation=0) == (
        0,
        1,
    )
    # One ring candidate, none, empty mask.
    assert select_grasp_neck(np.array([[50, 72], [5, 5]]), m, ring_px=6) is None
    assert select_grasp_neck(np.empty((0, 2)), m) is None
    assert select_grasp_neck(np.array([[50, 72], [50, 28]]), np.zeros_like(m)) is None
    # Candidates in the neck opening are not in the ring.
    assert select_grasp_neck(np.array([[50, 45], [50, 55]]), m, ring_px=6) is None


@pytest.mark.parametrize("angle", [0, 30, 45, 90, 135, 160])
def test_waist_extremes_rotated(angle):
    m = _rect((200, 200), (100, 100), 120, 16, angle)
    ends = contour_extremes(m)
    a = np.deg2rad(angle)
    e = np.array(
        [
            [100 + 60 * np.sin(a), 100 + 60 * np.cos(a)],
            [100 - 60 * np.sin(a), 100 - 60 * np.cos(a)],
        ]
    )
    e = e[np.lexsort((e[:, 0], e[:, 1]))]
    np.testing.assert_allclose(ends, e, atol=2.5)
    # Candidates: decoys near the middle, and one near each end (offset a few px).
    rng = np.random.default_rng(angle)
    decoys = np.array([100, 100]) + rng.uniform(-30, 30, (6, 2))
    c = np.vstack([decoys, e[1] + [2, -1], e[0] + [-1, 2]])
    pair = select_grasp_waist(c, m)
    assert pair == (7, 6)  # i at the left end E0, j at E1


def test_waist_distinct_and_ties_and_fallbacks():
    m = _rect((60, 100), (30, 50), 80, 6, 0)  # ends at (30, 10) and (30, 90)
    ends = contour_extremes(m)
    np.testing.assert_allclose(ends, [[30, 10], [30, 90]], atol=0.6)
    # One candidate near both ends? Not possible; a single good one near E0 and
    # a far one: the pair must use two distinct candidates.
    c = np.array([[30, 12], [30, 50]])
    assert select_grasp_waist(c, m) == (0, 1)
    # Tie between two symmetric candidates at the right end: higher score wins.
    c = np.array([[30, 11], [27, 89], [33, 89]])
    assert select_grasp_waist(c, m) == (0, 1)
    assert select_grasp_waist(c, m, scores=[0, 0, 1]) == (0, 2)
    # max_dist excludes far candidates.
    assert select_grasp_waist(np.array([[30, 12], [30, 50]]), m, max_dist=10) is None
    assert select_grasp_waist(np.array([[30, 12]]), m) is None
    assert select_grasp_waist(c, np.zeros_like(m)) is None


def test_grasp_points_3d_nan_robust():
    H, W = 10, 12
    rr, cc = np.mgrid[:H, :W].astype(np.float32)
    xyz = np.stack([cc * 0.01, rr * 0.01, np.full_like(rr, 1.0)], axis=-1)
    nrm = np.zeros((H, W, 3), np.float32)
    nrm[..., 2] = -1
    xyz[4, 5] = np.nan
    nrm[4, 5] = np.nan
    pos, n = grasp_points_3d(np.array([[4, 5], [0, 0]]), xyz, nrm, window=1)
    np.testing.assert_allclose(pos[0], [0.05, 0.04, 1.0], atol=1e-6)  # median of the 8 neighbours
    np.testing.assert_allclose(pos[1], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(n, [[0, 0, -1], [0, 0, -1]])
    xyz[:] = np.nan
    pos, n = grasp_points_3d(np.array([[4, 5]]), xyz, nrm, window=1)
    assert np.isnan(pos).all()
    with pytest.raises(ValueError, match="rc"):
        grasp_points_3d(np.array([[40, 5]]), xyz, nrm)
    with pytest.raises(ValueError, match="normals"):
        grasp_points_3d(np.array([[4, 5]]), xyz, nrm[:5])


def test_grasp_input_checks():
    m = _ring()
    with pytest.raises(ValueError, match="candidates_rc"):
        select_grasp_neck(np.zeros((3, 3)), m)
    with pytest.raises(ValueError, match="keypart_mask"):
        select_grasp_neck(np.zeros((3, 2)), np.zeros(5, bool))
    with pytest.raises(TypeError, match="keypart_mask"):
        select_grasp_neck(np.zeros((3, 2)), np.zeros((5, 5), np.float32))
    with pytest.raises(ValueError, match="ring_px"):
        select_grasp_neck(np.zeros((3, 2)), m, ring_px=0)
    with pytest.raises(ValueError, match="scores"):
        select_grasp_waist(np.zeros((3, 2)), m, scores=[1, 2])


def test_grasp_orientations_z_into_cloth():
    from scipy.spatial.transform import Rotation

    q = grasp_orientations(np.array([[0.0, 0.0, -1.0]]))  # cloth facing the camera
    np.testing.assert_allclose(q, [[0, 0, 0, 1]], atol=1e-12)
    rng = np.random.default_rng(0)
    n = rng.normal(size=(20, 3))
    n[:, 2] = -np.abs(n[:, 2])  # toward the camera
    n[0] = [-1.0, 0.0, 0.0]  # z along the camera x: the y reference is used
    q = grasp_orientations(n)
    R = Rotation.from_quat(q).as_matrix()
    unit = n / np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(R[:, :, 2], -unit, atol=1e-12)
    np.testing.assert_allclose(
        np.einsum("nij,nik->njk", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    assert np.isnan(grasp_orientations(np.array([[np.nan, 0, 0], [0, 0, 0]]))).all()
    with pytest.raises(ValueError, match="normals"):
        grasp_orientations(np.zeros((2, 2)))
