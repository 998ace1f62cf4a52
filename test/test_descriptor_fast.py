"""The fast paths of the key-part description equal the formulations they replaced, bit for bit.

Each reference below is the previous implementation, kept here verbatim (full-frame masks,
``np.nonzero`` gathers): the detector's answers must not change with the speed-ups.
"""

import cv2
import numpy as np
import pytest
from numba import njit

from clothgrasp_ros.perception.keypart.openings import opening_map
from clothgrasp_ros.perception.keypart.paper.contour import _evolve, snake_matrix
from clothgrasp_ros.perception.keypart.paper.descriptor import (
    PROFILE_BINS_MM,
    ContextFeatures,
    garment_features,
    opening_features,
    region_opening_id,
)
from clothgrasp_ros.types import CameraIntrinsics, OrganizedCloud, estimate_intrinsics

# -- references (the code before the speed-ups) ----------------------------------------------


def _ref_opening_features(opening, garment, depth, fx=525.0, base_mm=(55.0, 75.0)):
    opening = np.asarray(opening, bool)
    out = np.zeros(2 + len(PROFILE_BINS_MM))
    rows = np.flatnonzero(opening.any(axis=1))
    if rows.size == 0:
        return out
    cols = np.flatnonzero(opening.any(axis=0))
    H, W = opening.shape
    depth = np.asarray(depth)
    n = int(np.count_nonzero(opening))
    px_mm = float(np.median(depth[opening])) / float(fx) * 1000.0
    o8 = np.ascontiguousarray(opening[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]).view(
        np.uint8
    )
    m = cv2.moments(o8, binaryImage=True)
    cov = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / m["m00"]
    out[0] = 4.0 * np.sqrt(max(float(np.linalg.eigvalsh(cov)[1]), 0.0)) * px_mm / 10.0
    cs, _ = cv2.findContours(np.pad(o8, 1), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    per = sum(cv2.arcLength(c, True) for c in cs)
    out[1] = 4.0 * np.pi * n / max(per * per, 1.0)
    margin = int(base_mm[1] / px_mm) + 2
    r0, r1 = max(0, rows[0] - margin), min(H, rows[-1] + margin + 1)
    c0, c1 = max(0, cols[0] - margin), min(W, cols[-1] + margin + 1)
    oc = opening[r0:r1, c0:c1]
    gc = np.asarray(garment, bool)[r0:r1, c0:c1]
    d = cv2.distanceTransform((~oc).view(np.uint8), cv2.DIST_L2, 3) * np.float32(px_mm)
    h = -depth[r0:r1, c0:c1].astype(np.float64) * 1000.0
    base = gc & (d > base_mm[0]) & (d < base_mm[1])
    if np.count_nonzero(base) < 10:
        return out
    rr, cc = np.nonzero(base)
    A = np.column_stack([rr, cc, np.ones(len(rr))]).astype(np.float64)
    coef, *_ = np.linalg.lstsq(A, h[base], rcond=None)
    R, C = np.mgrid[0 : h.shape[0], 0 : h.shape[1]]
    hr = h - (coef[0] * R + coef[1] * C + coef[2])
    lo = 0.0
    for i, hi in enumerate(PROFILE_BINS_MM):
        sel = gc & (d >= lo) & (d < hi)
        if np.count_nonzero(sel) > 3:
            out[2 + i] = float(np.mean(hr[sel]))
        lo = hi
    return out


def _ref_context(garment, depth, labels, contour, fx, weights):
    k = region_opening_id(contour, labels)
    op = _ref_opening_features(labels == k, garment, depth, fx=fx) if k else np.zeros(12)
    return np.concatenate([op, garment_features(garment, depth, fx=fx)]) * weights


def _ref_estimate_intrinsics(cloud):
    h, w = cloud.shape
    default = CameraIntrinsics(
        fx=525.0 * w / 640.0,
        fy=525.0 * h / 480.0 if h > 1 else 525.0,
        cx=(w - 1) / 2.0,
        cy=(h - 1) / 2.0,
        width=w,
        height=max(h, 1),
    )
    if not cloud.is_organized:
        return default
    valid = np.isfinite(cloud.xyz).all(axis=2) & (cloud.xyz[:, :, 2] > 0)
    if valid.sum() < 10:
        return default
    rows, cols = np.nonzero(valid)
    if rows.size > 20000:
        step = rows.size // 20000 + 1
        rows, cols = rows[::step], cols[::step]
    p = cloud.xyz[rows, cols].astype(np.float64)
    a = p[:, 0] / p[:, 2]
    b = p[:, 1] / p[:, 2]
    (fx, cx), *_ = np.linalg.lstsq(
        np.stack([a, np.ones_like(a)], 1), cols.astype(np.float64), rcond=None
    )
    (fy, cy), *_ = np.linalg.lstsq(
        np.stack([b, np.ones_like(b)], 1), rows.astype(np.float64), rcond=None
    )
    if not (np.isfinite([fx, fy, cx, cy]).all() and fx > 1 and fy > 1):
        return default
    if np.abs(fx * a + cx - cols).max() > 2.0:
        return default
    return CameraIntrinsics(
        fx=float(fx), fy=float(fy), cx=float(cx), cy=float(cy), width=w, height=h
    )


# -- scenes -------------------------------------------------------------------------------


def _garment_scene(seed, H=120, W=160):
    """A blobby garment mask with holes and gaps touching the frame's border, a rough depth."""
    rng = np.random.default_rng(seed)
    g = np.zeros((H, W), np.uint8)
    for _ in range(6):
        c = (int(rng.integers(0, W)), int(rng.integers(0, H)))
        cv2.ellipse(g, c, (int(rng.integers(15, 60)), int(rng.integers(10, 40))),
                    float(rng.uniform(0, 180)), 0, 360, 1, -1)  # fmt: skip
    for _ in range(int(rng.integers(1, 5))):
        c = (int(rng.integers(0, W)), int(rng.integers(0, H)))
        cv2.ellipse(g, c, (int(rng.integers(3, 15)), int(rng.integers(2, 10))),
                    float(rng.uniform(0, 180)), 0, 360, 0, -1)  # fmt: skip
    g = g.astype(bool)
    yy, xx = np.mgrid[0:H, 0:W]
    depth = 0.6 + 1e-4 * (xx - yy) + rng.normal(0, 2e-3, (H, W))
    depth[g] -= 0.01 + rng.uniform(0, 5e-3, int(g.sum()))
    return g, depth.astype(np.float32)


@pytest.mark.parametrize("seed", range(12))
def test_opening_features_equal_the_full_frame_reference(seed):
    g, depth = _garment_scene(seed)
    lab, _, _ = opening_map(g, crack_px=2, gap_px=4, min_area=5)
    fx = 150.0 + 20 * seed  # a few mm per pixel: the band crop reaches the frame's border
    ks = range(1, int(lab.max()) + 1)
    for k in ks:
        o = lab == k
        np.testing.assert_array_equal(
            opening_features(o, g, depth, fx=fx), _ref_opening_features(o, g, depth, fx=fx)
        )
    # hand-built: an opening in a corner, one pixel, none
    for o in (np.pad(np.ones((5, 7), bool), ((0, 115), (0, 153))), np.eye(120, 160, 40, bool)):
        np.testing.assert_array_equal(
            opening_features(o, g, depth, fx=fx), _ref_opening_features(o, g, depth, fx=fx)
        )
    assert not opening_features(np.zeros_like(g), g, depth).any()


@pytest.mark.parametrize("seed", range(6))
def test_context_features_equal_the_full_frame_reference(seed):
    g, depth = _garment_scene(seed)
    lab, _, cen = opening_map(g, crack_px=2, gap_px=4, min_area=5)
    ctx = ContextFeatures(g, depth, lab, fx=200.0)
    rng = np.random.default_rng(seed)
    centres = list(cen) + [rng.uniform(0, 120, 2) for _ in range(3)]
    for r, c in centres:
        t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
        contour = np.column_stack([r + 12 * np.sin(t), c + 15 * np.cos(t)])
        np.testing.assert_array_equal(
            ctx(contour), _ref_context(g, depth, lab, contour, 200.0, ctx.weights)
        )


def _cloud(seed, H=480, W=640, nan_frac=0.2, K=(525.0, 525.0, 319.5, 239.5)):
    rng = np.random.default_rng(seed)
    fx, fy, cx, cy = K
    z = rng.uniform(0.5, 1.5, (H, W)).astype(np.float32)
    v, u = np.mgrid[0:H, 0:W]
    xyz = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], -1).astype(np.float32)
    bad = rng.random((H, W)) < nan_frac
    comp = rng.integers(0, 3, (H, W))
    xyz[bad, comp[bad]] = np.nan  # one coordinate missing: the point is invalid
    xyz[rng.random((H, W)) < 0.01, 2] = -0.1  # behind the camera: left out of the fit
    xyz[rng.random((H, W)) < 0.005, 0] = np.inf
    return OrganizedCloud(xyz)


@pytest.mark.parametrize(
    "seed, shape, nan_frac",
    [(0, (480, 640), 0.2), (1, (480, 640), 0.0), (2, (60, 80), 0.5), (3, (40, 50), 0.999)],
)
def test_valid_and_estimate_intrinsics_equal_the_reference(seed, shape, nan_frac):
    cloud = _cloud(seed, *shape, nan_frac=nan_frac)
    np.testing.assert_array_equal(cloud.valid, np.isfinite(cloud.xyz).all(axis=2))
    assert estimate_intrinsics(cloud) == _ref_estimate_intrinsics(cloud)
    # a resampled (not pinhole) cloud falls back to the defaults in both
    xyz = cloud.xyz.copy()
    xyz[:, :, 0] *= 1.5 + np.random.default_rng(seed).random(shape).astype(np.float32)
    bent = OrganizedCloud(xyz)
    assert estimate_intrinsics(bent) == _ref_estimate_intrinsics(bent)
    assert estimate_intrinsics(_cloud(seed, 1, 50)) == _ref_estimate_intrinsics(
        _cloud(seed, 1, 50)
    )


# -- the snakes' kernel ------------------------------------------------------------------------


@njit(cache=False)
def _evolve_row_by_row(fgx, fgy, K, h, w, inv, x, y, gamma, max_px_move, max_iter, convergence):
    """The numba kernel before the matrix product was blocked (one row's sum at a time), verbatim."""
    n = x.shape[0]
    order = 10
    xsave = np.empty((order, n, K))
    ysave = np.empty((order, n, K))
    fx = np.empty((n, K))
    fy = np.empty((n, K))
    mx = np.empty((n, K))
    my = np.empty((n, K))
    active = np.ones(K, np.bool_)
    hw = h * w
    it = 0
    for it in range(max_iter):
        for i in range(n):
            for k in range(K):
                xc = min(max(x[i, k], 0.0), w - 1.000001)
                yc = min(max(y[i, k], 0.0), h - 1.000001)
                x0 = int(xc)
                y0 = int(yc)
                fx_ = xc - x0
                fy_ = yc - y0
                i00 = k * hw + y0 * w + x0
                w00 = (1 - fx_) * (1 - fy_)
                w01 = fx_ * (1 - fy_)
                w10 = (1 - fx_) * fy_
                w11 = fx_ * fy_
                fx[i, k] = (
                    fgx[i00] * w00
                    + fgx[i00 + 1] * w01
                    + fgx[i00 + w] * w10
                    + fgx[i00 + w + 1] * w11
                )
                fy[i, k] = (
                    fgy[i00] * w00
                    + fgy[i00 + 1] * w01
                    + fgy[i00 + w] * w10
                    + fgy[i00 + w + 1] * w11
                )
        for i in range(n):
            for k in range(K):
                fx[i, k] += gamma * x[i, k]
                fy[i, k] += gamma * y[i, k]
        for k in range(K):
            if not active[k]:
                continue
            for i in range(n):
                sx = 0.0
                sy = 0.0
                for j in range(n):
                    sx += inv[i, j] * fx[j, k]
                    sy += inv[i, j] * fy[j, k]
                mx[i, k] = max_px_move * np.tanh(sx - x[i, k])
                my[i, k] = max_px_move * np.tanh(sy - y[i, k])
        for k in range(K):
            if not active[k]:
                continue
            for i in range(n):
                x[i, k] += mx[i, k]
                y[i, k] += my[i, k]
        j = it % (order + 1)
        if j < order:
            xsave[j] = x
            ysave[j] = y
        else:
            anyactive = False
            for k in range(K):
                if not active[k]:
                    continue
                best = np.inf
                for s in range(order):
                    mv = 0.0
                    for i in range(n):
                        d = abs(xsave[s, i, k] - x[i, k]) + abs(ysave[s, i, k] - y[i, k])
                        if d > mv:
                            mv = d
                    if mv < best:
                        best = mv
                if best < convergence:
                    active[k] = False
                else:
                    anyactive = True
            if not anyactive:
                break
    return it + 1


@pytest.mark.parametrize("seed, K, n", [(0, 6, 40), (1, 1, 13), (2, 9, 41), (3, 3, 8)])
def test_snake_kernel_equals_the_row_by_row_kernel(seed, K, n):
    rng = np.random.default_rng(seed)
    h, w = 61, 75
    E = np.stack(
        [cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 2) for _ in range(K)]
    )
    gy = np.gradient(E, axis=1)
    gx = np.gradient(E, axis=2)
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x0 = np.repeat((37 + 33 * np.cos(t))[:, None], K, axis=1) + rng.normal(0, 1, (n, K))
    y0 = np.repeat((30 + 27 * np.sin(t))[:, None], K, axis=1) + rng.normal(0, 1, (n, K))
    inv = snake_matrix(n, 0.01, 0.1, 0.01)
    for conv, max_iter in ((0.1, 200), (0.0, 60), (5.0, 300)):  # converging, running out, early
        xa, ya = x0.copy(), y0.copy()
        xb, yb = x0.copy(), y0.copy()
        fgx, fgy = gx.reshape(-1), gy.reshape(-1)
        ia = _evolve(fgx, fgy, K, h, w, inv, xa, ya, 0.01, 1.0, max_iter, conv)
        ib = _evolve_row_by_row(fgx, fgy, K, h, w, inv, xb, yb, 0.01, 1.0, max_iter, conv)
        assert ia == ib
        np.testing.assert_array_equal(xa, xb)
        np.testing.assert_array_equal(ya, yb)


# -- voxel grid kernels --------------------------------------------------------------------


def _points(seed, n=3000):
    rng = np.random.default_rng(seed)
    p = rng.normal(0, 0.05, (n, 3)).astype(np.float32) + np.float32([0.1, -0.2, 0.9])
    # points exactly on leaf boundaries and signed zeros: the float32 floor decides
    p[:50] = np.round(p[:50] / 0.005) * np.float32(0.005)
    p[50:60] = np.float32([-0.0, 0.0, 0.0])
    return p


@pytest.mark.parametrize("seed", range(5))
def test_voxel_kernels_equal_the_numpy_expressions(seed):
    from clothgrasp_ros.perception.keypart.paper.voxel import _column_min_max, _leaf_index, _runs

    q = _points(seed)
    lo, hi = _column_min_max(q)
    np.testing.assert_array_equal(lo, q.min(axis=0))
    np.testing.assert_array_equal(hi, q.max(axis=0))
    for leaf in (0.005, 0.0031, 0.02):
        inv = (np.float32(1.0) / np.full(3, leaf, np.float32)).astype(np.float32)
        min_b = np.floor(q.min(axis=0) * inv).astype(np.int64)
        div = np.floor(q.max(axis=0) * inv).astype(np.int64) - min_b + 1
        ijk = (np.floor(q * inv) - min_b.astype(np.float32)).astype(np.int64)
        ref = ijk[:, 0] + ijk[:, 1] * div[0] + ijk[:, 2] * (div[0] * div[1])
        lin = _leaf_index(q, inv, min_b.astype(np.float32), div)
        np.testing.assert_array_equal(lin, ref)
        s = np.sort(lin)
        starts = np.flatnonzero(np.r_[True, s[1:] != s[:-1]])
        st, cnt = _runs(s)
        np.testing.assert_array_equal(st, starts)
        np.testing.assert_array_equal(cnt, np.diff(np.r_[starts, s.size]))
    st, cnt = _runs(np.array([7], np.int64))
    assert st.tolist() == [0] and cnt.tolist() == [1]


def test_label_boxes_equal_find_objects():
    from scipy import ndimage

    from clothgrasp_ros.perception.keypart.paper.descriptor import _label_boxes

    rng = np.random.default_rng(0)
    for _ in range(20):
        lab = rng.integers(0, 6, (50, 70)) * (rng.random((50, 70)) < 0.05)
        assert _label_boxes(lab) == ndimage.find_objects(lab)  # missing labels: None
    lab = np.zeros((48, 64), np.int32)
    lab[0, 0] = 2
    lab[47, 63] = 2
    assert _label_boxes(lab) == ndimage.find_objects(lab)
    assert _label_boxes(np.zeros((4, 4), np.int32)) == []
    with pytest.raises(ValueError, match="labels"):
        _label_boxes(np.zeros((4, 4)))


# -- describe's per-frame maps ----------------------------------------------------------------


def test_describe_with_the_frame_maps_given_equals_describe_alone(realdata):
    """The per-frame maps made once and passed to two calls (as detect does for its two batches)
    give the descriptors of one call that makes them itself; the frame is left as it was."""
    import dataclasses

    from clothgrasp_ros.io.pcd import read_pcd
    from clothgrasp_ros.perception.keypart.paper.detector import PaperDetector
    from clothgrasp_ros.perception.pipeline import GraspDetector

    det = GraspDetector(parallel=False)
    paper = PaperDetector(det.config)
    assert det.config.descriptor != "vfh"  # the maps are used
    for path in realdata[:2]:
        frame = det.prepare(read_pcd(path))
        openings = paper.opening_map(frame)
        cands = paper.candidates(frame, openings).rc
        assert len(cands) >= 2
        whole = paper.describe(frame, cands)
        maps = paper.frame_maps(frame, openings)
        split = paper.describe(frame, cands[:1], openings, maps)
        split += paper.describe(frame, cands[1:], openings, maps)
        assert len(whole) == len(split)
        for (ca, ra, da), (cb, rb, db) in zip(whole, split):
            np.testing.assert_array_equal(ca, cb)
            np.testing.assert_array_equal(ra, rb)
            assert (da is None) == (db is None)
            if da is not None:
                np.testing.assert_array_equal(da, db)
        with pytest.raises(dataclasses.FrozenInstanceError):
            frame.garment = None
        with pytest.raises(ValueError, match="read-only"):
            frame.garment[0, 0] = True


# -- keypart_regions' crops ------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_keypart_regions_equal_full_frame_padding_and_filling(seed):
    """The crops and regions of keypart_regions equal those of the previous code, which padded
    the whole frame with NaN and filled each polygon on a full-frame image."""
    from clothgrasp_ros.perception.keypart.paper.contour import keypart_regions

    rng = np.random.default_rng(seed)
    H, W, R = 70, 90, 20
    depth = (0.8 + 0.02 * rng.random((H, W))).astype(np.float32)
    depth[rng.random((H, W)) < 0.1] = np.nan
    depth = cv2.GaussianBlur(np.nan_to_num(depth, nan=0.8), (0, 0), 1.5)
    depth[rng.random((H, W)) < 0.05] = np.nan
    mask = rng.random((H, W)) < 0.8
    cands = np.array([[0, 0], [H - 1, W - 1], [3, W - 2], [35.4, 44.6], [H - 5, 10]])
    out = keypart_regions(depth, mask, cands, crop_radius=R, max_iter=50)
    dp = cv2.copyMakeBorder(depth, R, R, R, R, cv2.BORDER_CONSTANT, value=float("nan"))
    for (r0, c0), (contour, region) in zip(np.rint(cands).astype(int), out):
        crop = np.full((2 * R + 1, 2 * R + 1), np.nan, np.float32)
        a0, a1 = max(r0 - R, 0), min(r0 + R + 1, H)
        b0, b1 = max(c0 - R, 0), min(c0 + R + 1, W)
        crop[a0 - (r0 - R) : a1 - (r0 - R), b0 - (c0 - R) : b1 - (c0 - R)] = depth[a0:a1, b0:b1]
        np.testing.assert_array_equal(crop, dp[r0 : r0 + 2 * R + 1, c0 : c0 + 2 * R + 1])
        full = np.zeros((H, W), np.uint8)
        cv2.fillPoly(full, [np.rint(contour[:, ::-1]).astype(np.int32).reshape(-1, 1, 2)], 1)
        np.testing.assert_array_equal(region, full.view(bool) & mask)


def test_polygon_fill_is_invariant_to_whole_pixel_shifts():
    # what keypart_regions relies on: self-intersecting snake-like polygons, clipped to a box
    rng = np.random.default_rng(0)
    H, W = 80, 100
    for _ in range(300):
        n = int(rng.integers(3, 40))
        t = np.sort(rng.uniform(0, 2 * np.pi, n))
        rad = rng.uniform(1, 30, n)
        cr, cc = rng.uniform(0, H), rng.uniform(0, W)
        pts = np.column_stack([cc + rad * np.cos(t), cr + rad * np.sin(t)])
        pts = np.rint(np.clip(pts, 0, [W - 1, H - 1])).astype(np.int32)
        full = np.zeros((H, W), np.uint8)
        cv2.fillPoly(full, [pts.reshape(-1, 1, 2)], 1)
        b0, a0 = pts.min(axis=0)
        b1, a1 = pts.max(axis=0) + 1
        crop = np.zeros((a1 - a0, b1 - b0), np.uint8)
        cv2.fillPoly(crop, [(pts - np.int32([b0, a0])).reshape(-1, 1, 2)], 1)
        assert full.sum() == crop.sum()
        np.testing.assert_array_equal(full[a0:a1, b0:b1], crop)
