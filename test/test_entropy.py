"""Orientation entropy: the contract against a direct, obviously correct implementation.

Measured (real 640 x 480 frame robe01_1_fold, normals of ``estimate_normals``,
radius 5, bins 64, 2-core machine, median of 20): full frame 13.8 ms, garment
mask only (31 % of the frame) 5.3 ms, garment + stride 2 4.0 ms, radius 7 on
the garment 6.0 ms; skimage ``rank.entropy`` of the same bins 1.9-2.2 s.
"""

import math

import numpy as np
import pytest

from clothgrasp_ros.io.pcd import read_pcd
from clothgrasp_ros.perception.keypart.paper.entropy import (
    entropy_candidates,
    orientation_bins,
    orientation_entropy,
)


def reference_entropy(normals, radius, bins):
    """The contract, literally: loops over pixels and windows, python floats."""
    h, w, _ = normals.shape
    ids = np.full((h, w), -1, np.int64)
    for i in range(h):
        for j in range(w):
            nx, ny, nz = (float(v) for v in normals[i, j])
            if not (math.isfinite(nx) and math.isfinite(ny) and math.isfinite(nz)):
                continue
            theta = math.acos(max(-1.0, min(1.0, nz)))  # [0, pi]
            phi = math.atan2(ny, nx)  # (-pi, pi]
            ti = min(int(math.floor(theta / math.pi * bins)), bins - 1)
            pj = min(int(math.floor((phi + math.pi) / (2 * math.pi) * bins)), bins - 1)
            ids[i, j] = ti * bins + pj
    out = np.full((h, w), np.nan)
    for i in range(h):
        for j in range(w):
            win = ids[max(i - radius, 0) : i + radius + 1, max(j - radius, 0) : j + radius + 1]
            vals = win[win >= 0]
            if vals.size == 0:
                continue
            counts = {}
            for v in vals.tolist():
                counts[v] = counts.get(v, 0) + 1
            n = vals.size
            out[i, j] = -sum(c / n * math.log(c / n) for c in counts.values())
    return out


def random_normals(rng, h, w, nan_fraction=0.2, clustered=False):
    if clustered:  # few distinct orientations: repeated bins, low entropies, zeros
        base = rng.normal(size=(4, 3))
        n = base[rng.integers(0, 4, size=(h, w))] + 0.05 * rng.normal(size=(h, w, 3))
    else:
        n = rng.normal(size=(h, w, 3))
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    n = n.astype(np.float32)
    n[rng.random((h, w)) < nan_fraction] = np.nan
    return n


@pytest.mark.parametrize("radius", [0, 1, 3])
@pytest.mark.parametrize("bins", [2, 8, 64])
@pytest.mark.parametrize("clustered", [False, True])
def test_matches_reference(radius, bins, clustered):
    rng = np.random.default_rng(100 * radius + bins + clustered)
    for h, w in [(9, 13), (1, 7), (6, 1), (17, 11)]:
        n = random_normals(rng, h, w, clustered=clustered)
        ours = orientation_entropy(n, radius, bins=bins)
        ref = reference_entropy(n, radius, bins)
        assert ours.dtype == np.float32 and ours.shape == (h, w)
        np.testing.assert_array_equal(np.isnan(ours), np.isnan(ref))
        np.testing.assert_allclose(ours, ref, rtol=1e-6, atol=1e-6)


def test_large_image_threads_match_reference():
    rng = np.random.default_rng(7)
    n = random_normals(rng, 70, 90, nan_fraction=0.4, clustered=True)
    np.testing.assert_allclose(
        orientation_entropy(n, 2, bins=8), reference_entropy(n, 2, 8), rtol=1e-6, atol=1e-6
    )


def test_mask_and_stride_equal_full_where_computed():
    rng = np.random.default_rng(3)
    n = random_normals(rng, 80, 70, nan_fraction=0.3)
    full = orientation_entropy(n, 3, bins=64)
    mask = np.zeros((80, 70), bool)
    mask[10:40, 5:30] = True
    mask[60, :] = True
    mask[::7, 50] = True
    for stride in (1, 2, 5):
        part = orientation_entropy(n, 3, bins=64, mask=mask, stride=stride)
        want = mask.copy()
        grid = np.zeros_like(want)
        grid[::stride, ::stride] = True
        want &= grid
        assert np.isnan(part[~want]).all()
        np.testing.assert_allclose(part[want], full[want], rtol=1e-6, atol=1e-6)
    s3 = orientation_entropy(n, 3, stride=3)
    np.testing.assert_allclose(s3[::3, ::3], full[::3, ::3], rtol=1e-6, atol=1e-6)
    assert np.isnan(s3[1::3]).all() and np.isnan(s3[:, 1::3]).all()


def test_exact_values():
    n = np.zeros((3, 3, 3), np.float32)
    n[..., 2] = -1.0  # all toward the camera: one bin
    np.testing.assert_array_equal(orientation_entropy(n, 1), np.zeros((3, 3), np.float32))
    n[0, 0] = (1.0, 0.0, 0.0)  # a second orientation at the corner
    e = orientation_entropy(n, 1)
    p = 1 / 4  # corner window: 4 normals, 1 differs
    assert e[0, 0] == pytest.approx(-(p * math.log(p) + (1 - p) * math.log(1 - p)), abs=1e-6)
    assert e[2, 2] == 0.0
    n[:] = np.nan
    assert np.isnan(orientation_entropy(n, 1)).all()


def test_bins_contract():
    # inclination 0 -> bin 0, pi -> clipped to bins-1; azimuth -pi.. -> 0,
    # pi -> clipped to bins - 1
    n = np.array(
        [[[0, 0, 1], [0, 0, -1], [-1, 0, 0], [-1, -0.0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0]]],
        np.float32,
    )
    ids = orientation_bins(n, bins=4)
    theta_bin, phi_bin = ids // 4, ids % 4
    assert theta_bin.tolist() == [[0, 3, 2, 2, 2, 2, 2]]
    # atan2(0, -1) = pi -> (2 pi)/(2 pi) * 4 = 4 -> clipped 3; atan2(-0., -1) = -pi -> 0
    assert phi_bin.tolist()[0][2:] == [3, 0, 2, 3, 1]
    # n_z slightly beyond 1 (rounding) is clipped, not NaN
    assert orientation_bins(np.array([[[0, 0, 1.0000001]]], np.float32), 4)[0, 0] // 4 == 0
    assert orientation_bins(np.array([[[np.nan, 0, 1]]], np.float32), 4)[0, 0] == -1


def test_input_checks():
    n = np.zeros((4, 4, 3), np.float32)
    with pytest.raises(ValueError, match="normals"):
        orientation_entropy(np.zeros((4, 4)), 1)
    with pytest.raises(TypeError, match="normals"):
        orientation_entropy(np.zeros((4, 4, 3), int), 1)
    with pytest.raises(ValueError, match="radius"):
        orientation_entropy(n, -1)
    with pytest.raises(ValueError, match="radius"):
        orientation_entropy(n, 1.5)
    with pytest.raises(ValueError, match="bins"):
        orientation_entropy(n, 1, bins=0)
    with pytest.raises(ValueError, match="stride"):
        orientation_entropy(n, 1, stride=0)
    with pytest.raises(ValueError, match="mask"):
        orientation_entropy(n, 1, mask=np.ones((3, 3), bool))


def test_candidates():
    e = np.zeros((30, 40), np.float32)
    e[5, 5] = 3.0
    e[20, 30] = 2.0
    e[22, 33] = 1.0  # within min_distance of (20, 30)
    e[25, 5] = 2.5  # outside the mask
    e[0, 39] = np.nan
    mask = np.ones((30, 40), bool)
    mask[25, 5] = False
    rc = entropy_candidates(e, mask, min_distance=5, max_candidates=10)
    assert rc.tolist() == [[5, 5], [20, 30]]
    assert entropy_candidates(e, mask, min_distance=2, max_candidates=10).tolist() == [
        [5, 5],
        [20, 30],
        [22, 33],
    ]
    assert entropy_candidates(e, mask, min_distance=5, max_candidates=1).tolist() == [[5, 5]]
    assert entropy_candidates(
        e, mask, min_distance=5, max_candidates=10, threshold_abs=2.5
    ).tolist() == [[5, 5]]
    assert entropy_candidates(e, np.zeros_like(mask), 5, 10).shape == (0, 2)
    assert entropy_candidates(np.full((5, 5), np.nan), np.ones((5, 5), bool), 1, 5).shape == (0, 2)
    assert entropy_candidates(np.zeros((5, 5)), np.ones((5, 5), bool), 1, 5).shape == (
        0,
        2,
    )  # flat
    with pytest.raises(ValueError, match="mask"):
        entropy_candidates(e, mask[:3], 5, 10)
    with pytest.raises(ValueError, match="min_distance"):
        entropy_candidates(e, mask, 0, 10)


def _rank_entropy_nats(normals, radius, bins):
    """Independent reference: scikit-image's rank entropy (bits) of the joint bin
    image, invalid normals excluded through its mask, clipped windows."""
    import warnings

    from skimage.filters.rank import entropy as rank_entropy

    ids = orientation_bins(normals, bins)
    valid = ids >= 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "bad rank filter performance" for 4096 bins
        e = rank_entropy(
            np.where(valid, ids, 0).astype(np.uint16),
            np.ones((2 * radius + 1, 2 * radius + 1), np.uint8),
            mask=valid.astype(np.uint8),
        )
    return e * math.log(2.0), valid


def test_matches_skimage_rank_entropy():
    rng = np.random.default_rng(11)
    n = random_normals(rng, 60, 80, nan_fraction=0.25, clustered=True)
    ref, valid = _rank_entropy_nats(n, 5, 64)
    ours = orientation_entropy(n, 5, bins=64)
    np.testing.assert_allclose(ours[valid], ref[valid], rtol=0, atol=1e-6)


@pytest.mark.realdata
def test_real_frame_matches_skimage_rank_entropy(realdata):
    """On a real frame's normals (a 160 x 200 crop), radius 5, 64 x 64 bins.

    Full frame measured: ours 17-25 ms, skimage rank entropy 2.2 s, max diff 2.4e-7.
    """
    from clothgrasp_ros.perception.scene.normals import estimate_normals

    n = estimate_normals(read_pcd(realdata[2]).xyz)[200:360, 200:400]
    ref, valid = _rank_entropy_nats(n, 5, 64)
    ours = orientation_entropy(n, 5)
    np.testing.assert_allclose(ours[valid], ref[valid], rtol=0, atol=1e-6)
    assert np.isfinite(ours[valid]).all() and ours[valid].max() > 2.0


@pytest.mark.parametrize("min_distance", [1, 2, 5])
def test_candidates_equal_skimage_peak_local_max(min_distance):
    from skimage.feature import peak_local_max

    rng = np.random.default_rng(min_distance)
    for trial in range(5):
        e = np.round(rng.random((40, 50)) * 6) / 2  # plateaus and ties
        e[rng.random(e.shape) < 0.1] = np.nan
        mask = np.ones(e.shape, bool)
        if trial % 2:
            mask[:, :20] = False
        ok = mask & np.isfinite(e)
        img = np.where(ok, e, np.nanmin(e) - 1.0)
        for cap in (3, 50):
            ref = peak_local_max(
                img,
                min_distance=min_distance,
                threshold_abs=0.0,
                exclude_border=False,
                num_peaks=cap,
            )
            ref = ref[ok[ref[:, 0], ref[:, 1]]]
            ours = entropy_candidates(e, mask, min_distance=min_distance, max_candidates=cap)
            assert ours.tolist() == ref.tolist()


def test_only_equals_the_other_normals_set_to_nan():
    rng = np.random.default_rng(11)
    n = random_normals(rng, 60, 50, nan_fraction=0.2)
    only = rng.random((60, 50)) < 0.6
    only[20:40, 10:30] = True
    masked = np.where(only[..., None], n, np.nan).astype(np.float32)
    for mask, stride in ((None, 1), (only, 2), (only, 1)):
        ours = orientation_entropy(n, 3, bins=64, mask=mask, stride=stride, only=only)
        ref = orientation_entropy(masked, 3, bins=64, mask=mask, stride=stride)
        np.testing.assert_array_equal(ours.view(np.uint32), ref.view(np.uint32))
    # every normal outside ``only``: no window holds one
    assert np.isnan(orientation_entropy(n, 2, only=np.zeros((60, 50), bool))).all()
    with pytest.raises(ValueError, match="only must have shape"):
        orientation_entropy(n, 2, only=np.ones((5, 5), bool))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_candidates_of_a_small_mask_equal_skimage_on_the_whole_image(dtype):
    """The maxima are searched in the mask's box only: the same peaks, order and ties as
    scikit-image's over the whole image, for masks away from and against the border."""
    from skimage.feature import peak_local_max

    rng = np.random.default_rng(5)
    boxes = [(10, 30, 15, 40), (0, 12, 0, 9), (35, 40, 44, 50), (20, 21, 25, 26), (0, 40, 30, 50)]
    for r0, r1, c0, c1 in boxes:
        e = (np.round(rng.random((40, 50)) * 6) / 2).astype(dtype)
        e[rng.random(e.shape) < 0.1] = np.nan
        mask = np.zeros(e.shape, bool)
        mask[r0:r1, c0:c1] = rng.random((r1 - r0, c1 - c0)) < 0.8
        ok = mask & np.isfinite(e)
        if not ok.any():
            continue
        img = np.where(ok, e.astype(np.float64), np.nanmin(e[ok]) - 1.0)
        for md in (1, 3):
            ref = peak_local_max(
                img, min_distance=md, threshold_abs=0.0, exclude_border=False, num_peaks=8
            )
            ref = ref[ok[ref[:, 0], ref[:, 1]]]
            ours = entropy_candidates(e, mask, min_distance=md, max_candidates=8)
            assert ours.tolist() == ref.tolist(), (r0, r1, c0, c1, md)
