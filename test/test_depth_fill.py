"""fill_nan: bit for bit the numpy formulation it replaced (kept here as the reference)."""

import cv2
import numpy as np
import pytest

from clothgrasp_ros.io.pcd import read_pcd
from clothgrasp_ros.perception.scene.depth_fill import fill_nan


def _reference_level(value, weight, levels):
    num = cv2.blur(value * weight, (3, 3), borderType=cv2.BORDER_REFLECT)
    den = cv2.blur(weight, (3, 3), borderType=cv2.BORDER_REFLECT)
    h, w = value.shape
    est = np.where(den > 0, num / np.maximum(den, 1e-12), 0).astype(np.float32)
    have = den > 0
    if have.all() or levels <= 0 or min(h, w) < 2:
        return np.where(weight > 0, value, est).astype(np.float32)
    sh, sw = (h + 1) // 2, (w + 1) // 2
    cnum = cv2.resize(value * weight, (sw, sh), interpolation=cv2.INTER_AREA)
    cden = cv2.resize(weight, (sw, sh), interpolation=cv2.INTER_AREA)
    cval = np.where(cden > 0, cnum / np.maximum(cden, 1e-12), 0).astype(np.float32)
    coarse = _reference_level(cval, (cden > 0).astype(np.float32), levels - 1)
    up = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
    est = np.where(have, est, up)
    return np.where(weight > 0, value, est).astype(np.float32)


def _reference(depth, mask=None, max_iterations=64):
    d = np.asarray(depth).astype(np.float32)
    valid = np.isfinite(d)
    if mask is not None:
        valid &= ~np.asarray(mask, bool)
    if valid.all():
        return d
    if not valid.any():
        return np.zeros(d.shape, np.float32)
    filled = _reference_level(
        np.where(valid, d, 0).astype(np.float32), valid.astype(np.float32), max_iterations
    )
    out = d.copy()
    out[~valid] = filled[~valid]
    return out


def _same_bits(a, b):
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_bit_identical_random():
    rng = np.random.default_rng(3)
    for _ in range(300):
        h, w = rng.integers(1, 90, 2)
        dtype = np.float32 if rng.random() < 0.5 else np.float64
        d = (rng.normal(size=(h, w)) * 10 ** rng.uniform(-3, 3)).astype(dtype)
        d[rng.random((h, w)) < rng.uniform(0, 1)] = rng.choice([np.nan, np.inf, -np.inf])
        if rng.random() < 0.3:  # a large hole in a corner: several pyramid levels
            d[rng.integers(0, h) :, rng.integers(0, w) :] = np.nan
        mask = None if rng.random() < 0.5 else rng.random((h, w)) < 0.2
        levels = int(rng.choice([64, 0, 1, 3]))
        assert _same_bits(fill_nan(d, mask, levels), _reference(d, mask, levels))


def test_edge_cases():
    full = np.ones((5, 5))
    out = fill_nan(full)
    assert _same_bits(out, full.astype(np.float32))
    f32 = np.ones((4, 4), np.float32)
    assert fill_nan(f32) is not f32  # always a new array
    assert _same_bits(fill_nan(np.full((4, 5), np.nan)), np.zeros((4, 5), np.float32))
    one = np.array([[np.nan]])
    assert _same_bits(fill_nan(one), np.zeros((1, 1), np.float32))
    row = np.array([[1.0, np.nan, np.nan, np.nan, np.nan, np.nan, 5.0]])
    assert _same_bits(fill_nan(row), _reference(row))
    with pytest.raises(ValueError, match="depth"):
        fill_nan(np.zeros(3))


@pytest.mark.realdata
def test_bit_identical_real_frames(realdata):
    for path in realdata[::4]:
        depth = read_pcd(path).depth
        assert _same_bits(fill_nan(depth), _reference(depth))
        mask = ~np.isfinite(depth)
        mask[::3] = True
        assert _same_bits(fill_nan(depth, mask), _reference(depth, mask))
