"""The vfh+shape descriptor's region shape features on hand-built regions."""

import numpy as np
import pytest

from clothgrasp_ros.perception.keypart.paper.descriptor import (
    SHAPE_WEIGHTS,
    frame_shape_maps,
    region_shape_features,
)


def test_shape_features_exact():
    H, W = 60, 80
    g = np.zeros((H, W), bool)
    g[10:50, 10:70] = True
    g[25:35, 35:45] = False  # a 10 x 10 opening
    depth = np.full((H, W), 1.05, np.float32)
    depth[g] = 1.0
    depth[10:50, 10:20] = 0.99  # a raised band, 10 mm, on the left edge
    holes, dist = frame_shape_maps(g, close_px=0, gap_px=0, min_hole_area=10)
    assert holes.sum() == 100 and holes[25:35, 35:45].all()
    region = g.copy()
    contour = np.array([[10, 10], [10, 69], [49, 69], [49, 10]], float)
    f = region_shape_features(
        depth, region, contour, holes, dist, fx=500.0, weights=(1, 1, 1, 1, 1)
    )
    px_cm2 = (1.0 / 500.0) ** 2 * 1e4
    assert abs(f[0] - 100 * px_cm2) < 1e-9
    assert abs(f[1] - 1.0) < 1e-9  # a square opening: equal eigenvalues
    n = region.sum()
    h = -depth[region].astype(np.float64)
    assert abs(f[2] - (np.percentile(h, 95) - np.percentile(h, 50)) * 1e3) < 1e-3
    assert abs(f[2] - 10.0) < 0.01
    assert abs(f[3] - np.mean(dist[region] < 12)) < 1e-12
    assert abs(f[4] - n * px_cm2) < 1e-9
    w = region_shape_features(depth, region, contour, holes, dist, fx=500.0)
    np.testing.assert_allclose(w, f * np.asarray(SHAPE_WEIGHTS))
    assert not region_shape_features(depth, np.zeros_like(g), contour, holes, dist).any()


# -- the vfh+shape+context descriptor's context features -------------------------------------

from clothgrasp_ros.perception.keypart.paper.descriptor import (
    CONTEXT_WEIGHTS,
    PROFILE_BINS_MM,
    ContextFeatures,
    descriptor_size,
    garment_features,
    opening_features,
    region_opening_id,
)


def test_descriptor_sizes():
    assert descriptor_size("vfh") == 308
    assert descriptor_size("vfh+shape") == 313
    assert descriptor_size("vfh+shape+context") == 308 + 5 + 16 == 308 + 5 + len(CONTEXT_WEIGHTS)
    with pytest.raises(ValueError, match="descriptor must be one of"):
        descriptor_size("shape")


def test_garment_features_of_a_rectangle():
    g = np.zeros((100, 200), bool)
    g[20:80, 40:160] = True  # 60 x 120 px
    depth = np.full(g.shape, 0.5, np.float32)  # 1 mm per pixel at fx 500
    f = garment_features(g, depth, fx=500.0)
    assert abs(f[0] - 60 * 120 * 1e-6 * 100) < 1e-9  # dm^2
    # a uniform bar of side L has variance L^2 / 12 (moments of pixel centres: (L^2 - 1) / 12)
    assert abs(f[1] - 4 * np.sqrt((120**2 - 1) / 12) * 1e-3 * 10) < 1e-9
    assert abs(f[2] - 4 * np.sqrt((60**2 - 1) / 12) * 1e-3 * 10) < 1e-9
    # convex: the hull of the pixel outline (centres) is (W - 1) x (H - 1)
    assert abs(f[3] - 60 * 120 / (59 * 119)) < 1e-9
    assert not garment_features(np.zeros_like(g), depth).any()


def test_garment_features_solidity_of_an_l_shape():
    g = np.zeros((100, 100), bool)
    g[10:90, 10:30] = True
    g[70:90, 10:90] = True
    f = garment_features(g, np.full(g.shape, 0.5, np.float32), fx=500.0)
    # hull of the outline's pixel centres (x, y): (10, 10) (29, 10) (89, 70) (89, 89) (10, 89),
    # shoelace area 4441
    assert abs(f[3] - 2800 / 4441) < 1e-9


def _band_scene(band_w_px, band_h_mm, tilt_mm_per_px=0.0):
    """A 200 x 200 garment, 1 mm per pixel, with a 40 x 40 px square opening and a raised band."""
    H = W = 200
    g = np.ones((H, W), bool)
    g[80:120, 80:120] = False
    rows, cols = np.mgrid[0:H, 0:W]
    # Chebyshev distance to the opening (square rings), in pixels = mm
    d = np.maximum(np.maximum(80 - rows, rows - 119), np.maximum(80 - cols, cols - 119))
    # the tilt about the opening's middle column keeps its median depth (and so 1 mm per pixel)
    height_mm = np.where((d >= 1) & (d <= band_w_px), band_h_mm, 0.0) + tilt_mm_per_px * (
        cols - 99.5
    )
    depth = (0.5 - height_mm * 1e-3).astype(np.float64)
    opening = ~g
    return g, depth, opening


def test_opening_features_band_profile():
    g, depth, opening = _band_scene(band_w_px=20, band_h_mm=6.0)
    f = opening_features(opening, g, depth, fx=500.0)  # depth 0.5 m at the opening: 1 mm per pixel
    assert len(f) == 2 + len(PROFILE_BINS_MM) == 12
    # a square: covariance (40^2 - 1) / 12 on both axes
    assert abs(f[0] - 4 * np.sqrt((40**2 - 1) / 12) / 10) < 1e-9
    # circularity 4 pi area / perimeter^2: 1600 pixels, the outline through the pixel
    # centres 4 x 39 long
    assert abs(f[1] - 4 * np.pi * 1600 / 156**2) < 1e-9
    prof = f[2:]
    # the band covers 1-20 px (Chebyshev) around the square, the body beyond is flat (and the base
    # ring, 55-75 mm): 6 mm in the bins 0-5 ... 15-20 mm; some in 20-25 and 25-30 mm, where the
    # (Euclidean) distance of the band's corners passes 20 mm; 0 from 30 mm on
    np.testing.assert_allclose(prof[:4], 6.0, atol=1e-9)
    assert 0.5 < prof[4] < 2.0 and 0.0 < prof[5] < 0.5
    np.testing.assert_allclose(prof[6:], 0.0, atol=1e-9)


def test_opening_features_ignore_the_tilt_and_tell_wide_from_narrow_bands():
    g, depth, opening = _band_scene(band_w_px=20, band_h_mm=6.0)
    g2, depth2, _ = _band_scene(band_w_px=20, band_h_mm=6.0, tilt_mm_per_px=0.2)  # a tilted table
    np.testing.assert_allclose(
        opening_features(opening, g2, depth2, fx=500.0)[2:],
        opening_features(opening, g, depth, fx=500.0)[2:],
        atol=0.05,
    )
    gw, dw, ow = _band_scene(34, 6.0)  # a collar: 34 mm wide, 6 mm high
    gn, dn, on = _band_scene(16, 4.0)  # a rib: 16 mm, 4 mm
    wide = opening_features(ow, gw, dw, fx=500.0)
    narrow = opening_features(on, gn, dn, fx=500.0)
    assert wide[2 + 5] > 5.0 and abs(narrow[2 + 5]) < 0.1  # 25-30 mm: collar raised, rib flat


def test_opening_features_without_a_base_or_an_opening():
    g = np.ones((60, 60), bool)
    g[25:35, 25:35] = False
    depth = np.full(g.shape, 0.5)
    f = opening_features(~g, g, depth, fx=500.0)  # the garment ends before 55 mm: no base ring
    assert f[0] > 0 and not f[2:].any()
    assert not opening_features(np.zeros_like(g), g, depth).any()


def test_region_opening_id_and_context_features():
    g, depth, opening = _band_scene(band_w_px=20, band_h_mm=6.0)
    labels = np.zeros(g.shape, np.int32)
    labels[opening] = 1
    labels[5:15, 5:15] = 2  # a second opening, elsewhere
    around = np.array(
        [[70, 70], [70, 130], [130, 130], [130, 70]], float
    )  # (row, col) around opening 1
    elsewhere = np.array([[0, 0], [0, 30], [30, 30], [30, 0]], float)
    nowhere = np.array([[150, 150], [150, 190], [190, 190], [190, 150]], float)
    assert region_opening_id(around, labels) == 1
    assert region_opening_id(elsewhere, labels) == 2
    assert region_opening_id(nowhere, labels) == 0
    assert region_opening_id(np.zeros((2, 2)), labels) == 0
    ctx = ContextFeatures(g, depth, labels, fx=500.0)
    w = np.asarray(CONTEXT_WEIGHTS)
    expect = np.concatenate(
        [opening_features(labels == 1, g, depth, fx=500.0), garment_features(g, depth, fx=500.0)]
    )
    np.testing.assert_allclose(ctx(around), expect * w)
    far = ctx(nowhere)
    assert not far[:12].any()  # no opening under the region: zeros, the garment's features only
    np.testing.assert_allclose(far[12:], garment_features(g, depth, fx=500.0) * w[12:])
