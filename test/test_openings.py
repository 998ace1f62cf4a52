"""Openings of the garment mask (hole / gap candidates, waistband and neck-ring regions): exact cases."""

import cv2
import numpy as np
import pytest

from clothgrasp_ros.perception.keypart.geometry import mask_holes
from clothgrasp_ros.perception.keypart.openings import (
    hole_candidates,
    neck_ring_region,
    opening_map,
    waist_band_region,
)


def _frame_with_hole():
    m = np.zeros((40, 60), bool)
    m[5:35, 5:55] = True
    m[10:14, 10:14] = False  # 16 px hole
    m[20:30, 30:40] = False  # 100 px hole
    m[0:40, 57:] = False
    return m


def test_mask_holes_areas_centroids_and_border():
    m = _frame_with_hole()
    m[15:20, 5:7] = False  # a notch open to the outside: no hole
    lab, areas, cen = mask_holes(m)
    assert sorted(areas.tolist()) == [16, 100]
    k = int(np.argmax(areas))
    np.testing.assert_allclose(cen[k], [24.5, 34.5])
    assert (lab == k + 1).sum() == 100 and not lab[m].any()
    lab2, areas2, _ = mask_holes(m, min_area=20)
    assert areas2.tolist() == [100]


def test_mask_holes_rejects_bad_input():
    with pytest.raises(TypeError, match="mask"):
        mask_holes(np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match="min_area"):
        mask_holes(np.zeros((4, 4), bool), min_area=0)


def test_hole_candidates_largest_first_and_crack_closing():
    m = _frame_with_hole()
    np.testing.assert_array_equal(
        hole_candidates(m, min_area=10, max_holes=5, close_px=0), [[24, 34], [12, 12]]
    )  # centroids 24.5 -> rint 24 (even), 11.5 -> 12
    assert hole_candidates(m, min_area=10, max_holes=1, close_px=0).tolist() == [[24, 34]]
    # a one-pixel crack joins the big hole to the outside; closing restores it
    m[25, 5:30] = False
    assert hole_candidates(m, min_area=50, max_holes=5, close_px=0).shape == (0, 2)
    assert hole_candidates(m, min_area=50, max_holes=5, close_px=1).tolist() == [[24, 34]]


def test_opening_map_finds_narrow_gap_open_to_the_outside():
    m = np.zeros((40, 80), bool)
    m[5:35, 5:75] = True
    m[10:13, 0:60] = False  # 3-px slot open on the left: not a hole, a narrow gap
    lab, areas, _ = opening_map(m, crack_px=0, gap_px=0)
    assert len(areas) == 0
    lab, areas, cen = opening_map(m, crack_px=0, gap_px=2)
    assert len(areas) >= 1
    k = int(np.argmax(areas))
    slot = lab == k + 1
    assert slot[11, 10:60].all() and not slot[m].any()


def test_waist_band_region_spans_the_garment_along_the_opening():
    g = np.zeros((80, 200), bool)
    g[20:60, 10:190] = True
    g[25:31, 30:170] = False  # the waist opening (an interior hole, wider than the crack closing)
    region = np.zeros_like(g)
    rr, cc = np.ogrid[:80, :200]
    region[(rr - 35) ** 2 + (cc - 100) ** 2 <= 100] = True
    band = waist_band_region(g, region & g, gap_px=0, half_width_px=6)
    cols = np.nonzero(band.any(axis=0))[0]
    assert cols.min() == 10 and cols.max() == 189
    rows = np.nonzero(band.any(axis=1))[0]
    assert (
        rows.min() == 21 and rows.max() == 35
    )  # cv2.line, thickness 13, around row round(27.5) = 28
    assert not band[~g].any()
    assert waist_band_region(g, np.zeros_like(g), gap_px=0) is None


def test_neck_ring_region_encloses_the_opening():
    g = np.zeros((100, 100), bool)
    rr, cc = np.ogrid[:100, :100]
    d2 = (rr - 50) ** 2 + (cc - 50) ** 2
    g[10:90, 10:90] = True
    opening = d2 <= 15**2
    g[opening] = False
    g[50:52, 10:50] = (
        False  # a crack of missing depth joins the opening to the left edge... almost
    )
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    contour = np.stack([50 + 25 * np.sin(t), 50 + 25 * np.cos(t)], axis=1)
    region = (d2 <= 25**2) & g
    out = neck_ring_region(g, region, contour, ring_px=5, gap_px=0, crack_px=2, min_area=100)
    assert out is not None
    lab, areas, _ = mask_holes(out, 100)
    assert len(areas) == 1
    # a contour far from the opening gives None
    far = np.stack([20 + 5 * np.sin(t), 20 + 5 * np.cos(t)], axis=1)
    assert neck_ring_region(g, region, far, gap_px=0, min_area=100) is None


def test_precomputed_openings_give_the_same_answers():
    rng = np.random.default_rng(5)
    m = np.ones((120, 160), bool)
    m[:5] = m[-5:] = False
    m[:, :5] = m[:, -5:] = False
    for _ in range(12):  # holes and slots of many sizes
        r, c = rng.integers(10, 100), rng.integers(10, 140)
        h, w = rng.integers(2, 25, size=2)
        m[r : r + h, c : c + w] = False
    pre = opening_map(m, crack_px=2, gap_px=3, min_area=30)
    for min_area in (30, 100, 300):
        np.testing.assert_array_equal(
            hole_candidates(m, min_area, 5, close_px=2, gap_px=3),
            hole_candidates(m, min_area, 5, close_px=2, gap_px=3, openings=pre),
        )
    region = np.zeros_like(m)
    region[40:80, 40:120] = True
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    contour = np.stack([60 + 30 * np.sin(t), 80 + 45 * np.cos(t)], axis=1)
    a = neck_ring_region(m, region & m, contour, gap_px=3)
    b = neck_ring_region(m, region & m, contour, gap_px=3, openings=pre)
    assert (a is None and b is None) or np.array_equal(a, b)
    a = waist_band_region(m, region & m, gap_px=3)
    b = waist_band_region(m, region & m, gap_px=3, openings=pre)
    assert (a is None and b is None) or np.array_equal(a, b)


def _band_garment():
    g = np.zeros((80, 200), bool)
    g[20:60, 10:190] = True
    g[25:31, 30:170] = False  # the waist opening: 140 x 6 px, elongation ~23
    return g


def test_waist_band_region_off_the_opening_follows_the_garments_waist_opening():
    # A waist recognised from a region that touches no opening (the context or
    # the fallback gave the label): the band of the garment's waist-like opening.
    g = _band_garment()
    rr, cc = np.ogrid[:80, :200]
    region = ((rr - 50) ** 2 + (cc - 100) ** 2 <= 25) & g
    band = waist_band_region(g, region, gap_px=0, half_width_px=6)
    cols = np.nonzero(band.any(axis=0))[0]
    rows = np.nonzero(band.any(axis=1))[0]
    assert cols.min() == 10 and cols.max() == 189
    assert rows.min() == 21 and rows.max() == 35
    # The same region on a round hole (elongation 1, not waist-like): the waist opening still.
    g2 = g.copy()
    g2[45:55, 95:105] = False
    band2 = waist_band_region(
        g2, region & g2 | ((rr - 50) ** 2 + (cc - 100) ** 2 <= 49) & g2, gap_px=0, half_width_px=6
    )
    np.testing.assert_array_equal(band2, band & g2)
    # A garment without a waist-like opening: a region on the round hole gives that hole's band
    # (the previous rule); one off every opening and away from the outline gives None.
    g3 = np.zeros((80, 200), bool)
    g3[20:60, 10:190] = True
    g3[45:55, 150:160] = False
    assert (
        waist_band_region(g3, ((rr - 50) ** 2 + (cc - 155) ** 2 <= 49) & g3, gap_px=0) is not None
    )
    assert waist_band_region(g3, ((rr - 40) ** 2 + (cc - 100) ** 2 <= 25) & g3, gap_px=0) is None
    # ... and one next to the outline (row 20) the band along it, half_width_px inside.
    band3 = waist_band_region(
        g3, ((rr - 30) ** 2 + (cc - 100) ** 2 <= 25) & g3, gap_px=0, half_width_px=6
    )
    cols = np.nonzero(band3.any(axis=0))[0]
    rows = np.nonzero(band3.any(axis=1))[0]
    assert cols.min() == 10 and cols.max() == 189
    assert (
        rows.min() == 20 and rows.max() == 33
    )  # cv2.line, thickness 13, around row 20 + 6 (rows 19-33)
    # An empty region: nothing to extend.
    assert waist_band_region(g, np.zeros_like(g), gap_px=0) is None
    # The thresholds: with min_elongation above the slot's (~23) it is not waist-like either.
    # (A region in the middle: more than outline_px = 10 from the outline, off the slot.)
    middle = ((rr - 42) ** 2 + (cc - 100) ** 2 <= 9) & g
    np.testing.assert_array_equal(waist_band_region(g, middle, gap_px=0, half_width_px=6), band)
    assert waist_band_region(g, middle, gap_px=0, min_elongation=30.0) is None
    assert waist_band_region(g, middle, gap_px=0, min_length_px=200.0) is None


def test_waist_band_region_reaches_the_ends_when_the_opening_axis_is_tilted():
    # The opening's axis rises ~0.1 px per column toward the left, its centre 10 px below the
    # band's top edge (row 20): with 3 px across the axis the band stopped at column 61.
    g = np.zeros((80, 400), bool)
    g[20:60, 40:360] = True
    slot = np.zeros((80, 400), np.uint8)
    cv2.line(slot, (160, 26), (240, 34), 1, thickness=7)
    g &= ~slot.view(bool)
    rr, cc = np.ogrid[:80, :400]
    region = ((rr - 38) ** 2 + (cc - 200) ** 2 <= 100) & g
    band = waist_band_region(g, region, gap_px=0, half_width_px=6)
    cols = np.nonzero(band.any(axis=0))[0]
    assert cols.min() == 40 and cols.max() == 359
    narrow = waist_band_region(g, region, gap_px=0, half_width_px=6, side_px=3)
    assert np.nonzero(narrow.any(axis=0))[0].min() > 55


def test_march_equals_the_array_loop():
    """The numba march is the former numpy loop, step for step (random masks, axes, gaps)."""
    from clothgrasp_ros.perception.keypart.openings import _march

    def reference(solid, centre, axis, sign, side_px, max_gap_px):
        H, W = solid.shape
        perp = np.array([-axis[1], axis[0]])
        offsets = np.arange(-side_px, side_px + 1, dtype=np.float64)
        t, last, miss = 0.0, 0.0, 0
        while miss <= max_gap_px and t < H + W:
            t += 1.0
            p = centre + sign * t * axis
            q = np.rint(p[None, :] + offsets[:, None] * perp[None, :]).astype(int)
            ok = (q[:, 0] >= 0) & (q[:, 0] < H) & (q[:, 1] >= 0) & (q[:, 1] < W)
            if ok.any() and solid[q[ok, 0], q[ok, 1]].any():
                miss, last = 0, t
            else:
                miss += 1
        return last

    rng = np.random.default_rng(2)
    for trial in range(40):
        solid = np.zeros((60, 90), bool)
        r0, c0 = rng.integers(0, 40), rng.integers(0, 60)
        solid[r0 : r0 + rng.integers(3, 20), c0 : c0 + rng.integers(10, 30)] = True
        solid &= rng.random(solid.shape) < 0.8  # gaps
        ang = rng.uniform(0, 2 * np.pi)
        axis = np.array([np.sin(ang), np.cos(ang)])
        centre = np.array([rng.uniform(0, 60), rng.uniform(0, 90)])
        for sign in (-1.0, 1.0):
            for side, gap in ((0, 0), (3, 2), (10, 8)):
                assert _march(solid, centre, axis, sign, side, gap) == reference(
                    solid, centre, axis, sign, side, gap
                )
