"""Normals of an unorganized point set, like PCL 1.13 ``pcl::NormalEstimation``.

The paper (Martinez & Ruiz-del-Solar, arXiv 1706.06694, Sec. 3.1) computes
normals on the voxel-filtered points of a key-part region before their VFH.
``pcl_normal_estimation`` (tools/normal_estimation.cpp, PCL 1.13.0) runs
``NormalEstimation<PointXYZ, Normal>`` with a KdTree on *unorganized* input
(an organized input would go to ``IntegralImageNormalEstimation`` instead),
with ``-k K`` or ``-radius R`` (exactly one must be non-zero, else
``Feature::initCompute`` fails).  Per point (``features/impl/normal_3d.hpp``
``computeFeature``, ``normal_3d.h`` ``computePointNormal``):

1. neighbours: the K nearest (the point itself included) or all points within
   R (itself included);
2. fewer than 3 neighbours -> normal and curvature NaN;
3. ``computeMeanAndCovarianceMatrix`` (covariance normalised by the count),
   ``solvePlaneParameters``: the eigenvector of the smallest eigenvalue
   (``pcl::eigen33``), curvature = l0 / (l0 + l1 + l2);
4. ``flipNormalTowardsViewpoint``: flip when (viewpoint - p) . n < 0; the
   viewpoint is the cloud's ``sensor_origin_`` (the PCD VIEWPOINT, 0 0 0 by
   default) because ``use_sensor_origin_`` is true.

PCL works in float32 and uses its own closed-form ``eigen33``; here the
covariance and ``numpy.linalg.eigh`` run in float64, so normals agree to about
1e-5 (more where the two smallest eigenvalues nearly coincide, where the
normal is ill-defined anyway).

With ``radius``, one numba kernel finds the neighbourhoods on a grid (the
pairs ``cKDTree.query_ball_point`` finds, each list in its sorted order) and
sums them in numpy's ``add.reduceat`` order, so the normals are bit for bit
those of ``query_ball_point`` + ``reduceat`` (``test/test_fast_paths.py``).
The covariances, ``eigh`` (numba's, the same LAPACK ``dsyevd`` bits as numpy's),
curvature and flip run in the same kernel, without the GIL
(``test/test_patch_normals_kernel.py`` keeps the numpy code as the reference).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

__all__ = ["estimate_patch_normals", "estimate_normals_pcl"]


def estimate_patch_normals(
    points,
    radius: float | None = None,
    k: int | None = None,
    viewpoint=(0.0, 0.0, 0.0),
    return_curvature: bool = False,
):
    """Per-point normals of an unorganized patch from the covariance of its neighbours.

    Parameters
    ----------
    points : (N, 3) array_like of float
        Coordinates in metres, all finite.
    radius : float, optional
        Neighbourhood radius in metres (``-radius`` of ``pcl_normal_estimation``).
    k : int, optional
        Number of nearest neighbours, the point itself included (``-k``).
        Give exactly one of ``radius`` and ``k``.
    viewpoint : (3,) array_like of float, optional
        Normals are flipped to face it (PCL's sensor origin, default origin).
    return_curvature : bool, optional
        Also return PCL's surface curvature l0 / (l0 + l1 + l2).

    Returns
    -------
    normals : (N, 3) ndarray of float32
        Unit normals, NaN where fewer than 3 neighbours were found.
    curvature : (N,) ndarray of float32
        Only when ``return_curvature``.

    Raises
    ------
    ValueError
        Bad shape, non-finite points, both or neither of ``radius``/``k``,
        non-positive ``radius``/``k``, bad viewpoint.
    TypeError
        Non-numeric points.
    """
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

    if k is not None:
        if int(k) != k or k < 1:
            raise ValueError(f"k must be a positive integer, got {k!r}")
        tree = cKDTree(p)
        kk = min(int(k), n)
        _, nb = tree.query(p, k=kk)
        nb = nb.reshape(n, kk)
        counts = np.full(n, kk)
        flat = nb.ravel()
        starts = np.r_[0, np.cumsum(counts)[:-1]]
        owner = np.repeat(np.arange(n), counts)
        # Shift by the point itself for accuracy (PCL shifts by the first neighbour).
        q = p[flat] - p[owner]
        s1 = np.empty((n, 3))
        s2 = np.empty((n, 9))
        _segment_sums(q, starts, counts, s1)
        _segment_sums((q[:, :, None] * q[:, None, :]).reshape(-1, 9), starts, counts, s2)
    else:
        r = float(radius)
        if not np.isfinite(r) or r <= 0:
            raise ValueError(f"radius must be a positive number, got {radius!r}")
        # Neighbour sums, covariances, eigh and the flip in one nogil kernel.
        _radius_normals(p, r, vp, normals, curv)
        return (normals, curv) if return_curvature else normals
    good = counts >= 3
    if not np.any(good):
        return (normals, curv) if return_curvature else normals
    s2 = s2.reshape(n, 3, 3)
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


@njit(cache=True, nogil=True)
def _radius_sums(p, r, counts, s1, s2):
    """Per point: the neighbours within ``r`` (itself included) and the sums of
    ``q = p_j - p_i`` and ``q q^T`` over them, as the previous numpy code made
    them from ``cKDTree.query_ball_point`` lists and ``np.add.reduceat``.

    Neighbours come from a grid of cells slightly larger than ``r``, with
    cKDTree's test ``(dx^2 + dy^2) + dz^2 <= r^2``; each list is sorted by index
    (query_ball_point's order) and summed in numpy's reduceat order.  Writes
    ``counts`` (n,), ``s1`` (n, 3), ``s2`` (n, 9).
    """
    n = p.shape[0]
    cell = r * 1.001
    r2 = r * r
    lo0 = p[:, 0].min()
    lo1 = p[:, 1].min()
    lo2 = p[:, 2].min()
    ix = np.empty(n, np.int64)
    iy = np.empty(n, np.int64)
    iz = np.empty(n, np.int64)
    for i in range(n):
        ix[i] = int(np.floor((p[i, 0] - lo0) / cell))
        iy[i] = int(np.floor((p[i, 1] - lo1) / cell))
        iz[i] = int(np.floor((p[i, 2] - lo2) / cell))
    nx = ix.max() + 1
    ny = iy.max() + 1
    nz = iz.max() + 1
    key = (iz * ny + iy) * nx + ix
    # points sorted by cell (counting sort) and each cell's range
    ncell = nx * ny * nz
    start = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        start[key[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[key[i]]] = i
        fill[key[i]] += 1
    nbr = np.empty(n, np.int64)
    qb = np.empty((3, n))  # one row per component: contiguous pairwise sums
    qq = np.empty((9, n))
    for i in range(n):
        m = 0
        for dz in range(-1, 2):
            z = iz[i] + dz
            if z < 0 or z >= nz:
                continue
            for dy in range(-1, 2):
                y = iy[i] + dy
                if y < 0 or y >= ny:
                    continue
                for dx in range(-1, 2):
                    x = ix[i] + dx
                    if x < 0 or x >= nx:
                        continue
                    kk = (z * ny + y) * nx + x
                    for t in range(start[kk], start[kk + 1]):
                        j = order[t]
                        d0 = p[i, 0] - p[j, 0]
                        d1 = p[i, 1] - p[j, 1]
                        d2 = p[i, 2] - p[j, 2]
                        if (d0 * d0 + d1 * d1) + d2 * d2 <= r2:
                            # insertion into the sorted list (query_ball_point's order)
                            u = m
                            while u > 0 and nbr[u - 1] > j:
                                nbr[u] = nbr[u - 1]
                                u -= 1
                            nbr[u] = j
                            m += 1
        counts[i] = m
        for t in range(m):
            j = nbr[t]
            for a in range(3):
                qb[a, t] = p[j, a] - p[i, a]
            for a in range(3):
                for b in range(3):
                    qq[a * 3 + b, t] = qb[a, t] * qb[b, t]
        for c in range(3):
            v = qb[c, 0]
            if m > 1:
                v = v + _pairwise(qb[c], 1, m - 1)
            s1[i, c] = v
        for c in range(9):
            v = qq[c, 0]
            if m > 1:
                v = v + _pairwise(qq[c], 1, m - 1)
            s2[i, c] = v


@njit(cache=True, nogil=True)
def _radius_normals(p, r, vp, normals, curv):
    """The ``radius`` branch of :func:`estimate_patch_normals` after the checks, in one kernel.

    Parameters
    ----------
    p : (N, 3) float64, C-contiguous
        Points (metres), float32 values, all finite.
    r : float
        Neighbourhood radius (metres).
    vp : (3,) float64
        Viewpoint (metres).
    normals : (N, 3) float32
        Output, NaN on entry; unit normals are written where a point has >= 3 neighbours.
    curv : (N,) float32
        Output, NaN on entry; the curvature l0 / (l0 + l1 + l2) at the same points.

    Notes
    -----
    The sums of :func:`_radius_sums`, then per point the same float64 operations, in the
    same order, as the numpy code this replaced (``mean = s1 / cnt``,
    ``cov = s2 / cnt - mean mean^T``, ``np.linalg.eigh``, ``w.sum()`` sequential, the
    flip test ``(vp - p) . n < 0`` summed left to right), so the output is bit for bit
    the same (``test/test_patch_normals_kernel.py`` keeps the numpy code as the
    reference).  numba's ``np.linalg.eigh`` calls LAPACK ``dsyevd`` through scipy as
    numpy's does through its own OpenBLAS; on the 75 297 covariances of the 29 real
    frames and 20 000 random ones the eigenvalues and eigenvectors were identical.
    Measured (the descriptors of :meth:`.detector.PaperDetector.describe` on the 29 real
    frames, one thread, 2 shared cores, best of 3): ``estimate_patch_normals`` 7.1 -> 5.8 ms
    per frame, and the GIL is now released for all of it (the numpy post-processing, about
    4 ms of the 7, held it).
    """
    n = p.shape[0]
    counts = np.empty(n, np.int64)
    s1 = np.empty((n, 3))
    s2 = np.empty((n, 9))
    _radius_sums(p, r, counts, s1, s2)
    cov = np.empty((3, 3))
    mean = np.empty(3)
    for i in range(n):
        if counts[i] < 3:
            continue
        cnt = float(counts[i])
        for a in range(3):
            mean[a] = s1[i, a] / cnt
        for a in range(3):
            for b in range(3):
                cov[a, b] = s2[i, a * 3 + b] / cnt - mean[a] * mean[b]
        w, v = np.linalg.eigh(cov)
        sw = (w[0] + w[1]) + w[2]
        c = w[0] / sw if sw != 0 else 0.0
        dot = (vp[0] - p[i, 0]) * v[0, 0]
        dot = dot + (vp[1] - p[i, 1]) * v[1, 0]
        dot = dot + (vp[2] - p[i, 2]) * v[2, 0]
        if dot < 0:
            for a in range(3):
                normals[i, a] = -v[a, 0]
        else:
            for a in range(3):
                normals[i, a] = v[a, 0]
        curv[i] = c


@njit(cache=True, nogil=True)
def _block(a, i0, n):
    """numpy's ``pairwise_sum`` of ``a[i0:i0 + n]`` (1-D) for n <= 128 (8 accumulators)."""
    if n < 8:
        res = 0.0
        for i in range(i0, i0 + n):
            res += a[i]
        return res
    r0 = a[i0]
    r1 = a[i0 + 1]
    r2 = a[i0 + 2]
    r3 = a[i0 + 3]
    r4 = a[i0 + 4]
    r5 = a[i0 + 5]
    r6 = a[i0 + 6]
    r7 = a[i0 + 7]
    m = n - n % 8
    i = 8
    while i < m:
        r0 += a[i0 + i]
        r1 += a[i0 + i + 1]
        r2 += a[i0 + i + 2]
        r3 += a[i0 + i + 3]
        r4 += a[i0 + i + 4]
        r5 += a[i0 + i + 5]
        r6 += a[i0 + i + 6]
        r7 += a[i0 + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i0 + i]
        i += 1
    return res


@njit(cache=True, nogil=True)
def _pairwise(a, i0, n):
    """numpy's ``pairwise_sum`` of ``a[i0:i0 + n]`` (1-D): blocks of <= 128 summed by
    :func:`_block`, larger ranges split at ``n2 = n // 2 - (n // 2) % 8`` and the
    halves added.  The recursion is unrolled on an explicit stack (numba's
    on-disk cache of recursive functions crashed when loaded)."""
    if n <= 128:
        return _block(a, i0, n)
    fi = np.empty(64, np.int64)
    fn = np.empty(64, np.int64)
    st = np.empty(64, np.int64)
    left = np.empty(64)
    sp = 0
    fi[0] = i0
    fn[0] = n
    st[0] = 0
    ret = 0.0
    have = False
    while True:
        if not have:
            m = fn[sp]
            if m <= 128:
                ret = _block(a, fi[sp], m)
                have = True
                sp -= 1
                if sp < 0:
                    return ret
                continue
            n2 = m // 2
            n2 -= n2 % 8
            st[sp] = 1
            fi[sp + 1] = fi[sp]
            fn[sp + 1] = n2
            st[sp + 1] = 0
            sp += 1
        elif st[sp] == 1:
            left[sp] = ret
            st[sp] = 2
            m = fn[sp]
            n2 = m // 2
            n2 -= n2 % 8
            fi[sp + 1] = fi[sp] + n2
            fn[sp + 1] = m - n2
            st[sp + 1] = 0
            sp += 1
            have = False
        else:
            ret = left[sp] + ret
            sp -= 1
            if sp < 0:
                return ret


@njit(cache=True, nogil=True)
def _segment_sums(a, starts, counts, out):
    """``np.add.reduceat(a, starts, axis=0)`` for segments of length ``counts`` >= 1,
    in numpy's order: the first row plus the pairwise sum of the others."""
    for s in range(starts.shape[0]):
        for c in range(a.shape[1]):
            v = a[starts[s], c]
            if counts[s] > 1:
                v = v + _pairwise(a[:, c], starts[s] + 1, counts[s] - 1)
            out[s, c] = v


# The name used for this function in plan/INTERFACES.md.
estimate_normals_pcl = estimate_patch_normals
