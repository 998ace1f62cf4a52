"""The table's colour field and the colour evidence (perception/table_colour.py)."""

import numpy as np
import pytest

from clothgrasp_ros.perception.scene.table_colour import (
    _design,
    _least_squares,
    colour_evidence,
    rgb_to_lab,
    table_colour_model,
)

H, W = 120, 160


def _lab(l_star, a=0.0, b=0.0):
    out = np.zeros((H, W, 3), np.float32)
    out[..., 0], out[..., 1], out[..., 2] = l_star, a, b
    return out


def test_rgb_to_lab_reference_colours():
    rgb = np.array([[[255, 255, 255], [0, 0, 0], [128, 128, 128], [255, 0, 0]]], np.uint8)
    lab = rgb_to_lab(rgb)
    np.testing.assert_allclose(lab[0, 0], [100, 0, 0], atol=0.5)
    np.testing.assert_allclose(lab[0, 1], [0, 0, 0], atol=0.5)
    np.testing.assert_allclose(lab[0, 2], [53.6, 0, 0], atol=0.6)  # CIE L* of sRGB 128
    assert lab[0, 3, 1] > 60 and lab[0, 3, 2] > 50  # red: large a*, b*
    with pytest.raises(TypeError, match="uint8"):
        rgb_to_lab(rgb.astype(np.float32))
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        rgb_to_lab(np.zeros((4, 4), np.uint8))


def test_colour_evidence_exact():
    model = _lab(70.0)
    lab = _lab(70.0)
    lab[0, 0] = [70.0, 12.0, 0.0]  # chroma 12 -> 1
    lab[0, 1] = [70.0, 6.0, 8.0]  # chroma 10 -> 10/12
    lab[0, 2] = [52.0, 0.0, 0.0]  # 18 darker -> 1
    lab[0, 3] = [85.0, 0.0, 0.0]  # 15 lighter -> 1
    ev = colour_evidence(lab, model)
    np.testing.assert_allclose(ev[0, :5], [1.0, 10 / 12, 1.0, 1.0, 0.0], atol=1e-6)
    # an over-exposed table (L* 95 > 100 - 15) gives no "lighter" evidence
    bright = _lab(95.0)
    lab2 = _lab(95.0)
    lab2[0, 0] = [100.0, 0.0, 0.0]
    assert colour_evidence(lab2, bright)[0, 0] == 0
    with pytest.raises(ValueError, match="dark_scale"):
        colour_evidence(lab, model, dark_scale=0)


def _shaded_table():
    rr, cc = np.mgrid[0:H, 0:W].astype(np.float32)
    lab = _lab(60.0)
    lab[..., 0] = 60 + 10 * cc / W + 5 * (rr / H) ** 2  # smooth shading, 15 L* units
    return lab


def test_model_follows_the_shading_under_a_garment():
    truth = _shaded_table()
    lab = truth.copy()
    lab[30:90, 40:120] = [30.0, 40.0, 20.0]  # a red garment in the middle
    table = np.ones((H, W), bool)
    model = table_colour_model(lab, table, step=1)
    np.testing.assert_allclose(model, truth, atol=0.3)
    coarse = table_colour_model(lab, table, step=4)
    np.testing.assert_allclose(coarse, truth, atol=0.6)  # the field on a 4-px grid, resized


def test_flat_textile_covering_the_middle_is_not_the_table():
    # A blanket at table height covers most of the frame and most of the border ring; its
    # colour is 20 L* darker.  The border's median is the blanket's colour; the model stays the
    # table's because the blanket lies higher (the lower of the border's two colour clusters).
    lab = _lab(62.0, 0.0, 0.0)
    lab[0:115, 0:145] = [40.0, 1.0, 12.0]
    height = np.zeros((H, W), np.float32)
    height[0:115, 0:145] = 0.002  # the blanket is higher than the table by 2 mm
    by_median = table_colour_model(lab, np.ones((H, W), bool))
    assert np.abs(by_median[..., 0] - 62.0).max() > 10  # without heights: taken for the table
    model = table_colour_model(lab, np.ones((H, W), bool), height=height)
    assert np.abs(model[..., 0] - 62.0).max() < 1.0
    ev = colour_evidence(lab, model)
    assert (ev[20:100, 20:120] >= 1.0).all() and (ev[:, 150:] < 0.2).all()


def test_model_needs_table_pixels_and_checks_input():
    lab = _lab(50.0)
    assert table_colour_model(lab, np.zeros((H, W), bool)) is None
    with pytest.raises(ValueError, match="table"):
        table_colour_model(lab, np.ones((H, W + 1), bool))
    with pytest.raises(ValueError, match="step"):
        table_colour_model(lab, np.ones((H, W), bool), step=0)


def test_rgb_to_lab_is_opencv_8bit_lab_rescaled_for_every_colour():
    """All 2**24 colours would be slow; a seeded sample of 200 000 and every grey, against the
    direct float32 arithmetic, bit for bit."""
    import cv2

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(400, 500, 3), dtype=np.uint8)
    rgb[0, :256] = np.arange(256, dtype=np.uint8)[:, None]
    ref = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB).astype(np.float32)
    ref[..., 0] *= np.float32(100.0 / 255.0)
    ref[..., 1:] -= np.float32(128.0)
    out = rgb_to_lab(rgb)
    assert out.dtype == np.float32 and out.shape == rgb.shape
    np.testing.assert_array_equal(out.view(np.uint32), ref.view(np.uint32))


def test_least_squares_equals_lstsq_and_falls_back_on_a_line():
    rng = np.random.default_rng(3)
    rows, cols = rng.uniform(0, 120, 500), rng.uniform(0, 160, 500)
    a = _design(rows, cols, (120, 160))
    b = rng.normal(50.0, 10.0, (500, 3))
    np.testing.assert_allclose(
        _least_squares(a, b), np.linalg.lstsq(a, b, rcond=None)[0], rtol=0, atol=1e-9
    )
    # pixels of one row: the quadratic is not determined, lstsq's least-norm answer
    line = _design(np.full(50, 7.0), np.arange(50.0), (120, 160))
    np.testing.assert_allclose(
        _least_squares(line, b[:50]), np.linalg.lstsq(line, b[:50], rcond=None)[0], atol=1e-9
    )
