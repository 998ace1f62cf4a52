"""Grasp points lie on the garment and away from the image border (grasp.select_grasps with
``allowed`` and ``border_px``; grasp.keep_on_garment), by hand and as a property."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clothgrasp_ros.perception import labels as L
from clothgrasp_ros.perception.grasp.select import (
    BORDER_PX,
    keep_on_garment,
    move_inside,
    select_grasps,
)

H, W = 120, 160


def test_keep_on_garment_moves_only_the_bad_points():
    allowed = np.zeros((H, W), bool)
    allowed[20:100, 30:130] = True
    cand = np.array([[50, 40], [52, 42], [60, 120]])
    pts = np.array([[50, 35], [5, 5], [60, 140]])  # on the garment; border; off the garment
    out = keep_on_garment(pts, cand, (H, W), allowed)
    np.testing.assert_array_equal(out, [[50, 35], [50, 40], [60, 120]])
    # two bad points whose nearest candidate is the same one: the second takes the next
    out = keep_on_garment(np.array([[50, 10], [50, 12]]), cand, (H, W), allowed)
    np.testing.assert_array_equal(out, [[50, 40], [52, 42]])
    # without a garment mask only the border band counts
    out = keep_on_garment(np.array([[3, 80], [60, 140]]), cand, (H, W), None)
    np.testing.assert_array_equal(out, [[50, 40], [60, 140]])


def test_move_inside_moves_the_bad_points_the_least():
    allowed = np.zeros((H, W), bool)
    allowed[20:100, 30:130] = True
    pts = np.array([[50, 35], [50, 25], [60, 140], [2, 60], [10, 20]])
    out = move_inside(pts, (H, W), allowed)
    # on it: kept; 5 px left of it: its left column; beyond its right side: its last
    # column; above it: its first row; beyond its corner: the corner
    np.testing.assert_array_equal(out, [[50, 35], [50, 30], [60, 129], [20, 60], [20, 30]])
    # without a garment mask only the border band counts
    out = move_inside(np.array([[3, 80], [60, 155], [60, 80]]), (H, W), None)
    np.testing.assert_array_equal(out, [[BORDER_PX, 80], [60, W - 1 - BORDER_PX], [60, 80]])
    # nothing allowed: unchanged
    out = move_inside(pts, (H, W), np.zeros((H, W), bool))
    np.testing.assert_array_equal(out, pts)


def test_move_inside_equals_the_whole_frame_search():
    """The window searched first gives the whole frame's nearest pixel, ties included."""
    import cv2

    from clothgrasp_ros.perception.grasp.select import _allowed_at

    rng = np.random.default_rng(11)
    for k in range(200):
        h, w = int(rng.integers(20, 300)), int(rng.integers(20, 400))
        m = np.zeros((h, w), np.uint8)
        for _ in range(int(rng.integers(0, 4))):
            centre = (int(rng.integers(0, w)), int(rng.integers(0, h)))
            axes = (int(rng.integers(2, 150)), int(rng.integers(2, 120)))
            cv2.ellipse(m, centre, axes, float(rng.integers(0, 180)), 0, 360, 1, -1)
        allowed = m.view(bool) if k % 5 else None
        pts = np.column_stack([rng.integers(0, h, 3), rng.integers(0, w, 3)])
        b = int(rng.integers(0, 12))
        band = np.zeros((h, w), bool)
        band[b : h - b, b : w - b] = True
        if allowed is not None:
            band &= allowed
        free, ref = np.argwhere(band), pts.copy()
        for i in np.flatnonzero(~_allowed_at(pts, (h, w), allowed, b)):
            if len(free):
                ref[i] = free[int(np.argmin(((free - pts[i]) ** 2).sum(1)))]
        np.testing.assert_array_equal(move_inside(pts, (h, w), allowed, b), ref)


def test_improved_points_off_the_garment_move_to_its_nearest_pixel():
    """A neck as wide as the garment: the improved rule's points (the opening's frame)
    fall beyond the garment's top corners; nearest_pixel moves them 4 px (the margin)
    inside the corners, nearest_candidate onto the wrinkles 50 px below."""
    garment = np.zeros((H, W), bool)
    garment[40:110, 62:98] = True
    label_mask = np.zeros((H, W), np.uint8)
    label_mask[42:62, 62:98] = L.LABEL_CODES[L.NECK_SHIRT]
    label_mask[46:56, 66:94] = 0  # the opening
    rc = np.array([[95, 70], [95, 90], [100, 80]])
    xyz = np.column_stack([rc[:, 1] * 1e-3, rc[:, 0] * 1e-3, np.ones(3)]).astype(np.float32)
    normals = np.tile(np.float32([0, 0, -1]), (3, 1))
    scores = np.ones(3, np.float32)
    args = (label_mask, rc, scores, xyz, normals)
    far = select_grasps(*args, allowed=garment, margin_px=4)
    near = select_grasps(*args, allowed=garment, margin_px=4, inside="nearest_pixel")
    np.testing.assert_array_equal(far.rc, [[95, 70], [95, 90]])
    np.testing.assert_array_equal(near.rc, [[44, 66], [44, 93]])
    assert np.isfinite(near.xyz).all()  # 3D from the nearest candidates, as before
    with pytest.raises(ValueError, match="inside must be one of"):
        select_grasps(*args, inside="nearest")


def _scene(rng):
    """A garment rectangle touching the image's left border, a neck region on it, and
    wrinkle candidates all over the image (on and off the garment, in the border band)."""
    garment = np.zeros((H, W), bool)
    r0, c1 = rng.integers(10, 40), rng.integers(90, 150)
    garment[r0 : H - rng.integers(0, 30), 0:c1] = True
    label_mask = np.zeros((H, W), np.uint8)
    rr, cc = rng.integers(r0 + 5, r0 + 40), rng.integers(5, 60)
    label_mask[rr : rr + 20, cc : cc + 25] = L.LABEL_CODES[L.NECK_SHIRT]
    n = int(rng.integers(2, 60))
    rc = np.stack([rng.integers(0, H, n), rng.integers(0, W, n)], 1)
    scores = rng.random(n).astype(np.float32)
    xyz = np.column_stack([rc[:, 1] * 1e-3, rc[:, 0] * 1e-3, np.ones(n)]).astype(np.float32)
    normals = np.tile(np.float32([0, 0, -1]), (n, 1))
    return garment, label_mask, rc, scores, xyz, normals


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    method=st.sampled_from(["improved", "paper"]),
    inside=st.sampled_from(["nearest_candidate", "nearest_pixel"]),
)
def test_grasp_points_always_on_the_garment_and_off_the_border(seed, method, inside):
    rng = np.random.default_rng(seed)
    garment, label_mask, rc, scores, xyz, normals = _scene(rng)
    g = select_grasps(
        label_mask, rc, scores, xyz, normals, method=method, allowed=garment, inside=inside
    )
    assert len(g.rc) in (0, 2)
    for r, c in g.rc:
        assert BORDER_PX <= r < H - BORDER_PX and BORDER_PX <= c < W - BORDER_PX, (r, c)
        assert garment[r, c], (r, c)


def test_no_allowed_candidate_no_grasp():
    rng = np.random.default_rng(3)
    garment, label_mask, rc, scores, xyz, normals = _scene(rng)
    g = select_grasps(label_mask, rc, scores, xyz, normals, allowed=np.zeros((H, W), bool))
    assert len(g.rc) == 0
    with pytest.raises(ValueError, match="allowed must have shape"):
        select_grasps(label_mask, rc, scores, xyz, normals, allowed=np.zeros((2, 2), bool))


def test_without_geometry_both_rules_give_the_papers_points(monkeypatch):
    """A neck region with no hole and the region frame off has no improved geometry: either
    rule falls back to Algorithm 2 on the candidates inside the margin, with the same answer."""
    from clothgrasp_ros.perception.grasp import improved

    monkeypatch.setitem(improved.NECK_REGION, "min_opening", 0.0)
    rng = np.random.default_rng(8)
    pairs = 0
    for _ in range(20):
        garment, label_mask, rc, scores, xyz, normals = _scene(rng)
        args = (label_mask, rc, scores, xyz, normals)
        a = select_grasps(*args, allowed=garment, margin_px=12, inside="nearest_candidate")
        b = select_grasps(*args, allowed=garment, margin_px=12, inside="nearest_pixel")
        np.testing.assert_array_equal(a.rc, b.rc)
        assert a.indices == b.indices
        pairs += len(b.rc) == 2
    assert pairs >= 10  # most scenes give a pair: the comparison is not of empty answers
