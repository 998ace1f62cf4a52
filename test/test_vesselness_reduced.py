"""The vesselness on a reduced depth image (``frangi_downsample``): against the full filter.

Measured on the 29 real frames (NaN-filled depth in mm, sigmas (2, 3, 4, 5),
the garment mask, factor 2): the response's correlation with the full
filter's on the garment 0.957-0.981 (median 0.971); of the reduced filter's
wrinkle candidates, 75-98 % (median 86 %) lie within 3 px of one of the full
filter's; one thread, polo01_1: 6 ms against 33 ms.
"""

import glob

import numpy as np
import pytest
from scipy.spatial import cKDTree

from clothgrasp_ros.io.pcd import read_pcd
from clothgrasp_ros.perception.config import GraspDetectorConfig
from clothgrasp_ros.perception.pipeline import GraspDetector
from clothgrasp_ros.perception.wrinkles.candidates import wrinkle_candidates
from clothgrasp_ros.perception.wrinkles.reduced import _blocks, frangi_reduced
from clothgrasp_ros.perception.wrinkles.vesselness import frangi
from clothgrasp_ros.synth import generate_dataset


def _ridge():
    """A raised wrinkle along column 50 (metres), its height varying along it."""
    r, c = np.mgrid[:80, :100]
    depth = 1.0 - 0.006 * (1 + 0.3 * np.sin(r / 5.0)) * np.exp(-((c - 50.0) ** 2) / (2 * 2.5**2))
    return depth.astype(np.float32)


def test_factor_one_is_frangi_bit_for_bit():
    depth = _ridge() * np.float32(1000)
    where = np.zeros(depth.shape, bool)
    where[10:70, 30:90] = True
    np.testing.assert_array_equal(frangi_reduced(depth, (2, 3), 1), frangi(depth, (2, 3)))
    np.testing.assert_array_equal(
        frangi_reduced(depth, (2, 3), 1, where=where), frangi(depth, (2, 3), where=where)
    )


def test_blocks_are_block_means():
    img = np.arange(6 * 8, dtype=np.float32).reshape(6, 8)
    np.testing.assert_array_equal(_blocks(img, 2), img.reshape(3, 2, 4, 2).mean(axis=(1, 3)))
    # odd sizes: the last row and column repeated
    odd = img[:5, :7]
    padded = np.pad(odd, ((0, 1), (0, 1)), mode="edge")
    np.testing.assert_array_equal(_blocks(odd, 2), padded.reshape(3, 2, 4, 2).mean(axis=(1, 3)))


def test_ridge_found_where_the_full_filter_finds_it():
    depth = _ridge()
    full = frangi(depth, (2, 3, 4))
    red = frangi_reduced(depth, (2, 3, 4), 2)
    assert red.shape == depth.shape and red.dtype == np.float32
    core = red[20:60]
    assert (np.argmax(core, axis=1) == 50).all()
    assert core[:, 50].min() > 0.35  # full filter: 0.46
    assert np.abs(core - full[20:60]).max() < 0.2  # measured 0.13
    # the wrong polarity stays (almost) dark on the ridge line
    assert frangi_reduced(depth, (2, 3, 4), 2, black_ridges=False)[20:60, 48:53].max() < 0.02


def test_given_gamma_is_scaled_with_the_hessian():
    """The reduced image's Hessian is factor**2 the full one: the same gamma means the same."""
    depth = _ridge() * np.float32(1000)
    full = frangi(depth, (2, 3, 4), gamma=1.0)[20:60, 50]
    red = frangi_reduced(depth, (2, 3, 4), 2, gamma=1.0)[20:60, 50]
    unscaled = frangi(_blocks(depth, 2), (1, 1.5, 2), gamma=1.0)[10:30, 25]
    assert np.abs(red - full).max() < 0.05  # measured 0.04; mean 0.069 against 0.092
    assert unscaled.mean() > 3 * full.mean()  # what a gamma left unscaled would give


def test_where_odd_shapes_and_empty():
    depth = _ridge()[:77, :93]
    where = np.zeros(depth.shape, bool)
    where[10:60, 20:80] = True
    out = frangi_reduced(depth, (2, 3, 4), 2, where=where)
    assert out.shape == (77, 93) and out.dtype == np.float32
    assert not out[~where].any()
    # the pixels of where get the values of the unmasked reduced filter
    np.testing.assert_array_equal(out[where], frangi_reduced(depth, (2, 3, 4), 2)[where])
    empty = frangi_reduced(depth, (2, 3), 2, where=np.zeros(depth.shape, bool))
    assert empty.shape == depth.shape and not empty.any()
    assert frangi_reduced(depth.astype(np.float64), (2,), 3).dtype == np.float64


def test_input_checks():
    img = np.zeros((8, 8), np.float32)
    with pytest.raises(ValueError, match="factor"):
        frangi_reduced(img, (2,), 0)
    with pytest.raises(TypeError, match="factor"):
        frangi_reduced(img, (2,), 2.0)
    with pytest.raises(TypeError, match="factor"):
        frangi_reduced(img, (2,), True)
    with pytest.raises(ValueError, match="image"):
        frangi_reduced(np.zeros((4, 4, 3)), (2,), 2)
    with pytest.raises(ValueError, match="sigmas"):
        frangi_reduced(img, (), 2)
    with pytest.raises(ValueError, match="where"):
        frangi_reduced(img, (2,), 2, where=np.ones((4, 4), bool))
    with pytest.raises(TypeError, match="where"):
        frangi_reduced(img, (2,), 2, where=np.ones((8, 8), np.uint8))
    with pytest.raises(ValueError, match="frangi_downsample"):
        GraspDetectorConfig(frangi_downsample=0)


def test_real_frames_close_to_the_full_filter(realdata):
    det = GraspDetector(parallel=False)
    for path in realdata[::6]:
        prep = det.prepare(read_pcd(path))
        img = prep.depth_filled * np.float32(1000)
        m = prep.garment
        full = frangi(img, (2, 3, 4, 5), where=m)
        red = frangi_reduced(img, (2, 3, 4, 5), 2, where=m)
        assert not red[~m].any()
        assert np.corrcoef(full[m], red[m])[0, 1] > 0.93, path  # measured >= 0.957
        kw = dict(min_distance=6, max_candidates=200, threshold_rel=0.05)
        a, _ = wrinkle_candidates(full, m, **kw)
        b, _ = wrinkle_candidates(red, m, **kw)
        assert 0.7 * len(a) <= len(b) <= 1.3 * len(a), path
        near = cKDTree(a).query(b)[0] <= 3
        assert near.mean() >= 0.7, path  # measured 0.75-0.98


@pytest.mark.parametrize("factor", [1, 2, None])
def test_wrinkle_stage_uses_frangi_downsample(tmp_path, factor):
    """analyse_wrinkles filters the scaled depth with the config's factor, on the garment;
    by default (None) the reduced filter at 2."""
    generate_dataset(tmp_path, count=1, seed=3)
    config = (
        GraspDetectorConfig() if factor is None else GraspDetectorConfig(frangi_downsample=factor)
    )
    factor = factor or 2
    assert config.frangi_downsample == factor
    det = GraspDetector(config=config, parallel=False)
    frame = det.prepare(read_pcd(sorted(glob.glob(str(tmp_path / "*.pcd")))[0]))
    got = det.analyse_wrinkles(frame).vesselness
    img = frame.depth_filled.astype(np.float32) * np.float32(config.depth_scale)
    want = frangi_reduced(img, config.frangi_sigmas, factor, where=frame.garment)
    np.testing.assert_array_equal(got, want)
    if factor == 1:
        np.testing.assert_array_equal(got, frangi(img, config.frangi_sigmas, where=frame.garment))
