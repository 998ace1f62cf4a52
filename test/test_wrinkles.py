import math

import numpy as np
import pytest
from skimage.feature import peak_local_max

from clothgrasp_ros.perception.wrinkles.candidates import roughness, wrinkle_candidates


def _reference(v, mask, min_distance, max_candidates, threshold_rel, exclude_border=False):
    img = np.where(mask & np.isfinite(v), v, 0).astype(v.dtype)
    return peak_local_max(
        img,
        min_distance=min_distance,
        threshold_rel=threshold_rel,
        num_peaks=np.inf if max_candidates is None else max_candidates,
        exclude_border=exclude_border,
    )


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(
    "min_distance,max_candidates,threshold_rel,exclude_border",
    [(1, None, 0.0, False), (3, 20, 0.1, False), (5, 7, 0.3, True), (2, None, 0.5, 4)],
)
def test_equal_to_peak_local_max(
    seed, min_distance, max_candidates, threshold_rel, exclude_border
):
    rng = np.random.default_rng(seed)
    v = rng.random((60, 80))
    if seed % 2:  # quantised values: plateaus and ties exercise the spacing step
        v = np.round(v * 4) / 4
        v = v.astype(np.float32)
    mask = np.zeros(v.shape, bool)
    mask[5:55, 10:75] = True
    rc, scores = wrinkle_candidates(
        v, mask, min_distance, max_candidates, threshold_rel, exclude_border
    )
    ref = _reference(v, mask, min_distance, max_candidates, threshold_rel, exclude_border)
    assert rc.dtype == np.int64 and rc.shape[1] == 2
    np.testing.assert_array_equal(rc, ref)
    np.testing.assert_array_equal(scores, v[rc[:, 0], rc[:, 1]].astype(np.float64))
    assert np.all(np.diff(scores) <= 0)
    assert mask[rc[:, 0], rc[:, 1]].all()


def test_hand_built_peaks_sorted_and_masked():
    v = np.zeros((30, 30))
    v[5, 5] = 0.5
    v[20, 20] = 0.9
    v[10, 25] = 0.7
    v[2, 28] = 1.0  # outside the mask
    mask = np.ones_like(v, bool)
    mask[:4, 24:] = False
    rc, s = wrinkle_candidates(v, mask, min_distance=3, max_candidates=10, threshold_rel=0.0)
    np.testing.assert_array_equal(rc, [[20, 20], [10, 25], [5, 5]])
    np.testing.assert_array_equal(s, [0.9, 0.7, 0.5])
    rc, s = wrinkle_candidates(v, mask, min_distance=3, max_candidates=2, threshold_rel=0.0)
    np.testing.assert_array_equal(rc, [[20, 20], [10, 25]])
    # threshold_rel is relative to the max on the garment (0.9): 0.6 * 0.9 = 0.54 drops 0.5.
    rc, _ = wrinkle_candidates(v, mask, min_distance=3, max_candidates=None, threshold_rel=0.6)
    np.testing.assert_array_equal(rc, [[20, 20], [10, 25]])


def test_constant_or_empty_gives_no_candidates():
    rc, s = wrinkle_candidates(np.full((10, 10), 0.3), np.ones((10, 10), bool))
    assert rc.shape == (0, 2) and s.shape == (0,)
    rc, s = wrinkle_candidates(np.random.default_rng(0).random((10, 10)), np.zeros((10, 10), bool))
    assert rc.shape == (0, 2)


def test_nan_is_zero():
    v = np.zeros((20, 20))
    v[10, 10] = 0.8
    v[3, 3] = np.nan
    rc, _ = wrinkle_candidates(v, None, min_distance=2, threshold_rel=0.0)
    np.testing.assert_array_equal(rc, [[10, 10]])


def test_wrinkle_input_checks():
    v = np.zeros((5, 5))
    with pytest.raises(ValueError, match="vesselness"):
        wrinkle_candidates(np.zeros(5), None)
    with pytest.raises(ValueError, match="garment_mask"):
        wrinkle_candidates(v, np.ones((4, 5), bool))
    with pytest.raises(TypeError, match="garment_mask"):
        wrinkle_candidates(v, np.ones((5, 5), np.uint8))
    with pytest.raises(ValueError, match="min_distance"):
        wrinkle_candidates(v, None, min_distance=0)
    with pytest.raises(ValueError, match="max_candidates"):
        wrinkle_candidates(v, None, max_candidates=0)
    with pytest.raises(ValueError, match="threshold_rel"):
        wrinkle_candidates(v, None, threshold_rel=1.5)


def test_roughness_constant_is_zero_entropy():
    r = roughness(np.full((8, 8), 0.25), np.ones((8, 8), bool))
    assert r["entropy"] == 0.0
    assert r["mean"] == 0.25
    assert r["count"] == 64


def test_roughness_two_halves_is_log2():
    v = np.zeros((8, 8))
    v[:, 4:] = 0.75
    r = roughness(v, np.ones_like(v, bool), bins=64)
    assert r["entropy"] == pytest.approx(math.log(2), abs=1e-15)
    assert r["mean"] == pytest.approx(0.375, abs=1e-15)


def test_roughness_only_garment_and_bins():
    v = np.zeros((4, 4))
    v[0, :] = [0.0, 0.3, 0.6, 1.0]  # four bins of 4 (bin edges at 0.25): 0, 1, 2, 3 (1.0 clipped)
    mask = np.zeros_like(v, bool)
    mask[0, :] = True
    r = roughness(v, mask, bins=4)
    assert r["entropy"] == pytest.approx(math.log(4), abs=1e-15)
    assert r["count"] == 4
    # Two values in the same one of 2 bins, two in the other.
    assert roughness(v, mask, bins=2)["entropy"] == pytest.approx(math.log(2), abs=1e-15)
    # Data range: [0, 1] here too.
    assert roughness(v, mask, bins=4, value_range=None)["entropy"] == pytest.approx(
        math.log(4), abs=1e-15
    )
    # NaN left out; empty -> NaN.
    v[0, 0] = np.nan
    assert roughness(v, mask, bins=4)["count"] == 3
    r = roughness(v, np.zeros_like(mask), bins=4)
    assert math.isnan(r["entropy"]) and math.isnan(r["mean"]) and r["count"] == 0


def test_roughness_input_checks():
    with pytest.raises(ValueError, match="bins"):
        roughness(np.zeros((3, 3)), None, bins=0)
    with pytest.raises(ValueError, match="value_range"):
        roughness(np.zeros((3, 3)), None, value_range=(1.0, 1.0))


@pytest.mark.parametrize("seed", range(4))
def test_small_masks_equal_peak_local_max_on_the_whole_image(seed):
    """The peaks are searched in the mask's box only (exclude_border False): the same as
    scikit-image's over the whole image, for masks against the border and away from it, and
    with negative values (a threshold below 0 makes the zeros outside the mask peaks)."""
    rng = np.random.default_rng(seed)
    for r0, r1, c0, c1 in [(5, 20, 10, 30), (0, 10, 0, 12), (50, 60, 70, 80), (30, 31, 40, 41)]:
        v = np.round(rng.random((60, 80)) * 4) / 4
        if seed == 3:
            v = v - 2.0  # every value negative
        mask = np.zeros(v.shape, bool)
        mask[r0:r1, c0:c1] = rng.random((r1 - r0, c1 - c0)) < 0.8
        for md, cap, rel in ((1, None, 0.0), (3, 5, 0.2)):
            rc, _ = wrinkle_candidates(v, mask, md, cap, rel)
            np.testing.assert_array_equal(rc, _reference(v, mask, md, cap, rel))
