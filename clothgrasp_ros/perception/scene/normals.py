"""Surface normals of an organized cloud, in image space (fast).

Martínez & Ruiz-del-Solar (arXiv 1706.06694), Sec. 3.1 start from the normals
of the organized cloud (PCL's integral-image estimation).  Here, in the same
spirit as PCL's ``AVERAGE_3D_GRADIENT``:

1. every coordinate is smoothed with a NaN-aware box mean (OpenCV
   ``boxFilter`` of the valid points and of the valid count, then the ratio);
2. the tangents are central differences of the smoothed points along the
   columns and the rows, ``t_u = P[r, c + s] - P[r, c - s]`` and
   ``t_v = P[r + s, c] - P[r - s, c]``;
3. ``n = t_u x t_v`` normalised and flipped towards the camera (``n . p < 0``);
4. NaN where the point is invalid, where one of the four difference points is
   invalid or has too few valid points in its box, or where its raw depth
   differs from the centre's by more than ``max_depth_step`` per pixel of
   ``step`` (a depth discontinuity).

A plane gives its exact normal (box means of coplanar points are coplanar).
Measured on a real 640 x 480 frame against Open3D's k-NN normals: see
``test/test_normals.py``'s docstring.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
from numba import njit

from .._threads import thread_pool

__all__ = ["estimate_normals"]


@njit(cache=True, nogil=True)
def _prepare(xyz, pz, vf):
    """pz = xyz with invalid points zeroed, vf = 1.0 where valid, in one pass."""
    h, w, _ = xyz.shape
    for i in range(h):
        for j in range(w):
            x = xyz[i, j, 0]
            y = xyz[i, j, 1]
            z = xyz[i, j, 2]
            if np.isfinite(x) and np.isfinite(y) and np.isfinite(z):
                pz[i, j, 0] = x
                pz[i, j, 1] = y
                pz[i, j, 2] = z
                vf[i, j] = 1.0
            else:
                pz[i, j, 0] = 0.0
                pz[i, j, 1] = 0.0
                pz[i, j, 2] = 0.0
                vf[i, j] = 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def _cross_normals(num, cnt, xyz, step, min_count, max_dz, out, row0, row1):
    """Steps 2-4 above, fused, for rows [row0, row1); ``num / cnt`` is the box mean."""
    h, w = cnt.shape
    nan = np.float32(np.nan)
    for i in range(row0, row1):
        for j in range(w):
            out[i, j, 0] = nan
            out[i, j, 1] = nan
            out[i, j, 2] = nan
            z = xyz[i, j, 2]
            if not (np.isfinite(z) and np.isfinite(xyz[i, j, 0]) and np.isfinite(xyz[i, j, 1])):
                continue
            jl = j - step
            jr = j + step
            iu = i - step
            idn = i + step
            if jl < 0 or jr >= w or iu < 0 or idn >= h:
                continue
            if (
                cnt[i, jl] < min_count
                or cnt[i, jr] < min_count
                or cnt[iu, j] < min_count
                or cnt[idn, j] < min_count
            ):
                continue
            zl = xyz[i, jl, 2]
            zr = xyz[i, jr, 2]
            zu = xyz[iu, j, 2]
            zd = xyz[idn, j, 2]
            # NaN fails every comparison: an invalid difference point is rejected here
            if not (
                abs(zl - z) <= max_dz
                and abs(zr - z) <= max_dz
                and abs(zu - z) <= max_dz
                and abs(zd - z) <= max_dz
            ):
                continue
            a = cnt[i, jr]
            b = cnt[i, jl]
            ux = num[i, jr, 0] / a - num[i, jl, 0] / b
            uy = num[i, jr, 1] / a - num[i, jl, 1] / b
            uz = num[i, jr, 2] / a - num[i, jl, 2] / b
            a = cnt[idn, j]
            b = cnt[iu, j]
            vx = num[idn, j, 0] / a - num[iu, j, 0] / b
            vy = num[idn, j, 1] / a - num[iu, j, 1] / b
            vz = num[idn, j, 2] / a - num[iu, j, 2] / b
            nx = uy * vz - uz * vy
            ny = uz * vx - ux * vz
            nz = ux * vy - uy * vx
            norm = np.sqrt(nx * nx + ny * ny + nz * nz)
            if not norm > 0:
                continue
            # orient towards the camera (the origin): n . p < 0
            if nx * xyz[i, j, 0] + ny * xyz[i, j, 1] + nz * z > 0:
                norm = -norm
            out[i, j, 0] = nx / norm
            out[i, j, 1] = ny / norm
            out[i, j, 2] = nz / norm


def estimate_normals(
    xyz, smoothing=2, step=2, max_depth_step=0.01, min_valid_fraction=0.5, *, within=None
):
    """Unit normals of an organized cloud, oriented towards the camera.

    Parameters
    ----------
    xyz : (H, W, 3) float ndarray or OrganizedCloud
        Points in metres, camera optical frame (z forward), NaN where invalid.
    smoothing : int
        Half side of the NaN-aware box mean (>= 0): window ``2 smoothing + 1``.
    step : int
        Pixel offset of the central differences (>= 1).
    max_depth_step : float
        Depth discontinuity test: a difference point whose raw depth differs
        from the centre's by more than ``max_depth_step * step`` metres makes
        the normal undefined.
    min_valid_fraction : float
        A difference point needs at least this fraction of valid points in
        its smoothing box (in (0, 1]).
    within : (H, W) bool ndarray or None
        Optional speed-up: the normals are needed only there.  They are
        computed on its bounding box grown by ``step + smoothing`` pixels
        (what a normal inside the box depends on) and are NaN outside the
        bounding box; inside it they are the full frame's, bit for bit (the box sums
        of float32 coordinates are exact in OpenCV's float64 accumulators,
        whatever the crop).  None: the whole frame.

    Returns
    -------
    (H, W, 3) float32 ndarray
        Unit normals with ``n . p < 0`` (towards the camera at the origin);
        NaN where undefined (invalid point, image border within ``step``,
        invalid or sparse neighbours, depth discontinuity).
    """
    if hasattr(xyz, "xyz") and not isinstance(xyz, np.ndarray):
        xyz = xyz.xyz
    p = np.asarray(xyz)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"xyz must have shape (H, W, 3), got {p.shape}")
    if not np.issubdtype(p.dtype, np.floating):
        raise TypeError(f"xyz must be floating point, got {p.dtype}")
    for name, value, lo in (("smoothing", smoothing, 0), ("step", step, 1)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    if not (np.isfinite(max_depth_step) and max_depth_step > 0):
        raise ValueError(f"max_depth_step must be a positive number, got {max_depth_step!r}")
    if not (0 < min_valid_fraction <= 1):
        raise ValueError(f"min_valid_fraction must be in (0, 1], got {min_valid_fraction!r}")
    if within is not None:
        within = np.asarray(within)
        if within.shape != p.shape[:2]:
            raise ValueError(f"within must have shape {p.shape[:2]}, got {within.shape}")
        rows = np.flatnonzero(within.any(axis=1))
        out = np.full(p.shape, np.nan, np.float32)
        if rows.size == 0:
            return out
        cols = np.flatnonzero(within[rows[0] : rows[-1] + 1].any(axis=0))
        b0, b1, a0, a1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
        m = int(step) + int(smoothing)
        r0, r1 = max(b0 - m, 0), min(b1 + m, p.shape[0])
        c0, c1 = max(a0 - m, 0), min(a1 + m, p.shape[1])
        crop = estimate_normals(
            p[r0:r1, c0:c1], smoothing, step, max_depth_step, min_valid_fraction
        )
        # the margin's own normals would see the crop's edge: only the box is kept
        out[b0:b1, a0:a1] = crop[b0 - r0 : b1 - r0, a0 - c0 : a1 - c0]
        return out
    p = np.ascontiguousarray(p, dtype=np.float32)
    h, w, _ = p.shape
    k = 2 * int(smoothing) + 1
    pz = np.empty_like(p)
    vf = np.empty((h, w), np.float32)
    _prepare(p, pz, vf)
    box = (k, k)
    # sums over the box, normalize=False; zero padding (BORDER_CONSTANT) so that
    # pixels outside the image count as invalid, not as copies
    num = cv2.boxFilter(pz, -1, box, normalize=False, borderType=cv2.BORDER_CONSTANT)
    cnt = cv2.boxFilter(vf, -1, box, normalize=False, borderType=cv2.BORDER_CONSTANT)
    min_count = np.float32(max(1.0, min_valid_fraction * k * k) - 0.5)
    out = np.empty((h, w, 3), np.float32)
    args = (num, cnt, p, int(step), min_count, np.float32(max_depth_step * step), out)
    if h * w >= 4096 and h >= 2 and (os.cpu_count() or 1) >= 2:
        # two halves of the rows, one per core (numba releases the GIL); every
        # pixel is computed independently, so the result is the same
        mid = h // 2
        futs = [
            _pool().submit(_cross_normals, *args, 0, mid),
            _pool().submit(_cross_normals, *args, mid, h),
        ]
        for f in futs:
            f.result()
    else:
        _cross_normals(*args, 0, h)
    return out


def _pool():
    return thread_pool("normals")
