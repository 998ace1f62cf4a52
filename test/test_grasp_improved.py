"""The improved grasp rules (neck opening frame, waist inset ends) and select_grasps' two methods."""

import numpy as np
import pytest

from clothgrasp_ros.perception import labels as L
from clothgrasp_ros.perception.grasp.improved import (
    NECK_OFFSETS,
    NECK_REGION,
    WAIST_REACH,
    neck_targets,
    points_from_candidates,
    waist_targets,
)
from clothgrasp_ros.perception.grasp.select import select_grasps
from clothgrasp_ros.perception.keypart.geometry import (
    opening_frame,
    region_frame,
)


def _neck_mask(shape=(200, 200), centre=(100, 100), outer=(30, 40), hole=(15, 20)):
    rr, cc = np.ogrid[: shape[0], : shape[1]]
    r0, c0 = centre
    out = ((rr - r0) / outer[0]) ** 2 + ((cc - c0) / outer[1]) ** 2 <= 1
    inn = ((rr - r0) / hole[0]) ** 2 + ((cc - c0) / hole[1]) ** 2 <= 1
    return out & ~inn


def test_opening_frame_of_an_elliptic_collar():
    m = _neck_mask()
    body = np.array([[190, 100], [180, 90], [185, 110]])  # the garment lies below (+row)
    centre, a, l_ax, u_ax = opening_frame(m, body)
    np.testing.assert_allclose(centre, [100, 100], atol=1e-9)  # symmetric hole
    assert abs(a - 20.0) < 0.3  # 2 sqrt(lambda) of a filled ellipse's pixels = its semi-axis
    np.testing.assert_allclose(np.abs(l_ax), [0, 1], atol=1e-9)
    np.testing.assert_allclose(u_ax, [-1, 0], atol=1e-9)  # away from the body
    centre2, _, _, u2 = opening_frame(m, np.array([[10, 100]]))
    np.testing.assert_allclose(u2, [1, 0], atol=1e-9)
    assert opening_frame(np.ones((10, 10), bool)) is None  # no hole


def test_neck_targets_follow_the_offsets():
    m = _neck_mask()
    body = np.array([[190.0, 100.0]])
    _, a, _, _ = opening_frame(m, body)
    for label in (L.NECK_SHIRT, L.NECK_TSHIRT):
        kl, ku = NECK_OFFSETS[label]
        t = neck_targets(m, label, body)
        np.testing.assert_allclose(
            t, [[100 - ku * a, 100 - kl * a], [100 - ku * a, 100 + kl * a]], atol=1e-9
        )
    t = neck_targets(m, L.NECK_SHIRT, body, offsets={L.NECK_SHIRT: (1.0, 0.0)})
    np.testing.assert_allclose(t, [[100, 100 - a], [100, 100 + a]], atol=1e-9)


def test_waist_targets_along_the_major_axis():
    m = np.zeros((40, 240), bool)
    m[10:21, 20:221] = True  # columns 20-220, rows 10-20: centre (15, 120)
    t = waist_targets(m)
    _, a, _, _ = region_frame(m)
    n = 11 * 201
    assert abs(a - 2 * np.sqrt((201**2 - 1) / 12 * n / (n - 1))) < 1e-9
    d = WAIST_REACH * a  # 0.8 half widths: 92.9 px, the band's ends 100 px from its centre
    np.testing.assert_allclose(t, [[15, 120 - d], [15, 120 + d]], atol=1e-9)
    assert 90 < d < 100
    np.testing.assert_allclose(waist_targets(m, reach=0.5), [[15, 120 - a / 2], [15, 120 + a / 2]])
    # a slanted band: the points on its axis, left end first
    r, c = np.mgrid[:200, :200]
    slant = np.abs((r - 100) - 0.5 * (c - 100)) <= 5
    slant &= np.abs(c - 100) <= 80
    ts = waist_targets(slant)
    assert ts[0, 1] < ts[1, 1]
    np.testing.assert_allclose(ts[:, 0] - 100, 0.5 * (ts[:, 1] - 100), atol=0.5)
    assert waist_targets(np.zeros((5, 5), bool)) is None


def test_points_from_candidates_on_a_plane_are_exact():
    rng = np.random.default_rng(0)
    rc = rng.integers(0, 100, size=(30, 2)).astype(float)
    xyz = np.c_[rc[:, 1] * 0.002, rc[:, 0] * 0.002, 1.0 + 0.001 * rc[:, 1]]
    nrm = np.tile([0.0, 0.0, -1.0], (30, 1))
    p, n = points_from_candidates(np.array([[50, 40], [10, 90]]), rc, xyz, nrm)
    np.testing.assert_allclose(p, [[0.08, 0.1, 1.04], [0.18, 0.02, 1.09]], atol=1e-5)
    np.testing.assert_allclose(n, [[0, 0, -1], [0, 0, -1]], atol=1e-6)


def _candidates():
    rr, cc = np.meshgrid(np.arange(40, 170, 10), np.arange(40, 170, 10), indexing="ij")
    rc = np.c_[rr.ravel(), cc.ravel()]
    xyz = np.c_[rc[:, 1] * 0.002, rc[:, 0] * 0.002, np.ones(len(rc))].astype(np.float32)
    nrm = np.tile([0.0, 0.0, -1.0], (len(rc), 1)).astype(np.float32)
    return rc, np.ones(len(rc), np.float32), xyz, nrm


def test_select_grasps_improved_and_paper():
    m = _neck_mask().astype(np.uint8) * np.uint8(L.LABEL_CODES[L.NECK_SHIRT])
    rc, sc, xyz, nrm = _candidates()
    imp = select_grasps(m, rc, sc, xyz, nrm, ring_px=15, method="improved")
    expect = np.rint(neck_targets(m > 0, L.NECK_SHIRT, rc)).astype(int)
    np.testing.assert_array_equal(imp.rc, expect)
    assert imp.indices == () and imp.xyz.shape == (2, 3) and np.isfinite(imp.xyz).all()
    pap = select_grasps(m, rc, sc, xyz, nrm, ring_px=15, method="paper")
    assert len(pap.indices) == 2
    np.testing.assert_array_equal(pap.rc, rc[list(pap.indices)])
    with pytest.raises(ValueError, match="method"):
        select_grasps(m, rc, sc, xyz, nrm, method="best")


def test_select_grasps_improved_without_opening_takes_the_region_frame():
    # a neck mask without a hole: the region's own frame gives the points, not the paper's rule
    m = np.zeros((200, 200), np.uint8)
    m[80:120, 70:130] = L.LABEL_CODES[L.NECK_TSHIRT]
    rc, sc, xyz, nrm = _candidates()
    a = select_grasps(m, rc, sc, xyz, nrm, ring_px=15, method="improved")
    expect = np.rint(neck_targets(m > 0, L.NECK_TSHIRT, rc)).astype(int)
    np.testing.assert_array_equal(a.rc, expect)
    assert a.indices == ()
    # without the region frame (min_opening 0) a mask with no opening has no targets
    assert neck_targets(m > 0, L.NECK_TSHIRT, rc, region={"min_opening": 0}) is None


def test_region_frame_of_a_band():
    m = np.zeros((200, 200), bool)
    m[90:111, 40:161] = True  # rows 90-110, columns 40-160: centre (100, 100)
    body = np.array([[190.0, 100.0]])  # the garment lies below
    centre, a, l_ax, u_ax = region_frame(m, body)
    np.testing.assert_allclose(centre, [100, 100], atol=1e-9)
    # 2 sqrt(var) of 121 columns (var (121**2 - 1) / 12, the sample variance of a band's
    # pixels, np.cov's ddof 1 over its 21 x 121 pixels)
    n = 21 * 121
    var = (121**2 - 1) / 12 * n / (n - 1)
    assert abs(a - 2 * np.sqrt(var)) < 1e-9
    np.testing.assert_allclose(np.abs(l_ax), [0, 1], atol=1e-12)
    np.testing.assert_allclose(u_ax, [-1, 0], atol=1e-12)  # away from the body
    np.testing.assert_allclose(region_frame(m, np.array([[10.0, 100.0]]))[3], [1, 0], atol=1e-12)
    assert region_frame(np.zeros((5, 5), bool)) is None
    tiny = np.zeros((5, 5), bool)
    tiny[2, 1:3] = True
    assert region_frame(tiny) is None  # fewer than 3 pixels


def test_neck_targets_from_the_region_frame_where_the_opening_is_small():
    body = np.array([[190.0, 100.0]])
    big = _neck_mask()  # opening half width 20 of the ring's ~45: the opening's frame
    _, a, _, _ = opening_frame(big, body)
    kl, ku = NECK_OFFSETS[L.NECK_SHIRT]
    np.testing.assert_allclose(
        neck_targets(big, L.NECK_SHIRT, body),
        [[100 - ku * a, 100 - kl * a], [100 - ku * a, 100 + kl * a]],
        atol=1e-9,
    )
    small = _neck_mask(hole=(4, 5))  # a gap, not the opening: the region's frame
    assert (
        opening_frame(small, body)[1] < NECK_REGION["min_opening"] * region_frame(small, body)[1]
    )
    centre, a_r, l_ax, u_ax = region_frame(small, body)
    a = NECK_REGION["scale"] * a_r
    c = centre + NECK_REGION["up"] * a_r * u_ax
    np.testing.assert_allclose(u_ax, [-1, 0], atol=1e-9)
    np.testing.assert_allclose(
        neck_targets(small, L.NECK_SHIRT, body),
        [[c[0] - ku * a, c[1] - kl * a], [c[0] - ku * a, c[1] + kl * a]],
        atol=1e-9,
    )
    # the rule's values can be given
    wide = neck_targets(small, L.NECK_SHIRT, body, region={"scale": 1.0})
    np.testing.assert_allclose(wide[1, 1] - wide[0, 1], 2 * kl * a_r, atol=1e-9)


def test_opening_frame_of_a_round_opening_takes_up_from_the_candidates():
    m = _neck_mask(outer=(35, 35), hole=(15, 15))
    body = np.array([[100.0, 190.0]])  # the garment lies to the right
    centre, a, l_ax, u_ax = opening_frame(m, body)
    np.testing.assert_allclose(u_ax, [0, -1], atol=1e-12)
    np.testing.assert_allclose(l_ax, [1, 0], atol=1e-12)
    assert abs(a - 15.0) < 0.3
    # an elongated opening keeps its own axes unless min_elongation exceeds its elongation (1.33)
    e = _neck_mask()
    below_right = np.array([[190.0, 190.0]])
    np.testing.assert_allclose(
        opening_frame(e, below_right)[3], [-1, 0], atol=1e-9
    )  # minor axis, away from body
    r = np.sqrt(0.5)
    np.testing.assert_allclose(
        opening_frame(e, below_right, min_elongation=1.5)[3], [-r, -r], atol=1e-12
    )
