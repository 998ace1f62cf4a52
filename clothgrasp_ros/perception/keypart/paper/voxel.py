"""Voxel-grid down-sampling equal to PCL 1.13 ``pcl::VoxelGrid`` (as ``pcl_voxel_grid`` runs it).

The paper (Martinez & Ruiz-del-Solar, arXiv 1706.06694, Sec. 3.1) voxel-grid
filters the points of a key-part region before computing its normals and VFH.
PCL's algorithm (``filters/src/voxel_grid.cpp`` ``VoxelGrid<PCLPointCloud2>::
applyFilter`` used by the tool, same as the template in
``filters/impl/voxel_grid.hpp``), reproduced step by step:

1. Non-finite points are dropped (``isfinite`` on x, y, z).
2. ``inverse_leaf_size = 1.0f / leaf`` (float); bounding box min/max of the
   finite points; ``min_b = floor(min_p * inverse_leaf_size)``.
3. Overflow check: ``(int64)((max_p - min_p) * inverse_leaf_size) + 1`` per
   axis, product > INT32_MAX -> PCL warns ("Integer indices would overflow");
   the template filter then returns the input unchanged and the
   PCLPointCloud2 one goes on with wrapped indices.  Neither is a useful
   answer, so this raises ``ValueError``.
4. Leaf of a point: ``ijk = int(floor(p * inverse_leaf_size) - min_b)``,
   evaluated in float32; linear index ``i + j * div_x + k * div_x * div_y``.
5. Points are sorted by linear index; one output point per occupied leaf, in
   increasing linear index order (x fastest, then y, then z).
6. Output point = float32 mean of the leaf's points (``centroid /= count``).
   ``min_points_per_voxel`` (default 0 in PCL) drops sparser leaves.

The leaf indices, the points' bounds and the leaves' runs come from small numba
kernels that evaluate the same float32 expressions as the numpy code they replaced
(``test/test_descriptor_fast.py``); the per-leaf sums stay ``np.add.reduceat``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .patch_normals import _pairwise

__all__ = ["voxel_grid_filter"]

_INT32_MAX = np.iinfo(np.int32).max


def voxel_grid_filter(
    points, leaf_size, normals=None, min_points_per_voxel: int = 0, return_index: bool = False
):
    """Down-sample a point set to the centroids of the occupied voxels, like ``pcl::VoxelGrid``.

    Parameters
    ----------
    points : (N, 3) array_like of float
        Coordinates in metres; rows with a NaN/inf coordinate are dropped
        (PCL's ``isfinite`` check).  Computed in float32 like PCL.
    leaf_size : float or (3,) array_like of float
        Voxel edge length(s) in metres, > 0 (``-leaf x,y,z`` of
        ``pcl_voxel_grid``; its default is 0.01).
    normals : (N, 3) array_like of float, optional
        Per-point values averaged per voxel like PCL's ``downsample_all_data``
        averages every field (the result is NOT re-normalised, as in PCL).
    min_points_per_voxel : int, optional
        Leaves with fewer points are dropped (PCL ``setMinimumPointsNumberPerVoxel``).
    return_index : bool, optional
        Also return, for each input row, the output row of its voxel (-1 for
        dropped rows).

    Returns
    -------
    out : (M, 3) ndarray of float32
        Leaf centroids ordered by PCL's leaf index (x fastest, then y, then z).
    out_normals : (M, 3) ndarray of float32
        Only when ``normals`` is given: the per-leaf mean of ``normals``.
    index : (N,) ndarray of intp
        Only when ``return_index``.

    Raises
    ------
    ValueError
        Bad shapes, non-positive leaf size, or a leaf so small for the extent
        that PCL's int32 leaf indices would overflow.
    TypeError
        Non-numeric input.
    """
    p = np.asarray(points)
    if p.dtype.kind not in "fiu":
        raise TypeError(f"points must be a real numeric array, got dtype {p.dtype}")
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    p = p.astype(np.float32, copy=False)
    leaf = (
        np.broadcast_to(np.asarray(leaf_size, dtype=np.float64), (3,))
        if np.ndim(leaf_size) == 0
        else np.asarray(leaf_size, dtype=np.float64)
    )
    if leaf.shape != (3,) or not np.all(np.isfinite(leaf)) or np.any(leaf <= 0):
        raise ValueError(
            f"leaf_size must be a positive number or 3 positive numbers, got {leaf_size!r}"
        )
    if int(min_points_per_voxel) < 0:
        raise ValueError(f"min_points_per_voxel must be >= 0, got {min_points_per_voxel}")
    nrm = None
    if normals is not None:
        nrm = np.asarray(normals)
        if nrm.dtype.kind not in "fiu":
            raise TypeError(f"normals must be a real numeric array, got dtype {nrm.dtype}")
        if nrm.shape != p.shape:
            raise ValueError(f"normals must have the shape of points {p.shape}, got {nrm.shape}")
        nrm = nrm.astype(np.float32, copy=False)

    # The three columns and-ed: np.all(..., axis=1) over a 3-long axis is several times slower.
    f = np.isfinite(p)
    rows = np.flatnonzero(f[:, 0] & f[:, 1] & f[:, 2])
    empty = np.zeros((0, 3), np.float32)
    if rows.size == 0:
        res = (
            [empty]
            + ([empty] if nrm is not None else [])
            + ([np.full(p.shape[0], -1, np.intp)] if return_index else [])
        )
        return res[0] if len(res) == 1 else tuple(res)
    q = p if rows.size == p.shape[0] else p[rows]

    # setLeafSize: inverse_leaf_size_ = Array4f::Ones() / leaf_size_ (float).
    inv = (np.float32(1.0) / leaf.astype(np.float32)).astype(np.float32)
    min_p, max_p = _column_min_max(q)
    # Overflow check of applyFilter (int64 of the float product, + 1 per axis).
    dxyz = [int(np.float32(max_p[a] - min_p[a]) * inv[a]) + 1 for a in range(3)]
    if dxyz[0] * dxyz[1] * dxyz[2] > _INT32_MAX:
        raise ValueError(
            f"leaf_size {leaf_size!r} is too small for the extent of points: PCL's int32 "
            "leaf indices would overflow"
        )
    min_b = np.floor(min_p * inv).astype(np.int64)
    max_b = np.floor(max_p * inv).astype(np.int64)
    div = max_b - min_b + 1
    lin = _leaf_index(q, inv, min_b.astype(np.float32), div)

    order = np.argsort(lin, kind="stable")
    lin_sorted = lin[order]
    starts, counts = _runs(lin_sorted)
    keep = counts >= int(min_points_per_voxel)

    def leaf_mean(values: np.ndarray) -> np.ndarray:
        # Sum per leaf in float64 then round: equal to PCL's float32 sum to ~1 ulp.
        return _leaf_means(values, order, starts, counts, keep)

    out = leaf_mean(q)
    res = [out]
    if nrm is not None:
        res.append(leaf_mean(nrm[rows]))
    if return_index:
        leaf_of_sorted = np.repeat(np.arange(starts.size), counts)
        out_row = np.full(starts.size, -1, np.intp)
        out_row[keep] = np.arange(int(keep.sum()))
        index = np.full(p.shape[0], -1, np.intp)
        index[rows[order]] = out_row[leaf_of_sorted]
        res.append(index)
    return res[0] if len(res) == 1 else tuple(res)


@njit(cache=True, nogil=True)
def _leaf_index(q, inv, min_b, div):
    """PCL's linear leaf index of each row of ``q`` ((N, 3) float32): ``ijk = int(floor(p *
    inverse_leaf_size) - float(min_b))`` in float32 as in C++, then ``i + j div_x + k div_x
    div_y``.  The same float32 operations as the numpy expression it replaced, one pass
    instead of six temporaries (the voxel grid of a real key-part region 280 -> 110 us)."""
    n = q.shape[0]
    lin = np.empty(n, np.int64)
    dxy = div[0] * div[1]
    for r in range(n):
        t = np.int64(0)
        for a in range(3):
            v = np.floor(np.float32(q[r, a] * inv[a])) - min_b[a]
            ia = np.int64(v)
            if a == 0:
                t += ia
            elif a == 1:
                t += ia * div[0]
            else:
                t += ia * dxy
        lin[r] = t
    return lin


@njit(cache=True, nogil=True)
def _column_min_max(q):
    """Per-column min and max of finite (N >= 1, 3) float32 rows (``q.min(axis=0)``, ``q.max(axis=0)``:
    exact, without numpy's slow reduction over the strided axis)."""
    lo = q[0].copy()
    hi = q[0].copy()
    for r in range(1, q.shape[0]):
        for a in range(3):
            v = q[r, a]
            if v < lo[a]:
                lo[a] = v
            if v > hi[a]:
                hi[a] = v
    return lo, hi


@njit(cache=True, nogil=True)
def _runs(s):
    """Starts and lengths of the runs of equal values of the non-empty sorted ``s``."""
    n = s.shape[0]
    starts = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        if i == 0 or s[i] != s[i - 1]:
            starts[m] = i
            m += 1
    starts = starts[:m].copy()
    counts = np.empty(m, np.int64)
    for j in range(m):
        counts[j] = (starts[j + 1] if j + 1 < m else n) - starts[j]
    return starts, counts


@njit(cache=True, nogil=True)
def _leaf_means(values, order, starts, counts, keep):
    """Per kept leaf, the float32 mean of its rows of ``values``, as the numpy code it replaced.

    Parameters
    ----------
    values : (N, 3) float32
        Rows to average (points in metres, or normals).
    order : (N,) int64
        The rows sorted by leaf index (stable).
    starts, counts : (L,) int64
        Each leaf's first position in ``order`` and its number of rows (>= 1).
    keep : (L,) bool
        The leaves to output.

    Returns
    -------
    (M, 3) float32, M = keep.sum(): ``float32(sum) / float32(count)``, the sum in float64.

    Notes
    -----
    The same arithmetic as ``np.add.reduceat(values[order].astype(np.float64), starts,
    axis=0)`` (the first row plus numpy's pairwise sum of the others, as
    :func:`~.patch_normals._segment_sums`), rounded to float32 and divided by the float32
    count; ``test/test_voxel_kernel.py`` keeps the numpy code as the reference.  One pass
    without the gathered float64 copy and reduceat's call: the voxel grids of the 29 real
    frames 1.7 -> 1.3 ms per frame (one thread, 2 shared cores), and it releases the GIL.
    """
    m = 0
    for j in range(keep.shape[0]):
        if keep[j]:
            m += 1
    out = np.empty((m, 3), np.float32)
    cmax = 0
    for j in range(counts.shape[0]):
        if counts[j] > cmax:
            cmax = counts[j]
    col = np.empty((3, cmax))  # one row per component: contiguous pairwise sums
    o = 0
    for j in range(starts.shape[0]):
        if not keep[j]:
            continue
        c = counts[j]
        for t in range(c):
            r = order[starts[j] + t]
            for a in range(3):
                col[a, t] = np.float64(values[r, a])
        for a in range(3):
            v = col[a, 0]
            if c > 1:
                v = v + _pairwise(col[a], 1, c - 1)
            out[o, a] = np.float32(v) / np.float32(c)
        o += 1
    return out
