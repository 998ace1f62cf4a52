"""``voxel._leaf_means`` against the numpy code it replaced, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from clothgrasp_ros.perception.keypart.paper import voxel
from clothgrasp_ros.perception.keypart.paper.voxel import voxel_grid_filter


def _previous_leaf_mean(values, order, starts, counts, keep):
    """The numpy ``leaf_mean`` of ``voxel_grid_filter`` before the kernel, verbatim."""
    sums = np.add.reduceat(values[order].astype(np.float64), starts, axis=0)
    return (sums.astype(np.float32) / counts[:, None].astype(np.float32))[keep].astype(np.float32)


def _clouds(seed):
    rng = np.random.default_rng(seed)
    for n in (1, 2, 7, 100, 3000, 20000):
        p = (rng.normal(size=(n, 3)) * [0.05, 0.04, 0.02] + [0.1, -0.2, 0.9]).astype(np.float32)
        if n > 10:
            p[: n // 10] = p[n // 10 : 2 * (n // 10)]  # duplicates
            p[-1] = np.nan
        yield p


@pytest.mark.parametrize("seed", range(4))
def test_leaf_means_equal_previous_code_random(seed, monkeypatch):
    for p in _clouds(seed):
        nrm = np.random.default_rng(seed).normal(size=p.shape).astype(np.float32)
        for leaf, mn in ((0.005, 0), (0.002, 0), (0.01, 3), ((0.003, 0.006, 0.004), 2)):
            new = voxel_grid_filter(
                p, leaf, normals=nrm, min_points_per_voxel=mn, return_index=True
            )
            with monkeypatch.context() as m:
                m.setattr(voxel, "_leaf_means", _previous_leaf_mean)
                old = voxel_grid_filter(
                    p, leaf, normals=nrm, min_points_per_voxel=mn, return_index=True
                )
            for a, b in zip(new, old):
                assert a.dtype == b.dtype
                np.testing.assert_array_equal(a, b)


def test_leaf_means_equal_previous_code_real(realdata, monkeypatch):
    from clothgrasp_ros.io.pcd import read_pcd

    for path in realdata[::3]:
        xyz = read_pcd(path).xyz
        for box in ((slice(None), slice(None)), (slice(150, 300), slice(200, 380))):
            pts = xyz[box].reshape(-1, 3)
            for leaf in (0.005, 0.01):
                new = voxel_grid_filter(pts, leaf)
                with monkeypatch.context() as m:
                    m.setattr(voxel, "_leaf_means", _previous_leaf_mean)
                    old = voxel_grid_filter(pts, leaf)
                np.testing.assert_array_equal(new, old)
