"""The geometry of a mask computed on its bounding box equals the whole frame's, bit for bit.

``mask_holes``, ``opening_map`` and Algorithm 2's ring work on the mask's
bounding box grown by what each operation reaches (``padded_box``); the
references below are the whole-frame code they replaced.  Seeded random masks
of odd and even sizes, touching the image border or not, with holes, gaps and
speckle.
"""

import cv2
import numpy as np
import pytest

from clothgrasp_ros.perception.grasp import paper as grasp_paper
from clothgrasp_ros.perception.keypart import geometry
from clothgrasp_ros.perception.keypart.geometry import (
    frame_centroids_rc,
    mask_holes,
    opening_frame,
    padded_box,
)
from clothgrasp_ros.perception.keypart.openings import opening_map


# ------------------------------------------------------------ references
def _holes_full_frame(m, min_area=1):
    """mask_holes as it was: OpenCV's labelling of the whole inverted frame."""
    H, W = m.shape
    n, lab, stats, cen = cv2.connectedComponentsWithStats((~m).view(np.uint8), connectivity=4)
    x, y, w, h, a = (stats[:, i] for i in range(5))
    keep = (x > 0) & (y > 0) & (x + w < W) & (y + h < H) & (a >= int(min_area))
    keep[0] = False
    idx = np.flatnonzero(keep)
    lut = np.zeros(n, np.int32)
    lut[idx] = np.arange(1, len(idx) + 1, dtype=np.int32)
    return lut[lab], a[idx].astype(np.int64), cen[idx][:, ::-1].astype(np.float64)


def _openings_full_frame(m, crack_px, gap_px, min_area):
    """opening_map as it was: closings and labelling of the whole frame."""
    g1 = m
    if crack_px > 0:
        k = 2 * crack_px + 1
        g1 = cv2.morphologyEx(m.view(np.uint8), cv2.MORPH_CLOSE, np.ones((k, k), np.uint8))
        g1 = g1.view(bool)
    holes, _, _ = _holes_full_frame(g1, 1)
    openings = (holes > 0) & ~m
    if gap_px > 0:
        k = 2 * gap_px + 1
        g2 = cv2.morphologyEx(m.view(np.uint8), cv2.MORPH_CLOSE, np.ones((k, k), np.uint8))
        openings |= g2.view(bool) & ~m
    n, lab, stats, cen = cv2.connectedComponentsWithStats(openings.view(np.uint8), connectivity=8)
    a = stats[:, cv2.CC_STAT_AREA]
    keep = a >= min_area
    keep[0] = False
    idx = np.flatnonzero(keep)
    lut = np.zeros(n, np.int32)
    lut[idx] = np.arange(1, len(idx) + 1, dtype=np.int32)
    return lut[lab], a[idx].astype(np.int64), cen[idx][:, ::-1].astype(np.float64)


def _random_masks(seed, count, size=(160, 200)):
    """Rings, blobs and speckle; some reach past the image border."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        H, W = int(rng.integers(5, size[0])), int(rng.integers(5, size[1]))
        m = np.zeros((H, W), np.uint8)
        for _ in range(int(rng.integers(0, 7))):
            centre = (int(rng.integers(-10, W + 10)), int(rng.integers(-10, H + 10)))
            axes = (int(rng.integers(2, 60)), int(rng.integers(2, 40)))
            cv2.ellipse(
                m, centre, axes, float(rng.integers(0, 180)), 0, 360, 1, int(rng.integers(-1, 12))
            )
        if i % 4 == 0:
            m[rng.random((H, W)) < 0.1] = 0
        if i % 7 == 0:
            m |= (rng.random((H, W)) < 0.2).astype(np.uint8)
        out.append(m.view(bool))
    out += [np.zeros((9, 11), bool), np.ones((9, 11), bool)]
    return out


def _assert_same(got, ref):
    for g, r in zip(got, ref):
        assert g.dtype == r.dtype and g.shape == r.shape
        np.testing.assert_array_equal(g, r)


# ------------------------------------------------------------------ tests
def test_padded_box_grows_clips_and_starts_even():
    m = np.zeros((10, 12), bool)
    m[5, 7] = True
    assert padded_box(m, 0) == (slice(4, 6), slice(6, 8))  # moved back to an even start
    assert padded_box(m, 2) == (slice(2, 8), slice(4, 10))
    assert padded_box(m, 9) == (slice(0, 10), slice(0, 12))  # clipped to the image
    assert padded_box(np.zeros((3, 3), bool), 1) is None


def test_frame_centroids_equal_labelling_the_whole_frame():
    m = np.zeros((40, 50), np.uint8)
    cv2.circle(m, (31, 17), 5, 1, -1)
    cv2.rectangle(m, (3, 29), (10, 36), 1, -1)
    _, _, stats, cen = cv2.connectedComponentsWithStats(m, connectivity=8)
    _, _, cstats, ccen = cv2.connectedComponentsWithStats(m[11:, 3:], connectivity=8)
    got = frame_centroids_rc(ccen[1:], cstats[1:, cv2.CC_STAT_AREA], 11, 3)
    np.testing.assert_array_equal(got, cen[1:, ::-1])


@pytest.mark.parametrize("seed", [0, 1])
def test_mask_holes_equal_the_whole_frame_reference(seed):
    for m in _random_masks(seed, 150):
        for min_area in (1, 20):
            _assert_same(mask_holes(m, min_area), _holes_full_frame(m, min_area))


@pytest.mark.parametrize("seed", [2, 3])
def test_opening_map_equals_the_whole_frame_reference(seed):
    rng = np.random.default_rng(seed)
    for m in _random_masks(seed, 120, size=(200, 240)):
        for crack_px, gap_px in ((0, 0), (2, 0), (2, 7), (0, 4), (3, 7)):
            min_area = int(rng.integers(1, 40))
            got = opening_map(m, crack_px=crack_px, gap_px=gap_px, min_area=min_area)
            _assert_same(got, _openings_full_frame(m, crack_px, gap_px, min_area))


def _whole_frame(mask, pad):
    return (slice(0, mask.shape[0]), slice(0, mask.shape[1]))


def test_opening_frame_equals_the_whole_frame(monkeypatch):
    masks = [m for m in _random_masks(4, 120) if m.any()]
    got = [opening_frame(m) for m in masks]
    monkeypatch.setattr(geometry, "padded_box", _whole_frame)
    ref = [opening_frame(m) for m in masks]
    assert sum(r is not None for r in ref) > 20  # the masks have openings to frame
    for g, r in zip(got, ref):
        assert (g is None) == (r is None)
        if r is not None:
            for a, b in zip(g, r):
                np.testing.assert_array_equal(a, b)


def test_neck_ring_on_the_box_equals_the_whole_frame(monkeypatch):
    rng = np.random.default_rng(5)
    cases = []
    for m in _random_masks(5, 120):
        if not m.any():
            continue
        H, W = m.shape
        cand = np.column_stack([rng.integers(0, H, 40), rng.integers(0, W, 40)])
        cases.append((cand, m, int(rng.integers(1, 25)), rng.random(40)))
    got = [grasp_paper.select_grasp_neck(c, m, ring_px=r, scores=s) for c, m, r, s in cases]
    monkeypatch.setattr(grasp_paper, "padded_box", _whole_frame)
    ref = [grasp_paper.select_grasp_neck(c, m, ring_px=r, scores=s) for c, m, r, s in cases]
    assert sum(r is not None for r in ref) > 20  # pairs were found, not only None
    assert got == ref
