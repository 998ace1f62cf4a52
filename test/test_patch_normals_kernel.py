"""The fused radius-normals kernel (``patch_normals._radius_normals``) against the code it
replaced: ``_radius_sums`` and the numpy covariance / ``eigh`` / flip, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from clothgrasp_ros.perception.keypart.paper.patch_normals import (
    _radius_sums,
    estimate_patch_normals,
)


def _previous_radius_normals(p, r, vp=(0.0, 0.0, 0.0)):
    """The radius branch of ``estimate_patch_normals`` before the fused kernel, verbatim."""
    p = np.asarray(p).astype(np.float32).astype(np.float64)
    vp = np.asarray(vp, dtype=np.float64)
    n = p.shape[0]
    normals = np.full((n, 3), np.nan, np.float32)
    curv = np.full(n, np.nan, np.float32)
    counts = np.empty(n, np.int64)
    s1 = np.empty((n, 3))
    s2 = np.empty((n, 9))
    _radius_sums(p, float(r), counts, s1, s2)
    good = counts >= 3
    if not np.any(good):
        return normals, curv
    s2 = s2.reshape(n, 3, 3)
    cnt = counts[:, None].astype(np.float64)
    mean = s1 / cnt
    cov = s2 / cnt[:, :, None] - mean[:, :, None] * mean[:, None, :]
    cov = cov[good]
    w, v = np.linalg.eigh(cov)
    nn = v[:, :, 0]
    sw = w.sum(axis=1)
    c = np.where(sw != 0, w[:, 0] / np.where(sw != 0, sw, 1.0), 0.0)
    flip = np.einsum("ij,ij->i", vp - p[good], nn) < 0
    nn[flip] *= -1
    normals[good] = nn
    curv[good] = c
    return normals, curv


def _check(p, r, vp=(0.0, 0.0, 0.0)):
    n_new, c_new = estimate_patch_normals(p, radius=r, viewpoint=vp, return_curvature=True)
    n_old, c_old = _previous_radius_normals(p, r, vp)
    np.testing.assert_array_equal(n_new, n_old)
    np.testing.assert_array_equal(c_new, c_old)
    assert np.array_equal(np.signbit(n_new), np.signbit(n_old))


@pytest.mark.parametrize("seed", range(6))
def test_fused_normals_equal_previous_code_random(seed):
    rng = np.random.default_rng(seed)
    for n in (1, 2, 3, 5, 60, 400, 1500):
        uv = rng.random((n, 2)) * 0.12
        z = 0.9 + 0.015 * np.sin(30 * uv[:, 0] + seed) + 0.003 * rng.standard_normal(n)
        p = np.column_stack([uv, z]).astype(np.float32)
        if n > 10:
            p[-4:] = p[:4]  # duplicates
        for r in (0.004, 0.015, 0.04):
            _check(p, r)
            _check(p, r, vp=tuple(rng.normal(size=3)))
    # a flat patch (degenerate covariances) and an exact line
    g = np.stack(np.meshgrid(np.arange(12), np.arange(12)), -1).reshape(-1, 2) * 0.005
    _check(np.column_stack([g, np.ones(len(g))]).astype(np.float32), 0.015)
    line = np.column_stack([np.arange(30) * 0.003, np.zeros(30), np.ones(30)])
    _check(line.astype(np.float32), 0.01)


def test_fused_normals_equal_previous_code_real_regions(realdata):
    from clothgrasp_ros.io.pcd import read_pcd
    from clothgrasp_ros.perception.keypart.paper.voxel import voxel_grid_filter

    for path in realdata[::4]:
        xyz = read_pcd(path).xyz
        for r0 in range(60, 420, 90):
            for c0 in range(80, 560, 120):
                pts = xyz[r0 : r0 + 90, c0 : c0 + 90].reshape(-1, 3)
                pts = pts[np.isfinite(pts).all(axis=1)]
                if len(pts) < 3:
                    continue
                _check(voxel_grid_filter(pts, 0.005), 0.015)


def test_numba_eigh_equals_numpy_eigh():
    """The kernel relies on numba's ``np.linalg.eigh`` (scipy's LAPACK) giving numpy's bits."""
    from numba import njit

    @njit
    def each(a):
        w = np.empty((a.shape[0], 3))
        v = np.empty((a.shape[0], 3, 3))
        for i in range(a.shape[0]):
            w[i], v[i] = np.linalg.eigh(a[i])
        return w, v

    rng = np.random.default_rng(3)
    x = rng.normal(size=(5000, 3, 3)) * np.array([1e-3, 1e-2, 1e-4])
    a = x @ x.transpose(0, 2, 1)
    w_new, v_new = each(a)
    w_old, v_old = np.linalg.eigh(a)
    np.testing.assert_array_equal(w_new, w_old)
    np.testing.assert_array_equal(v_new, v_old)
