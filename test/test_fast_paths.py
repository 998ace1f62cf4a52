"""The fast paths give the answers of the paths they replace.

Each fast path is compared with the previous implementation (or the library
call it replaces) on seeded random data, including exact ties.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from sklearn.neighbors import NearestNeighbors

from clothgrasp_ros.perception.keypart.paper._knn import kneighbors_euclidean, sklearn_threads
from clothgrasp_ros.perception.keypart.paper.classifier import KeypartClassifier
from clothgrasp_ros.perception.keypart.paper.contour import (
    evolve_snakes,
    keypart_regions,
    snake_matrix,
)
from clothgrasp_ros.perception.keypart.paper.patch_normals import estimate_patch_normals


def _sk(X, Y, k):
    return NearestNeighbors(n_neighbors=k, algorithm="brute").fit(Y).kneighbors(X)


def _cases():
    rng = np.random.default_rng(7)
    out = []
    for _ in range(12):
        q = int(rng.integers(1, 30))
        n = int(rng.integers(20, 600))
        d = int(rng.integers(16, 320))
        k = int(rng.integers(1, min(n, 40)))  # k > 15 exercises the introsort branch
        out.append((rng.random((q, d)), rng.random((n, d)), k))
        # small integers: many exactly equal distances (ties at the k-th neighbour)
        out.append(
            (rng.integers(0, 3, (q, d)).astype(float), rng.integers(0, 3, (n, d)).astype(float), k)
        )
        # duplicated training rows
        base = rng.integers(0, 2, (n // 3 + 1, d)).astype(float)
        dup = np.repeat(base, 3, axis=0)[:n]
        out.append((dup[:q].copy(), dup, k))
    # more queries than training rows: scikit-learn's parallel_on_X strategy
    out.append(
        (
            rng.integers(0, 3, (700, 20)).astype(float),
            rng.integers(0, 3, (300, 20)).astype(float),
            12,
        )
    )
    return out


@pytest.mark.parametrize("case", range(len(_cases())))
def test_brute_force_knn_equals_sklearn_bit_for_bit(case):
    X, Y, k = _cases()[case]
    d0, i0 = _sk(X, Y, k)
    d1, i1 = kneighbors_euclidean(X, Y, k)
    np.testing.assert_array_equal(i1, i0)
    np.testing.assert_array_equal(d1, d0)


def _reference_predict(clf, X):
    """The previous path: scikit-learn's kneighbors, then the same vote."""
    nn = NearestNeighbors(n_neighbors=min(clf.k, clf.n_samples), metric=clf.metric).fit(clf._X)
    dist, ind = nn.kneighbors(np.asarray(X, float))
    return clf._vote(dist, ind)


def test_fast_path_rule_is_sklearns_auto_rule():
    for n, d, k in [
        (10, 2, 3),
        (10, 2, 5),
        (40, 15, 10),
        (40, 16, 10),
        (400, 308, 10),
        (20, 3, 10),
        (21, 3, 10),
    ]:
        X = np.random.default_rng(0).random((n, d))
        clf = KeypartClassifier(k=k).fit(X, ["none"] * n)
        nn = NearestNeighbors(n_neighbors=min(k, n)).fit(X)
        assert clf._fast == (nn._fit_method == "brute"), (n, d, k)


def test_thread_rule_equals_sklearns(monkeypatch):
    # scikit-learn's private helper is the reference: the rule rebuilt from it must give its count.
    from sklearn.utils._openmp_helpers import _openmp_effective_n_threads

    assert sklearn_threads() == _openmp_effective_n_threads()
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert sklearn_threads() == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "1,2")
    assert sklearn_threads() == 1


def test_classifier_fast_path_equals_sklearn_path_with_ties():
    rng = np.random.default_rng(3)
    labels = ["neck_shirt", "neck_tshirt", "waist", "none"]
    X = np.repeat(rng.integers(0, 3, (60, 308)).astype(float), 2, axis=0)  # duplicates: ties
    y = [labels[i] for i in rng.integers(0, 4, len(X))]
    clf = KeypartClassifier(k=10).fit(X, y)
    assert clf._fast
    Q = np.vstack([X[::7], rng.integers(0, 3, (9, 308)).astype(float)])
    got = clf.predict_with_scores(Q)
    ref = _reference_predict(clf, Q)
    assert got[0] == ref[0]
    np.testing.assert_array_equal(got[1], ref[1])
    np.testing.assert_array_equal(got[2], ref[2])
    # leave-one-out against the sklearn path
    clf._nn = NearestNeighbors(n_neighbors=10).fit(clf._X)
    clf._fast = False
    loo_ref = clf.leave_one_out()
    clf._fast = True
    assert clf.leave_one_out() == loo_ref


def test_low_dimensional_models_keep_sklearn_tree():
    # scikit-learn picks a KD-tree for D <= 15 (ties broken its own way): no fast path there.
    clf = KeypartClassifier(k=3).fit(np.arange(20.0).reshape(10, 2), ["none"] * 10)
    assert not clf._fast
    assert not KeypartClassifier(k=3, metric="manhattan").fit(np.eye(20), ["none"] * 20)._fast


# --------------------------------------------------------------- patch normals
def _patch_normals_reference(
    points,
    radius: float | None = None,
    k: int | None = None,
    viewpoint=(0.0, 0.0, 0.0),
    return_curvature: bool = False,
):
    """The previous implementation (main before the fast paths), verbatim."""
    p = np.asarray(points)
    if p.dtype.kind not in "fiu":
        raise TypeError(f"points must be a real numeric array, got dtype {p.dtype}")
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    # Values as PCL sees them (float), arithmetic in float64.
    p = p.astype(np.float32).astype(np.float64)
    if not np.all(np.isfinite(p)):
        raise ValueError("points contains NaN or infinite values; drop them first")
    if (radius is None) == (k is None):
        raise ValueError(
            "give exactly one of radius and k (PCL: 'Both radius and K defined' / neither)"
        )
    vp = np.asarray(viewpoint, dtype=np.float64)
    if vp.shape != (3,) or not np.all(np.isfinite(vp)):
        raise ValueError(f"viewpoint must be 3 finite numbers, got {viewpoint!r}")
    n = p.shape[0]
    normals = np.full((n, 3), np.nan, np.float32)
    curv = np.full(n, np.nan, np.float32)
    if n == 0:
        return (normals, curv) if return_curvature else normals

    tree = cKDTree(p)
    if k is not None:
        if int(k) != k or k < 1:
            raise ValueError(f"k must be a positive integer, got {k!r}")
        kk = min(int(k), n)
        _, nb = tree.query(p, k=kk)
        nb = nb.reshape(n, kk)
        counts = np.full(n, kk)
        flat = nb.ravel()
    else:
        r = float(radius)
        if not np.isfinite(r) or r <= 0:
            raise ValueError(f"radius must be a positive number, got {radius!r}")
        lists = tree.query_ball_point(p, r)
        counts = np.fromiter((len(x) for x in lists), dtype=np.intp, count=n)
        flat = np.fromiter((i for x in lists for i in x), dtype=np.intp, count=int(counts.sum()))
    good = counts >= 3
    if not np.any(good):
        return (normals, curv) if return_curvature else normals
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    owner = np.repeat(np.arange(n), counts)
    # Shift by the point itself for accuracy (PCL shifts by the first neighbour).
    q = p[flat] - p[owner]
    s1 = np.add.reduceat(q, starts, axis=0)
    s2 = np.add.reduceat(q[:, :, None] * q[:, None, :], starts, axis=0)
    cnt = counts[:, None].astype(np.float64)
    mean = s1 / cnt
    cov = s2 / cnt[:, :, None] - mean[:, :, None] * mean[:, None, :]
    cov = cov[good]
    w, v = np.linalg.eigh(cov)
    nn = v[:, :, 0]  # smallest eigenvalue's eigenvector
    sw = w.sum(axis=1)
    c = np.where(sw != 0, w[:, 0] / np.where(sw != 0, sw, 1.0), 0.0)
    # flipNormalTowardsViewpoint: flip when (vp - p) . n < 0.
    flip = np.einsum("ij,ij->i", vp - p[good], nn) < 0
    nn[flip] *= -1
    normals[good] = nn
    curv[good] = c
    return (normals, curv) if return_curvature else normals


def _patches():
    rng = np.random.default_rng(11)
    out = []
    for n in (3, 40, 300, 900):
        # a wavy cloth patch ~ 0.1 m, voxel-like spacing, and a few duplicates
        uv = rng.random((n, 2)) * 0.1
        z = 1.0 + 0.01 * np.sin(40 * uv[:, 0]) + 0.002 * rng.standard_normal(n)
        p = np.column_stack([uv, z]).astype(np.float32)
        if n > 10:
            p[-3:] = p[:3]
        out.append(p)
    return out


@pytest.mark.parametrize("radius,k", [(0.015, None), (0.004, None), (0.03, None), (None, 12)])
def test_patch_normals_bit_for_bit_equal_to_previous_code(radius, k):
    for p in _patches():
        n_new, c_new = estimate_patch_normals(p, radius=radius, k=k, return_curvature=True)
        n_old, c_old = _patch_normals_reference(p, radius=radius, k=k, return_curvature=True)
        np.testing.assert_array_equal(n_new, n_old)
        np.testing.assert_array_equal(c_new, c_old)


def test_patch_normals_on_a_real_region(realdata):
    from clothgrasp_ros.io.pcd import read_pcd
    from clothgrasp_ros.perception.keypart.paper.voxel import voxel_grid_filter

    cloud = read_pcd(realdata[0])
    xyz = cloud.xyz[200:300, 250:350].reshape(-1, 3)
    p = voxel_grid_filter(xyz[np.isfinite(xyz).all(axis=1)], 0.005)
    np.testing.assert_array_equal(
        estimate_patch_normals(p, radius=0.015), _patch_normals_reference(p, radius=0.015)
    )


def test_radius_neighbour_counts_equal_query_ball_point():
    from clothgrasp_ros.perception.keypart.paper.patch_normals import _radius_sums

    for p in _patches():
        p = p.astype(np.float64)
        for r in (0.004, 0.015):
            lists = cKDTree(p).query_ball_point(p, r)
            counts = np.empty(len(p), np.int64)
            _radius_sums(p, r, counts, np.empty((len(p), 3)), np.empty((len(p), 9)))
            assert counts.tolist() == [len(x) for x in lists]


# ---------------------------------------------------------------------- snakes
def _evolve_snakes_reference(
    gx, gy, x, y, alpha=0.01, beta=0.1, gamma=0.01, max_px_move=1.0, max_iter=200, convergence=0.1
):
    """The previous numpy loop (main before the fast paths), verbatim."""
    K, h, w = gx.shape
    n = x.shape[0]
    inv = snake_matrix(int(n), float(alpha), float(beta), float(gamma))
    order = 10
    xsave = np.empty((order, n, K))
    ysave = np.empty((order, n, K))
    flat_gx = gx.reshape(K, -1)
    flat_gy = gy.reshape(K, -1)
    kk = np.arange(K)[None, :] * (h * w)
    fgx = flat_gx.ravel()
    fgy = flat_gy.ravel()
    active = np.ones(K, dtype=bool)  # a converged snake stops, as it would alone
    it = 0
    for it in range(int(max_iter)):
        # Bilinear sampling of the precomputed gradients (points clipped to the crop).
        xc = np.clip(x, 0, w - 1.000001)
        yc = np.clip(y, 0, h - 1.000001)
        x0 = xc.astype(np.int64)
        y0 = yc.astype(np.int64)
        fx_ = xc - x0
        fy_ = yc - y0
        i00 = kk + y0 * w + x0
        w00 = (1 - fx_) * (1 - fy_)
        w01 = fx_ * (1 - fy_)
        w10 = (1 - fx_) * fy_
        w11 = fx_ * fy_
        fx = fgx[i00] * w00 + fgx[i00 + 1] * w01 + fgx[i00 + w] * w10 + fgx[i00 + w + 1] * w11
        fy = fgy[i00] * w00 + fgy[i00 + 1] * w01 + fgy[i00 + w] * w10 + fgy[i00 + w + 1] * w11
        xn = inv @ (gamma * x + fx)
        yn = inv @ (gamma * y + fy)
        x += np.where(active, max_px_move * np.tanh(xn - x), 0.0)
        y += np.where(active, max_px_move * np.tanh(yn - y), 0.0)
        j = it % (order + 1)
        if j < order:
            xsave[j] = x
            ysave[j] = y
        else:
            move = (np.abs(xsave - x[None]) + np.abs(ysave - y[None])).max(axis=1)  # (order, K)
            active &= ~(move.min(axis=0) < convergence)
            if not active.any():
                break
    return x, y, it + 1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_numba_snake_equals_numpy_loop(seed):
    rng = np.random.default_rng(seed)
    K, h, w, n = 6, 91, 91, 40
    import cv2

    E = np.stack(
        [cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 3) for _ in range(K)]
    )
    gy = np.gradient(E, axis=1)
    gx = np.gradient(E, axis=2)
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x0 = np.repeat((45 + 40 * np.cos(t))[:, None], K, axis=1) + rng.normal(0, 1, (n, K))
    y0 = np.repeat((45 + 40 * np.sin(t))[:, None], K, axis=1)
    for conv in (0.1, 0.0):
        xa, ya, ia = evolve_snakes(gx, gy, x0.copy(), y0.copy(), 0.01, 0.1, 0.01, 1.0, 200, conv)
        xb, yb, ib = _evolve_snakes_reference(
            gx, gy, x0.copy(), y0.copy(), 0.01, 0.1, 0.01, 1.0, 200, conv
        )
        assert ia == ib
        np.testing.assert_allclose(xa, xb, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ya, yb, rtol=0, atol=1e-9)


def test_snake_regions_on_real_frame_equal_numpy_loop(realdata, monkeypatch):
    from clothgrasp_ros.io.pcd import read_pcd
    from clothgrasp_ros.perception.keypart.paper import contour
    from clothgrasp_ros.perception.keypart.paper.detector import PaperDetector
    from clothgrasp_ros.perception.pipeline import GraspDetector

    det = GraspDetector(GraspDetector().config.replace(keypart_detector="paper"))
    for path in realdata[:3]:
        prep = det.prepare(read_pcd(path))
        if not prep.garment.any():
            continue
        cands = PaperDetector(det.config).candidates(prep).rc
        fast = keypart_regions(prep.depth_filled, prep.garment, cands, crop_radius=45)
        with monkeypatch.context() as m:
            m.setattr(contour, "evolve_snakes", _evolve_snakes_reference)
            ref = keypart_regions(prep.depth_filled, prep.garment, cands, crop_radius=45)
        for (ca, ra), (cb, rb) in zip(fast, ref):
            # Rounding differences (~1e-15) may let a snake pass the convergence
            # test one check (11 iterations) apart: measured up to 0.011 px on
            # 8 real frames x 8 candidates, identical regions.  A snake pressed
            # against the image border (col 639) moves up to 1 px differently
            # where one path clips at w - 1 and the other just inside it:
            # within the fast paths' rule, "same answer within 1 pixel".
            np.testing.assert_allclose(ca, cb, rtol=0, atol=1.0)
            assert (ra != rb).sum() <= 10


# ------------------------------------------------------------ entropy maxima
@pytest.mark.parametrize("threshold", [None, 0.1, 1.3])
def test_float32_candidates_equal_float64_path(threshold):
    from clothgrasp_ros.perception.keypart.paper.entropy import entropy_candidates

    rng = np.random.default_rng(5)
    for trial in range(6):
        e = (np.round(rng.random((60, 80)) * 8) / 3).astype(
            np.float32
        )  # plateaus, ties, 1/3 steps
        e[rng.random(e.shape) < 0.1] = np.nan
        if trial % 2:
            e[::2, :] = np.nan  # the strided grid of the pipeline
        mask = rng.random(e.shape) < 0.9
        for md in (1, 3, 7):
            a = entropy_candidates(
                e, mask, min_distance=md, max_candidates=20, threshold_abs=threshold
            )
            b = entropy_candidates(
                e.astype(np.float64),
                mask,
                min_distance=md,
                max_candidates=20,
                threshold_abs=threshold,
            )
            assert a.tolist() == b.tolist()


def test_float32_candidates_compare_the_threshold_in_float64():
    from clothgrasp_ros.perception.keypart.paper.entropy import entropy_candidates

    e = np.zeros((20, 20), np.float32)
    e[5, 5] = np.float32(0.1)  # 0.10000000149 > 0.1, but not > float32(0.1)
    mask = np.ones(e.shape, bool)
    assert entropy_candidates(e, mask, 3, 5, threshold_abs=0.1).tolist() == [[5, 5]]
    assert entropy_candidates(e.astype(np.float64), mask, 3, 5, threshold_abs=0.1).tolist() == [
        [5, 5]
    ]


# ------------------------------------------------------------------ normals
def test_normals_split_over_threads_equal_one_pass(realdata):
    import cv2

    from clothgrasp_ros.io.pcd import read_pcd
    from clothgrasp_ros.perception.scene import normals as N

    p = np.ascontiguousarray(read_pcd(realdata[1]).xyz, dtype=np.float32)
    got = N.estimate_normals(p, smoothing=2, step=2)
    h, w, _ = p.shape
    pz = np.empty_like(p)
    vf = np.empty((h, w), np.float32)
    N._prepare(p, pz, vf)
    num = cv2.boxFilter(pz, -1, (5, 5), normalize=False, borderType=cv2.BORDER_CONSTANT)
    cnt = cv2.boxFilter(vf, -1, (5, 5), normalize=False, borderType=cv2.BORDER_CONSTANT)
    ref = np.empty_like(p)
    N._cross_normals(
        num, cnt, p, 2, np.float32(max(1.0, 0.5 * 25) - 0.5), np.float32(0.01 * 2), ref, 0, h
    )
    np.testing.assert_array_equal(got, ref)
