import numpy as np
import pytest

from clothgrasp_ros.perception.keypart.paper.contour import (
    evolve_snakes,
    keypart_region,
    keypart_regions,
    snake_matrix,
)

CENTRE = (100, 120)
R_IN, R_OUT = 12, 24


def collar_scene(noise=0.001, seed=0, H=200, W=240):
    """A garment 2 cm above a table at 1 m, with a collar: a band 1.5 cm higher
    between radii 12 and 24 px around a neck opening 1 cm lower than the garment."""
    rr, cc = np.mgrid[:H, :W]
    d = np.full((H, W), 1.0, np.float32)
    garment = (rr > 15) & (rr < H - 15) & (cc > 15) & (cc < W - 15)
    d[garment] = 0.98
    dist = np.hypot(rr - CENTRE[0], cc - CENTRE[1])
    band = (dist >= R_IN) & (dist <= R_OUT)
    d[band] = 0.965
    d[dist < R_IN] = 0.99
    d += np.random.default_rng(seed).normal(0, noise, d.shape).astype(np.float32)
    return d, garment, dist <= R_OUT, band


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


# Candidates: the entropy maxima lie on and around the collar; a contour
# within 2.5 px of the band's outer edge (r = 24) on average gives a disk IoU
# of at least (21.5 / 24)^2 = 0.80, so 0.80 means "on the edge to within about
# one smoothing width (sigma = 2)".
OFFSETS = [(0, 0), (5, -6), (-8, 8), (3, 10)]


@pytest.mark.parametrize("method", ["snake", "skimage"])
@pytest.mark.parametrize("offset", OFFSETS)
def test_region_covers_collar(method, offset):
    d, g, disk, band = collar_scene()
    cand = (CENTRE[0] + offset[0], CENTRE[1] + offset[1])
    contour, region = keypart_region(d, g, cand, crop_radius=60, method=method)
    assert contour.shape == (40, 2) and contour.dtype == np.float64
    assert region.shape == d.shape and region.dtype == bool
    assert iou(region, disk) >= 0.80
    assert (region & band).sum() / band.sum() >= 0.85
    # Closed contour inside the crop: consecutive points (and last-first) close together.
    assert np.all(np.abs(contour[:, 0] - cand[0]) <= 60) and np.all(
        np.abs(contour[:, 1] - cand[1]) <= 60
    )
    steps = np.linalg.norm(np.diff(np.vstack([contour, contour[:1]]), axis=0), axis=1)
    assert steps.max() < 10
    assert not (region & ~g).any()


def test_noisier_depth_still_found():
    d, g, disk, _ = collar_scene(noise=0.003, seed=3)
    for contour, region in keypart_regions(d, g, [(100, 120), (106, 114)]):
        assert iou(region, disk) >= 0.80


def test_fast_snake_agrees_with_skimage():
    d, g, _, _ = collar_scene()
    a, ra = keypart_region(d, g, (104, 116), method="snake")
    b, rb = keypart_region(d, g, (104, 116), method="skimage")
    # Same model, same initial points: corresponding points within a couple of pixels.
    assert np.median(np.linalg.norm(a - b, axis=1)) < 2.0
    assert iou(ra, rb) >= 0.85


def test_batch_equals_single():
    d, g, _, _ = collar_scene()
    cands = np.array([[100, 120], [95, 125], [40, 40], [150, 200]])
    batch = keypart_regions(d, g, cands)
    for (cb, rb), cand in zip(batch, cands):
        cs, rs = keypart_region(d, g, cand)
        # Equal up to BLAS rounding (matrix-matrix vs matrix-vector products).
        np.testing.assert_allclose(cb, cs, atol=0.02)
        assert (rb != rs).sum() <= 5


def test_initial_circle_order_and_crop_clipping():
    # A flat garment: no edge; the snake only shrinks (elasticity), keeping the
    # circle's order: point 0 at the right (+col), point n/4 below (+row).
    d = np.full((100, 100), 0.98, np.float32)
    contour, region = keypart_region(d, None, (50, 50), crop_radius=20, max_iter=5)
    assert contour[0, 1] > 50 and abs(contour[0, 0] - 50) < 1
    assert contour[10, 0] > 50 and abs(contour[10, 1] - 50) < 1
    # Near the image corner the contour stays in the image.
    contour, region = keypart_region(d, None, (2, 3), crop_radius=20)
    assert contour.min() >= 0 and contour[:, 0].max() <= 99 and contour[:, 1].max() <= 99


def test_no_depth_in_crop_gives_empty():
    d = np.full((80, 80), np.nan, np.float32)
    d[:, 60:] = 1.0
    contour, region = keypart_region(d, np.isfinite(d), (20, 20), crop_radius=15)
    assert contour.shape == (0, 2) and not region.any()


def test_snake_matrix_is_skimage_matrix():
    n, alpha, beta, gamma = 12, 0.02, 0.3, 0.05
    inv = snake_matrix(n, alpha, beta, gamma)
    # Pentadiagonal periodic A: row i has beta, -alpha - 4 beta, 2 alpha + 6 beta, ...
    A = np.linalg.inv(inv) - gamma * np.eye(n)
    row = np.zeros(n)
    row[[0, 1, 2, -1, -2]] = [
        2 * alpha + 6 * beta,
        -alpha - 4 * beta,
        beta,
        -alpha - 4 * beta,
        beta,
    ]
    for i in range(n):
        np.testing.assert_allclose(A[i], np.roll(row, i), atol=1e-9)
    assert snake_matrix(n, alpha, beta, gamma) is inv  # cached


def test_evolve_without_force_shrinks_circle_uniformly():
    n = 32
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x = (30 + 20 * np.cos(t))[:, None].copy()
    y = (30 + 20 * np.sin(t))[:, None].copy()
    zero = np.zeros((1, 61, 61))
    x, y, it = evolve_snakes(zero, zero, x, y, max_iter=20, convergence=0.0)
    r = np.hypot(x - 30, y - 30)
    assert it == 20
    assert np.all(r < 20) and np.ptp(r) < 0.1  # shrinks (tanh per axis: nearly round)
    # Exactly skimage's active_contour on a constant image (zero external force).
    from skimage.segmentation import active_contour

    init = np.stack([30 + 20 * np.sin(t), 30 + 20 * np.cos(t)], axis=1)
    ref = active_contour(np.zeros((61, 61)), init, max_num_iter=20, convergence=0.0)
    np.testing.assert_allclose(np.stack([y[:, 0], x[:, 0]], axis=1), ref, atol=1e-9)


def test_evolve_equals_skimage_on_linear_energy():
    # E = 0.003 col - 0.002 row: every interpolation gives the exact gradient, so
    # the update equations alone decide, and they must be skimage's.
    from skimage.segmentation import active_contour

    rr, cc = np.mgrid[:61, :61].astype(np.float64)
    E = 0.003 * cc - 0.002 * rr
    n = 24
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    init = np.stack([30 + 15 * np.sin(t), 30 + 15 * np.cos(t)], axis=1)
    ref = active_contour(
        E,
        init,
        alpha=0.02,
        beta=0.2,
        gamma=0.05,
        w_line=1.0,
        w_edge=0.0,
        max_num_iter=30,
        convergence=0.0,
    )
    x = init[:, 1:2].copy()
    y = init[:, 0:1].copy()
    gx = np.gradient(E, axis=1)[None]
    gy = np.gradient(E, axis=0)[None]
    x, y, _ = evolve_snakes(
        gx, gy, x, y, alpha=0.02, beta=0.2, gamma=0.05, max_iter=30, convergence=0.0
    )
    np.testing.assert_allclose(np.stack([y[:, 0], x[:, 0]], axis=1), ref, atol=1e-9)


def test_contour_input_checks():
    d = np.zeros((30, 30), np.float32)
    with pytest.raises(ValueError, match="depth"):
        keypart_region(np.zeros(5, np.float32), None, (1, 1))
    with pytest.raises(TypeError, match="depth"):
        keypart_region(np.zeros((30, 30), np.int32), None, (1, 1))
    with pytest.raises(ValueError, match="garment_mask"):
        keypart_region(d, np.zeros((3, 3), bool), (1, 1))
    with pytest.raises(ValueError, match="candidate_rc"):
        keypart_region(d, None, (40, 1))
    with pytest.raises(ValueError, match="method"):
        keypart_region(d, None, (10, 10), method="slic")
    with pytest.raises(ValueError, match="crop_radius"):
        keypart_region(d, None, (10, 10), crop_radius=2)
    with pytest.raises(ValueError, match="init_radius"):
        keypart_region(d, None, (10, 10), crop_radius=10, init_radius=11)


@pytest.mark.realdata
def test_real_frame_regions_are_sane(realdata):
    from clothgrasp_ros.io.pcd import read_pcd

    cloud = read_pcd(realdata[0])
    d = cloud.depth
    valid = np.isfinite(d)
    rows, cols = np.nonzero(valid)
    sel = np.random.default_rng(0).choice(len(rows), 4, replace=False)
    cands = np.stack([rows[sel], cols[sel]], axis=1)
    for (contour, region), cand in zip(keypart_regions(d, valid, cands, crop_radius=50), cands):
        assert contour.shape == (40, 2) and np.isfinite(contour).all()
        assert np.all(np.abs(contour - cand) <= 50)
        assert not (region & ~valid).any()
        assert region.sum() > 0


def test_energy_does_not_depend_on_buffer_alignment():
    # The external energy must be the same bytes whatever addresses the
    # allocator hands out: cv2.magnitude's SIMD body and scalar tail rounded
    # differently, so the energy (and a snake by the image border) changed
    # from one process to the next.  Here the crop sits at every 4-byte offset
    # of a 64-byte line and is processed after allocations of every size.
    from clothgrasp_ros.perception.keypart.paper.contour import _energy

    rng = np.random.default_rng(11)
    r, c = np.mgrid[0:91, 0:91]
    crop = (
        0.9
        - 0.012 * np.exp(-((r - 40.0) ** 2 + (c - 30.0) ** 2) / 300.0)
        + 0.0004 * rng.standard_normal((91, 91))
    ).astype(np.float32)
    crop[:, 70:] = np.nan  # beyond the image border (padded with NaN)
    answers = set()
    for offset in range(0, 64, 4):
        buf = np.empty(crop.nbytes + 128, np.uint8)
        start = (-buf.ctypes.data) % 64 + offset
        placed = buf[start : start + crop.nbytes].view(np.float32).reshape(crop.shape)
        placed[...] = crop
        for pad in range(0, 64, 4):
            spacer = np.empty(pad + 1, np.uint8)  # shifts what the next allocations get
            answers.add(_energy(placed, 2.0).tobytes())
            del spacer
    assert len(answers) == 1
