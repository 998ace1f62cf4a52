"""Vesselness: parity with skimage.filters.frangi, NaN filling, ridge polarity.

Measured (real 640 x 480 frame robe01_1_fold, NaN-filled float32 depth in
metres, sigmas (2, 3, 4, 5, 6), 2-core machine, median of 20): ours 19.4 ms,
skimage 310 ms (x16); float64: 111 ms against 423 ms.  With ``where`` = the
garment (29 real frames, sigmas (2, 3, 4, 5), depth in mm, one thread,
median): 23 ms CPU against 33 ms for the whole frame.
"""

import numpy as np
import pytest
import skimage.filters

from clothgrasp_ros.io.pcd import read_pcd
from clothgrasp_ros.perception.wrinkles.vesselness import (
    fill_nan,
    frangi,
    gaussian_kernel1d,
)


def _images():
    rng = np.random.default_rng(4)
    yield rng.normal(size=(7, 9))  # smaller than the kernels: multiple reflections
    yield rng.normal(size=(40, 53))
    r, c = np.mgrid[:48, :64]
    yield np.exp(-((c - 30.5 - 0.2 * r) ** 2) / 8.0) + 0.01 * rng.normal(size=r.shape)
    yield np.zeros((16, 16))  # gamma falls back to 1


@pytest.mark.parametrize("sigmas", [(1,), (0.5, 1.5), (1, 2, 3), (2.5, 4)])
@pytest.mark.parametrize("black_ridges", [True, False])
def test_float64_parity_exact(sigmas, black_ridges):
    for img in _images():
        ours = frangi(img, sigmas, black_ridges=black_ridges)
        ref = skimage.filters.frangi(img, sigmas, black_ridges=black_ridges)
        assert ours.dtype == ref.dtype == np.float64
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-11)


def test_parameters_parity():
    img = np.random.default_rng(1).normal(size=(32, 32))
    for kw in (dict(beta=0.8), dict(gamma=0.3), dict(alpha=0.1, beta=0.3, gamma=2.0)):
        np.testing.assert_allclose(
            frangi(img, (1, 2), **kw),
            skimage.filters.frangi(img, (1, 2), **kw),
            rtol=0,
            atol=1e-11,
        )


def test_integer_input_like_skimage():
    img = (np.random.default_rng(2).random((24, 30)) * 200).astype(np.uint8)
    ours = frangi(img, (1, 2))
    ref = skimage.filters.frangi(img, (1, 2))
    assert ours.dtype == ref.dtype
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-11)


def test_float32_parity_design_criterion():
    for img in _images():
        img = img.astype(np.float32)
        ours = frangi(img, (1, 2, 3))
        ref = skimage.filters.frangi(img, (1, 2, 3))
        assert ours.dtype == np.float32
        diff = np.abs(ours.astype(np.float64) - ref)
        assert np.percentile(diff, 99.9) <= 1e-3 and diff.max() <= 5e-2


def test_kernel_equals_scipy():
    from scipy.ndimage._filters import _gaussian_kernel1d

    for sigma, order, radius in [(0.7, 0, 70), (2.1, 1, 17), (4.24, 0, 34), (3.0, 1, 24)]:
        np.testing.assert_array_equal(
            gaussian_kernel1d(sigma, order, radius), _gaussian_kernel1d(sigma, order, radius)[::-1]
        )


def test_synthetic_ridge_polarity():
    """A wrinkle raised towards the camera is a line of smaller depth: a dark ridge."""
    r, c = np.mgrid[:80, :100]
    # metres, ridge along col 50 whose height varies along it (on a perfectly
    # straight ridge lambda1 is exactly 0 and skimage's polarity test, which
    # relies on |lambda1| / 1e-10 being large, cannot act)
    depth = 1.0 - 0.006 * (1 + 0.3 * np.sin(r / 5.0)) * np.exp(-((c - 50.0) ** 2) / (2 * 2.5**2))
    depth = depth.astype(np.float32)
    v = frangi(depth, (2, 3, 4), black_ridges=True)
    core = v[20:60]
    assert (np.argmax(core, axis=1) == 50).all()
    assert core[:, 50].min() > 0.4
    # the wrong polarity gives zero on the ridge line (its flanks are convex)
    v_bright = frangi(depth, (2, 3, 4), black_ridges=False)
    assert v_bright[20:60, 48:53].max() < 1e-6
    # a valley (a fold away from the camera) is the opposite polarity
    assert frangi(2 - depth, (2, 3, 4), black_ridges=True)[20:60, 48:53].max() < 1e-6
    np.testing.assert_allclose(frangi(2 - depth, (2, 3, 4), black_ridges=False), v, atol=1e-3)


def test_input_checks():
    with pytest.raises(ValueError, match="image"):
        frangi(np.zeros((3, 3, 3)), (1,))
    with pytest.raises(ValueError, match="finite"):
        frangi(np.full((8, 8), np.nan), (1,))
    with pytest.raises(ValueError, match="sigmas"):
        frangi(np.zeros((8, 8)), ())
    with pytest.raises(ValueError, match="sigmas"):
        frangi(np.zeros((8, 8)), (0,))
    with pytest.raises(ValueError, match="beta"):
        frangi(np.zeros((8, 8)), (1,), beta=0)
    with pytest.raises(TypeError, match="image"):
        frangi(np.zeros((8, 8), complex), (1,))


def test_fill_nan():
    d = np.arange(48, dtype=np.float32).reshape(6, 8)
    d[2:4, 3:5] = np.nan
    out = fill_nan(d)
    assert out.dtype == np.float32 and np.isfinite(out).all()
    ok = np.isfinite(d)
    np.testing.assert_array_equal(out[ok], d[ok])
    # holes take values within the range of their neighbours
    assert (out[2:4, 3:5] >= d[1:5, 2:6][np.isfinite(d[1:5, 2:6])].min()).all()
    assert (out[2:4, 3:5] <= d[1:5, 2:6][np.isfinite(d[1:5, 2:6])].max()).all()
    np.testing.assert_array_equal(fill_nan(np.full((4, 5), np.nan)), np.zeros((4, 5), np.float32))
    full = np.ones((5, 5), np.float64)
    np.testing.assert_array_equal(fill_nan(full), full.astype(np.float32))
    # a constant surface with a big hole stays constant
    c = np.full((64, 64), 0.9, np.float32)
    c[10:50, 5:60] = np.nan
    np.testing.assert_allclose(fill_nan(c), 0.9, atol=1e-6)
    # mask marks extra pixels as missing
    m = np.zeros(d.shape, bool)
    m[0, 0] = True
    assert 1.0 <= fill_nan(d, mask=m)[0, 0] <= 9.0  # from its neighbours 1, 8, 9, not d[0, 0] = 0
    with pytest.raises(ValueError, match="mask"):
        fill_nan(d, mask=np.zeros((2, 2), bool))
    with pytest.raises(TypeError, match="depth"):
        fill_nan(np.zeros((3, 3), int))


@pytest.mark.realdata
def test_real_frames_parity(realdata):
    """What the pipeline feeds: fill_nan(depth), float32 metres; 3 real frames.

    Against skimage on the same float32 image: the docs/design.md criterion (skimage's
    own float32 rounding reaches 0.026 against its float64 result on these frames).
    Against skimage on the float64 image (the exact values): measured max 2.0e-3,
    99.9th percentile < 1e-6.  On float64 input: measured max 3.3e-10.
    """
    sigmas = (2, 3, 4, 5, 6)
    for path in realdata[::10]:
        depth = fill_nan(read_pcd(path).depth)
        ours = frangi(depth, sigmas)
        truth = skimage.filters.frangi(depth.astype(np.float64), sigmas)
        diff = np.abs(ours - truth)
        assert np.percentile(diff, 99.9) <= 1e-5 and diff.max() <= 5e-3
        ref32 = skimage.filters.frangi(depth, sigmas)
        diff = np.abs(ours.astype(np.float64) - ref32)
        assert np.percentile(diff, 99.9) <= 1e-3 and diff.max() <= 5e-2
    ours64 = frangi(depth.astype(np.float64), sigmas)
    np.testing.assert_allclose(ours64, truth, rtol=0, atol=1e-8)  # measured 3.3e-10


def _child_frangi(_):
    img = np.random.default_rng(0).normal(size=(80, 90)).astype(np.float32)
    return float(frangi(img, (1, 2, 3)).sum())


def test_thread_pool_survives_fork():
    """The module's thread pool is made again in a forked child (else it would hang)."""
    import multiprocessing

    img = np.random.default_rng(0).normal(size=(80, 90)).astype(np.float32)
    here = float(frangi(img, (1, 2, 3)).sum())  # creates the pool in the parent
    # close() + join() rather than the context manager's terminate(): a SIGTERM
    # does not end a forked child when an earlier test left rclpy's signal
    # handlers installed in this process.
    pool = multiprocessing.get_context("fork").Pool(1)
    try:
        assert pool.map(_child_frangi, [0])[0] == here
    finally:
        pool.close()
        pool.join()


# -- where: only the pixels asked for, bit for bit --------------------------------------


def _where_cases():
    """(image, where) pairs, seeded: odd sizes, boxes touching each border, widths that are
    and are not multiples of 64 (OpenCV's SIMD tail), float32 and float64."""
    rng = np.random.default_rng(11)
    shapes = [(37, 53), (64, 128), (90, 200), (120, 192), (33, 257), (200, 64)]
    for k in range(24):
        h, w = shapes[k % len(shapes)]
        dtype = np.float32 if k % 3 else np.float64
        img = rng.normal(size=(h, w)).astype(dtype)
        where = np.zeros((h, w), bool)
        if k % 4 == 0:  # a box touching the right and bottom borders
            r0, c0 = rng.integers(0, h), rng.integers(0, w)
            where[r0:, c0:] = True
        elif k % 4 == 1:  # touching the left and top borders
            where[: rng.integers(1, h + 1), : rng.integers(1, w + 1)] = True
        else:  # an interior box
            r0, c0 = rng.integers(0, h - 1), rng.integers(0, w - 1)
            where[r0 : rng.integers(r0 + 1, h), c0 : rng.integers(c0 + 1, w)] = True
        where &= rng.random((h, w)) < 0.8
        yield img, where


@pytest.mark.parametrize("gamma", [None, 0.7])
@pytest.mark.parametrize("black_ridges", [True, False])
def test_where_bit_identical(gamma, black_ridges):
    for img, where in _where_cases():
        sigmas = (2, 3, 4, 5) if img.dtype == np.float32 else (1, 2.5)
        full = frangi(img, sigmas, gamma=gamma, black_ridges=black_ridges)
        part = frangi(img, sigmas, gamma=gamma, black_ridges=black_ridges, where=where)
        assert part.dtype == full.dtype and part.shape == full.shape
        np.testing.assert_array_equal(part[where], full[where])
        assert not part[~where].any()


def test_where_edge_cases():
    rng = np.random.default_rng(5)
    img = rng.normal(size=(40, 70)).astype(np.float32)
    none = frangi(img, (1, 2), where=np.zeros(img.shape, bool))
    assert none.dtype == np.float32 and not none.any()
    np.testing.assert_array_equal(
        frangi(img, (1, 2), where=np.ones(img.shape, bool)), frangi(img, (1, 2))
    )
    for shape in [(1, 1), (1, 6), (5, 1), (3, 5)]:  # smaller than the kernels
        tiny = rng.normal(size=shape)
        where = np.zeros(shape, bool)
        where.flat[-1] = True
        np.testing.assert_array_equal(
            frangi(tiny, (1, 2), where=where)[where], frangi(tiny, (1, 2))[where]
        )
    # a single pixel in the middle of a wide frame; a 57-tap float64 kernel (whole-frame path)
    big = rng.normal(size=(96, 320))
    where = np.zeros(big.shape, bool)
    where[50, 150] = True
    np.testing.assert_array_equal(
        frangi(big, (2, 5), where=where)[where], frangi(big, (2, 5))[where]
    )


def test_where_crop_columns():
    from clothgrasp_ros.perception.wrinkles.vesselness import _LANES, _crop_columns

    for width in (64, 640, 100, 257):
        for b0, b1 in [(0, 1), (5, 70), (60, width), (width - 1, width), (0, width)]:
            n0, n1 = _crop_columns(b0, min(b1, width), width)
            assert 0 <= n0 <= b0 and min(b1, width) <= n1 <= width
            if width % _LANES:
                assert n1 == width and n0 % _LANES == 0  # the same SIMD tail as the full width
            else:
                assert (n1 - n0) % _LANES == 0  # no SIMD tail


def test_where_input_checks():
    img = np.zeros((8, 8))
    with pytest.raises(ValueError, match="where"):
        frangi(img, (1,), where=np.zeros((8, 7), bool))
    with pytest.raises(TypeError, match="where"):
        frangi(img, (1,), where=np.zeros((8, 8), int))


@pytest.mark.realdata
def test_where_real_frames(realdata):
    """What the pipeline does: where = the garment mask, depth in mm, sigmas (2, 3, 4, 5)."""
    from clothgrasp_ros.perception.pipeline import GraspDetector

    det = GraspDetector(parallel=False)
    for path in realdata[::7]:
        prep = det.prepare(read_pcd(path))
        img = prep.depth_filled * np.float32(1000)
        full = frangi(img, (2, 3, 4, 5))
        part = frangi(img, (2, 3, 4, 5), where=prep.garment)
        np.testing.assert_array_equal(part[prep.garment], full[prep.garment])


def test_workers_same_values():
    rng = np.random.default_rng(8)
    img = rng.normal(size=(120, 150)).astype(np.float32)
    where = rng.random(img.shape) < 0.3
    ref = frangi(img, (2, 3, 4))
    for workers in (1, 3):
        np.testing.assert_array_equal(frangi(img, (2, 3, 4), workers=workers), ref)
        part = frangi(img, (2, 3, 4), where=where, workers=workers)
        np.testing.assert_array_equal(part[where], ref[where])
    with pytest.raises(ValueError, match="workers"):
        frangi(img, (1,), workers=0)
    with pytest.raises(TypeError, match="workers"):
        frangi(img, (1,), workers=1.5)
