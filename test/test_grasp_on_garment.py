"""Grasp points lie on the garment and away from the image border (grasp.select_grasps with
``allowed`` and ``border_px``; grasp.keep_on_garment), by hand and as a property."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clothgrasp_ros.perception import labels as L
from clothgrasp_ros.perception.grasp.select import BORDER_PX, keep_on_garment, select_grasps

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
@given(seed=st.integers(0, 2**31 - 1), method=st.sampled_from(["improved", "paper"]))
def test_grasp_points_always_on_the_garment_and_off_the_border(seed, method):
    rng = np.random.default_rng(seed)
    garment, label_mask, rc, scores, xyz, normals = _scene(rng)
    g = select_grasps(label_mask, rc, scores, xyz, normals, method=method, allowed=garment)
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
