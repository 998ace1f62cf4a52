"""Entropy filter over the orientations of the surface normals (key-part candidates).

Martínez & Ruiz-del-Solar (arXiv 1706.06694), Sec. 3.1: every normal is
described by its inclination and azimuth, quantised in 64 x 64 bins; the
entropy of the joint histogram in a local window is high where the surface
orientation changes a lot (the neck of a shirt, the waist of pants), and the
local maxima of that entropy image are the candidate points of the key part.

Contract (``docs/design.md``), implemented exactly:

* inclination ``theta = arccos(n_z)`` in [0, pi], bin
  ``floor(theta / pi * bins)`` clipped to ``bins - 1``;
* azimuth ``phi = atan2(n_y, n_x)`` in (-pi, pi], shifted to start at 0: bin
  ``floor((phi + pi) / (2 pi) * bins)`` clipped to ``bins - 1``;
* the joint bin ``theta_bin * bins + phi_bin`` (``bins**2`` bins);
* window of side ``2 radius + 1`` clipped at the border; invalid (non-finite)
  normals are ignored; entropy ``-sum p log p`` in nats over the window's
  valid normals; NaN where the window holds none.

A sliding-window histogram in numba: along each output row the column that
enters the window is added and the one that leaves removed, and
``S = sum_b c_b log c_b`` is kept up to date with a table of ``c log c``, so
that ``H = log n - S / n``: ``O(2 r + 1)`` updates per pixel whatever the
number of bins.  The values agree with ``skimage.filters.rank.entropy`` of the
same bin image to 2.4e-7.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit

from ..._threads import thread_pool
from ...peaks import peak_local_max

__all__ = ["orientation_bins", "orientation_entropy", "entropy_candidates"]


def orientation_bins(normals, bins=64, need=None):
    """Joint (inclination, azimuth) bin of every normal, -1 where invalid.

    Parameters
    ----------
    normals : (H, W, 3) float ndarray
        Unit normals (not renormalised; ``n_z`` is clipped to [-1, 1] before
        ``arccos``); NaN / inf where undefined.
    bins : int
        Bins per angle (>= 1); the joint index is in ``[0, bins**2)``.
    need : (H, W) bool ndarray or None
        Compute only there (-1 elsewhere); None: everywhere.

    Returns
    -------
    (H, W) int32 ndarray
    """
    n = _check_normals(normals)
    bins = _check_bins(bins)
    h, w, _ = n.shape
    if need is None:
        need = np.ones((h, w), bool)
    out = np.empty((h, w), np.int32)
    if n.dtype not in (np.float32, np.float64):
        n = n.astype(np.float64)
    n = np.ascontiguousarray(n)
    if h * w >= 4096 and h >= 2:
        # numba scalar libm acos/atan2 in float64 (as Python's math module), rows split
        # over 2 threads.
        mid = h // 2
        futs = [
            _pool().submit(_bins_rows, n, bins, need, 0, mid, out),
            _pool().submit(_bins_rows, n, bins, need, mid, h, out),
        ]
        for f in futs:
            f.result()
    else:
        _bins_rows(n, bins, need, 0, h, out)
    return out


@njit(cache=True, nogil=True)
def _bins_rows(n, bins, need, row0, row1, out):
    w = n.shape[1]
    pi = math.pi
    for i in range(row0, row1):
        for j in range(w):
            nx = np.float64(n[i, j, 0])  # numba: float() of a float32 stays float32
            ny = np.float64(n[i, j, 1])
            nz = np.float64(n[i, j, 2])
            if not (need[i, j] and math.isfinite(nx) and math.isfinite(ny) and math.isfinite(nz)):
                out[i, j] = -1
                continue
            nz = min(1.0, max(-1.0, nz))
            theta = math.acos(nz)  # [0, pi]
            phi = math.atan2(ny, nx)  # (-pi, pi]
            ti = max(0, min(int(math.floor(theta / pi * bins)), bins - 1))
            pj = max(0, min(int(math.floor((phi + pi) / (2.0 * pi) * bins)), bins - 1))
            out[i, j] = ti * bins + pj


@njit(cache=True, nogil=True)
def _entropy_rows(ids, nbins, radius, want, row0, row1, clogc, out):
    """Sliding-window histogram entropy for output rows [row0, row1).

    ``ids`` (H, W) int32 joint bins (-1 invalid); ``want`` (H, W) bool pixels
    to compute; ``clogc[c] = c log c``.  Writes ``out`` (NaN where the window
    holds no valid normal; pixels not wanted are left as they are).
    """
    h, w = ids.shape
    counts = np.zeros(nbins, np.int32)
    for i in range(row0, row1):
        r0 = max(i - radius, 0)
        r1 = min(i + radius + 1, h)
        # columns currently in the window: [c0, c1); c1 == c0 means empty
        c0 = 0
        c1 = 0
        n = 0
        s = 0.0
        for j in range(w):
            if not want[i, j]:
                continue
            a = max(j - radius, 0)
            b = min(j + radius + 1, w)
            if c1 <= c0 or a - c0 > 2 * radius + 1 or a < c0:
                # empty or far away: clear and rebuild (cheaper than sliding)
                for cc in range(c0, c1):
                    for rr in range(r0, r1):
                        k = ids[rr, cc]
                        if k >= 0:
                            counts[k] -= 1
                n = 0
                s = 0.0
                c0 = a
                c1 = a
            # remove columns that left, add columns that entered
            for cc in range(c0, min(a, c1)):
                for rr in range(r0, r1):
                    k = ids[rr, cc]
                    if k >= 0:
                        c = counts[k]
                        s += clogc[c - 1] - clogc[c]
                        counts[k] = c - 1
                        n -= 1
            if a > c1:
                c1 = a
            c0 = a
            for cc in range(c1, b):
                for rr in range(r0, r1):
                    k = ids[rr, cc]
                    if k >= 0:
                        c = counts[k]
                        s += clogc[c + 1] - clogc[c]
                        counts[k] = c + 1
                        n += 1
            c1 = b
            if n > 0:
                e = math.log(n) - s / n
                out[i, j] = e if e > 0.0 else 0.0
            else:
                out[i, j] = np.nan
        for cc in range(c0, c1):
            for rr in range(r0, r1):
                k = ids[rr, cc]
                if k >= 0:
                    counts[k] -= 1


def _pool():
    return thread_pool("entropy")


def orientation_entropy(normals, radius, bins=64, mask=None, stride=1, *, only=None):
    """Local entropy of the normals' (inclination, azimuth) histogram (contract of ``docs/design.md``).

    Parameters
    ----------
    normals : (H, W, 3) float ndarray
        Unit normals (e.g. :func:`~clothgrasp_ros.perception.scene.normals.estimate_normals`),
        NaN where undefined.
    radius : int
        Half side of the square window (>= 0): side ``2 radius + 1``, clipped
        at the image border.
    bins : int
        Bins per angle (64 in the paper): ``bins**2`` joint bins.
    mask : (H, W) bool ndarray or None
        Optional speed-up: compute only where True (NaN elsewhere).  The
        windows still see every valid normal, inside the mask or not.
    stride : int
        Optional speed-up: compute only at rows and columns that are multiples
        of ``stride`` (NaN elsewhere).  1: every pixel.
    only : (H, W) bool ndarray or None
        The normals that count: the result is that of ``normals`` set to NaN
        where ``only`` is False, without making that (H, W, 3) copy (the
        key-part stage counts the garment's normals only).  None: every
        valid normal.

    Returns
    -------
    (H, W) float32 ndarray
        Entropy in nats, in [0, log(min(bins**2, (2 radius + 1)**2))]; NaN where
        the window holds no valid normal or the pixel was not computed.

    Notes
    -----
    Bins: inclination ``floor(arccos(n_z) / pi * bins)``, azimuth
    ``floor((atan2(n_y, n_x) + pi) / (2 pi) * bins)`` (the azimuth shifted to
    start at 0, its range 2 pi), both clipped to ``bins - 1``.
    Entropy ``-sum_b p_b log p_b = log n - (1 / n) sum_b c_b log c_b`` with
    ``c_b`` the counts of the ``n`` valid normals of the window.
    """
    radius = _check_int(radius, "radius", 0)
    stride = _check_int(stride, "stride", 1)
    n = _check_normals(normals)
    bins = _check_bins(bins)
    h, w = n.shape[:2]
    want = np.zeros((h, w), bool)
    want[::stride, ::stride] = True
    need = None
    if only is not None:
        only = np.asarray(only)
        if only.shape != (h, w):
            raise ValueError(f"only must have shape {(h, w)}, got {only.shape}")
        need = only.astype(bool)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != (h, w):
            raise ValueError(f"mask must have shape {(h, w)}, got {mask.shape}")
        want &= mask.astype(bool)
        # bins are needed only within the windows of the wanted pixels
        k = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
        near = cv2.dilate(
            want.view(np.uint8), k, borderType=cv2.BORDER_CONSTANT, borderValue=0
        ).view(bool)
        need = near if need is None else near & need
    ids = orientation_bins(n, bins, need=need)
    out = np.full((h, w), np.nan, np.float32)
    side = min(2 * radius + 1, h) * min(2 * radius + 1, w)
    c = np.arange(side + 2, dtype=np.float64)
    clogc = np.zeros_like(c)
    clogc[1:] = c[1:] * np.log(c[1:])
    rows = np.nonzero(want.any(axis=1))[0]
    if rows.size == 0:
        return out
    nb = int(bins) ** 2
    if h * w >= 4096 and rows.size >= 8:
        # two halves of the wanted rows, one per core (numba releases the GIL)
        mid = int(rows[rows.size // 2])
        futs = [
            _pool().submit(_entropy_rows, ids, nb, radius, want, 0, mid, clogc, out),
            _pool().submit(_entropy_rows, ids, nb, radius, want, mid, h, clogc, out),
        ]
        for f in futs:
            f.result()
    else:
        _entropy_rows(ids, nb, radius, want, 0, h, clogc, out)
    return out


def entropy_candidates(entropy, mask, min_distance=5, max_candidates=20, threshold_abs=None):
    """Local maxima of the entropy image on the garment (the paper's candidate points).

    Parameters
    ----------
    entropy : (H, W) float ndarray
        :func:`orientation_entropy` output (NaN where undefined).
    mask : (H, W) bool ndarray
        The garment; maxima outside it are not returned.
    min_distance : int
        Minimum separation of two maxima in pixels (``peak_local_max``).
    max_candidates : int
        At most this many maxima, the highest.
    threshold_abs : float or None
        Minimum entropy of a maximum (strictly greater); None: 0, so flat
        (single-orientation) areas give none.

    Returns
    -------
    (N, 2) int64 ndarray
        ``rc`` (row, col) of the maxima, highest entropy first (ties by row,
        then column); ``(0, 2)`` when there is none.

    Notes
    -----
    The maxima of ``skimage.feature.peak_local_max(image, min_distance,
    threshold_abs, exclude_border=False, num_peaks=max_candidates)`` on the
    entropy with NaN and off-mask pixels set below every value.
    """
    e = np.asarray(entropy)
    if e.ndim != 2:
        raise ValueError(f"entropy must be 2-D (H, W), got shape {e.shape}")
    m = np.asarray(mask)
    if m.shape != e.shape:
        raise ValueError(f"mask must have shape {e.shape}, got {m.shape}")
    min_distance = _check_int(min_distance, "min_distance", 1)
    max_candidates = _check_int(max_candidates, "max_candidates", 0)
    thr = 0.0 if threshold_abs is None else float(threshold_abs)
    m = m.astype(bool, copy=False)
    rows = np.flatnonzero(m.any(axis=1))
    if max_candidates == 0 or rows.size == 0:
        return np.zeros((0, 2), np.int64)
    # The mask's bounding box grown by one pixel: outside it every pixel is at the floor, below
    # every value, so the maxima, their order and ties are those of the whole image (the box's
    # rim is floor too, so the replicated border adds nothing).
    cols = np.flatnonzero(m[rows[0] : rows[-1] + 1].any(axis=0))
    h, w = m.shape
    r0, r1 = max(int(rows[0]) - 1, 0), min(int(rows[-1]) + 2, h)
    c0, c1 = max(int(cols[0]) - 1, 0), min(int(cols[-1]) + 2, w)
    e, m = e[r0:r1, c0:c1], m[r0:r1, c0:c1]
    ok = m & np.isfinite(e)
    if not ok.any():
        return np.zeros((0, 2), np.int64)
    floor_ = min(thr, float(e[ok].min())) - 1.0
    if e.dtype == np.float32:
        # float32 entropy (orientation_entropy's output) stays float32 for cv2.dilate: every
        # value is exact, so the maxima, their order and ties are those of the float64 image.
        # The floor is rounded down, never up.
        f32 = np.float32(floor_)
        if float(f32) > floor_:
            f32 = np.nextafter(f32, np.float32(-np.inf))
        img = np.where(ok, e, f32).astype(np.float32, copy=False)
    else:
        img = np.where(ok, e, floor_).astype(np.float64)
    rc = peak_local_max(img, min_distance, thr, max_candidates)
    return rc[ok[rc[:, 0], rc[:, 1]]] + np.array([r0, c0], np.int64)


def _check_normals(normals):
    n = np.asarray(normals)
    if n.ndim != 3 or n.shape[2] != 3:
        raise ValueError(f"normals must have shape (H, W, 3), got {n.shape}")
    if not np.issubdtype(n.dtype, np.floating):
        raise TypeError(f"normals must be floating point, got {n.dtype}")
    return n


def _check_bins(bins):
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise ValueError(f"bins must be a positive integer, got {bins!r}")
    return int(bins)


def _check_int(value, name, minimum):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
