"""Multiscale Frangi vesselness of the depth image (wrinkle analysis).

Martínez & Ruiz-del-Solar (arXiv 1706.06694), Sec. "wrinkle analysis": the
wrinkles of the garment are the ridges of the depth image, enhanced with the
multiscale vesselness filter of Frangi et al. (1998).

:func:`frangi` returns the same values as ``skimage.filters.frangi`` 0.26
(contract of ``docs/design.md``) but is built on OpenCV separable filters.  What
scikit-image 0.26 does, reproduced step by step here:

* the image is cast to float32 (float16/float32 input) or float64 (anything
  else); ``black_ridges=False`` negates it;
* per sigma, the Hessian comes from ``hessian_matrix(image, sigma,
  mode='reflect', use_gaussian_derivatives=True)``: two successive
  ``scipy.ndimage.gaussian_filter`` calls with ``sigma / sqrt(2)``,
  ``truncate=8`` (``100`` when a sigma is <= 1) and a first-order derivative
  along one axis (Hrr = Dr(Dr(I)), Hrc = Dc(Dr(I)), Hcc = Dc(Dc(I))); no
  ``sigma**2`` scale normalisation;
* eigenvalues in closed form ``(Hrr + Hcc) / 2 +- sqrt(Hrc**2 + ((Hrr - Hcc) / 2)**2)``,
  sorted by absolute value (stable: on ties the larger one stays first);
  ``lambda2`` clipped at 1e-10 (so a ridge of the wrong polarity gets zero);
* ``gamma`` (when None) is half the maximum over the image of the Frobenius
  norm ``s = sqrt(l1**2 + l2**2)`` at the FIRST sigma (1 when that is 0),
  then kept for the other sigmas;
* ``V = exp(-rb**2 / (2 beta**2)) * (1 - exp(-s**2 / (2 gamma**2)))`` with
  ``rb = |l1| / l2`` (``alpha`` has no effect in 2D); the maximum over sigmas
  (starting from 0).

scipy's ``mode='reflect'`` (``d c b a | a b c d``) is OpenCV's
``BORDER_REFLECT`` (not ``BORDER_REFLECT_101``).  scipy correlates with the
reversed kernel, i.e. convolves; the kernels below are passed already reversed
to ``cv2.sepFilter2D`` (a correlation).

How: every 1-D pass is ``cv2.filter2D`` with a 1 x L kernel; the float32
path drops taps under 1e-7 of the kernel's peak (scipy keeps 8 standard
deviations) and subtracts the median depth first (derivatives ignore
constants; float32 keeps its precision for the small depth variations); the
per-pixel eigenvalue stage is one branch-free numba loop plus numpy's SIMD
``exp``; the scales can run in a thread pool (``workers``; cv2 and numba
release the GIL).

Only part of the image (``where=``, the garment in the pipeline): each scale
is filtered over the bounding box of ``where`` grown by the support of two
successive separable passes (2 x the trimmed kernel radius per axis) and
clipped to the image, and each pass after the first skips the rows the next
one does not need; the result at the ``where`` pixels is bit for bit the
whole-image one (tested on random crops and real frames).  Three things make
that hold: a crop's reflected border never reaches a pixel that is used;
OpenCV computes the last ``width % lanes`` columns of a row in a scalar loop
whose rounding differs from its SIMD body's (by an ulp or so), so the crop's
width is a multiple of 64 (or, for a full width that is not, the crop runs to the
right border from a 64-aligned column); kernels of 50 taps or more, where
OpenCV may switch to a DFT, are not cropped.  ``gamma=None`` takes the
maximum over the whole image at the first sigma, so that scale is filtered
in full.  On the 29 real frames (640 x 480, sigmas (2, 3, 4, 5), the
garment's box ~60 % of the frame; shared 2-core machine, median) the CPU
time goes from 33 ms (whole frame) to 23 ms per frame.  More is not possible
with the same values: the 1-D passes already run near the SIMD and memory
limits, and the first scale's whole frame (for gamma) is a fifth of the
work.  (The wrinkle stage's default since 2026-12-25 filters a half-size
image instead, :mod:`.reduced`: other values, the same grasp points, a
quarter of the work.)
Parity on real frames: float32 against skimage's float64 result, max 2.0e-3
and 99.9th percentile < 1e-6 (skimage's own float32 result is off by up to
0.026); float64 against skimage float64: max 3.3e-10.

Units: the pipeline feeds the NaN-filled depth in metres as float32
(:func:`fill_nan`).  Frangi's response is invariant to a global scale of the
image except for the 1e-10 clip of ``lambda2``, so metres and millimetres give
the same mask of ridges.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np
from numba import njit

from .._threads import thread_pool
from ..scene.depth_fill import fill_nan

__all__ = ["frangi", "fill_nan", "gaussian_kernel1d"]


def gaussian_kernel1d(sigma: float, order: int, radius: int) -> np.ndarray:
    """scipy.ndimage's 1-D Gaussian (order 0) or Gaussian-derivative (order 1) kernel.

    The same arithmetic as ``scipy.ndimage._filters._gaussian_kernel1d``
    (sampled, normalised to sum 1 before differentiation), returned in
    correlation order (reversed), as ``gaussian_filter1d`` uses it.

    Returns
    -------
    (2 * radius + 1,) float64 ndarray
    """
    if order not in (0, 1):
        raise ValueError(f"order must be 0 or 1, got {order!r}")
    sigma2 = sigma * sigma
    x = np.arange(-radius, radius + 1)
    phi_x = np.exp(-0.5 / sigma2 * x**2)
    phi_x = phi_x / phi_x.sum()
    if order == 1:
        # q(x) = -x / sigma^2 (scipy's polynomial recursion for order 1)
        q = (x[:, None] ** np.arange(2)).dot(np.array([0.0, -1.0 / sigma2]))
        phi_x = q * phi_x
    return phi_x[::-1].copy()


def _pass(image, kernel, axis):
    """1-D correlation along ``axis`` with scipy's 'reflect' border (OpenCV BORDER_REFLECT).

    ``cv2.filter2D`` with a 1 x L (or L x 1) kernel.
    """
    h, w = image.shape
    r = len(kernel) // 2
    k = kernel.astype(image.dtype)[None, :] if axis == 1 else kernel.astype(image.dtype)[:, None]
    ddepth = cv2.CV_64F if image.dtype == np.float64 else cv2.CV_32F
    if r >= (w if axis == 1 else h):
        # kernel longer than the image: scipy reflects again and again (np.pad
        # 'symmetric' does the same); OpenCV's border code does not.
        pad = ((0, 0), (r, r)) if axis == 1 else ((r, r), (0, 0))
        padded = np.pad(image, pad, mode="symmetric")
        out = cv2.filter2D(padded, ddepth, k, borderType=cv2.BORDER_CONSTANT)
        return np.ascontiguousarray(out[:, r : r + w] if axis == 1 else out[r : r + h, :])
    return cv2.filter2D(image, ddepth, k, borderType=cv2.BORDER_REFLECT)


def _reflect_filter(image, kr, kc):
    """Separable correlation: kr along axis 0 then kc along axis 1 (scipy's gaussian_filter order)."""
    return _pass(_pass(image, kr, 0), kc, 1)


# float32 path: taps whose weight is below this fraction of the kernel's peak
# are dropped (scipy keeps 8 standard deviations; beyond ~5.5 the taps are
# under float32 resolution of the result).  The float64 path keeps every tap.
_TRIM32 = 1e-7


@functools.lru_cache(maxsize=64)
def _kernels(sigma, trim):
    truncate = 8 if sigma > 1 else 100
    s = sigma / math.sqrt(2.0)
    radius = int(truncate * s + 0.5)
    g = gaussian_kernel1d(s, 0, radius)
    d = gaussian_kernel1d(s, 1, radius)
    if trim > 0:
        keep = max(
            np.nonzero(g >= trim * g.max())[0].min(),
            np.nonzero(np.abs(d) >= trim * np.abs(d).max())[0].min(),
        )
        g = g[keep : len(g) - keep].copy()
        d = d[keep : len(d) - keep].copy()
    g.flags.writeable = False
    d.flags.writeable = False
    return g, d


def _hessian(image, sigma, top=0, bottom=0):
    """Hrr, Hrc, Hcc as skimage's ``_hessian_matrix_with_gaussian`` (2D, mode reflect).

    ``top`` / ``bottom``: rows of ``image`` whose Hessian is not wanted; the
    result is rows ``[top, H - bottom)`` (H - top - bottom, W), and each pass
    after the first skips the rows it does not need.  The passes along axis 1
    mix no rows, and a pass along axis 0 on a slice of rows is exact at the
    rows more than the kernel radius away from the slice's ends, or up to an
    end that is the image's own.  Within :func:`_hessian_box` the crop has
    2 x radius rows above the box unless it starts at the image's first row
    (the same below), so every row returned is exact.
    """
    g, d = _kernels(float(sigma), _TRIM32 if image.dtype == np.float32 else 0.0)
    h = image.shape[0]
    if len(g) >= _MAX_CROP_TAPS and top + bottom > 0:
        # OpenCV's DFT path: its rounding depends on the size of what it filters
        return tuple(p[top : h - bottom] for p in _hessian(image, sigma))
    r = len(g) // 2
    n = h - top - bottom
    # rows of the first derivatives needed by the second pair of passes
    s0, s1 = max(top - r, 0), min(h - bottom + r, h)
    grad_r = _pass(_pass(image, d, 0)[s0:s1], g, 1)
    grad_c = _pass(_pass(image, g, 0)[s0:s1], d, 1)

    def second(grad, k0, k1):
        return _pass(_pass(grad, k0, 0)[top - s0 : top - s0 + n], k1, 1)

    return second(grad_r, d, g), second(grad_r, g, d), second(grad_c, g, d)


def _pool(workers=2):
    return thread_pool("frangi" if workers == 2 else f"frangi{workers}", workers)


@njit(cache=True, nogil=True, error_model="numpy")
def _eig_norm_max(hrr, hrc, hcc):
    """Max over pixels of the Frobenius norm s of the Hessian (skimage's 2 * gamma)."""
    smax = hrr[0, 0] * 0
    h, w = hrr.shape
    two = hrr.dtype.type(2.0)
    for i in range(h):
        for j in range(w):
            a = hrr[i, j]
            b = hrc[i, j]
            c = hcc[i, j]
            half = (a + c) / two
            hs = np.sqrt(b**2 + ((a - c) / two) ** 2)
            e0 = half + hs
            e1 = half - hs
            s = np.sqrt(e0**2 + e1**2)
            if s > smax:
                smax = s
    return smax


@njit(cache=True, nogil=True, error_model="numpy")
def _exponents(hrr, hrc, hcc, i0, j0, den_b, den_g, arg_b, arg_g):
    """The two exponents of Frangi's 2-D response, skimage's arithmetic in the input dtype.

    ``arg_b = -rb**2 / (2 beta**2)`` with ``rb = |l1| / max(l2, 1e-10)`` and
    ``arg_g = -s**2 / (2 gamma**2)``, eigenvalues sorted by absolute value
    (stable: on a tie the larger one is l1), for the Hessian's pixels
    ``[i0 : i0 + h, j0 : j0 + w]``, (h, w) the shape of ``arg_b``.  Branch-free
    so that LLVM vectorises it (an offset into C-contiguous arrays rather
    than a strided view, which it does not vectorise: 3x slower); the
    exponentials are left to numpy's SIMD ``exp``.  Same operations at every
    pixel (no FMA contraction), so a pixel's value does not depend on the
    crop it is computed in.
    """
    h, w = arg_b.shape
    two = hrr.dtype.type(2.0)
    clip = hrr.dtype.type(1e-10)
    for i in range(h):
        for j in range(w):
            a = hrr[i0 + i, j0 + j]
            b = hrc[i0 + i, j0 + j]
            c = hcc[i0 + i, j0 + j]
            half = (a + c) / two
            hs = np.sqrt(b**2 + ((a - c) / two) ** 2)
            e0 = half + hs
            e1 = half - hs
            swap = abs(e1) < abs(e0)
            l1 = e1 if swap else e0
            l2 = e0 if swap else e1
            arg_g[i, j] = -(l1**2 + l2**2) / den_g  # s**2 of eq. (12), before the clip
            l2 = max(l2, clip)
            arg_b[i, j] = -(l1**2 / l2**2) / den_b


def _response(hessian, beta, gamma):
    """Frangi response of one scale, exp(arg_b) * (1 - exp(arg_g)), eq. (13)/(15).

    ``hessian`` = ((Hrr, Hrc, Hcc), (i0, j0), (h, w)): the response of the
    pixels ``[i0 : i0 + h, j0 : j0 + w]`` of the Hessian arrays, (h, w).
    """
    (hrr, hrc, hcc), (i0, j0), shape = hessian
    dt = hrr.dtype.type
    arg_b = np.empty(shape, hrr.dtype)
    arg_g = np.empty(shape, hrr.dtype)
    _exponents(hrr, hrc, hcc, i0, j0, dt(2.0 * beta**2), dt(2.0) * gamma**2, arg_b, arg_g)
    np.exp(arg_b, out=arg_b)
    np.exp(arg_g, out=arg_g)
    np.subtract(dt(1.0), arg_g, out=arg_g)
    arg_b *= arg_g
    return arg_b


def _check_image(image):
    """``image`` as an array and the dtype the filter computes in; TypeError / ValueError
    naming ``image`` for one that is not a real (H, W) array."""
    image = np.asarray(image)
    if image.ndim != 2:
        raise ValueError(f"image must be 2-D (H, W), got shape {image.shape}")
    if not (np.issubdtype(image.dtype, np.number) or image.dtype == bool):
        raise TypeError(f"image must be numeric, got {image.dtype}")
    if np.iscomplexobj(image):
        raise TypeError("image must be real")
    return image, (np.float32 if image.dtype in (np.float16, np.float32) else np.float64)


def _check_sigmas(sigmas):
    """The scales as a list of floats; ValueError unless non-empty and all > 0."""
    sigmas = [float(s) for s in sigmas]
    if not sigmas or min(sigmas) <= 0:
        raise ValueError(
            f"sigmas must be a non-empty sequence of positive numbers, got {sigmas!r}"
        )
    return sigmas


def _check_where(where, shape):
    """``where`` as an array: TypeError unless bool, ValueError unless of ``shape``."""
    where = np.asarray(where)
    if where.dtype != bool:
        raise TypeError(f"where must be a bool array, got {where.dtype}")
    if where.shape != tuple(shape):
        raise ValueError(f"where must have the shape of image {tuple(shape)}, got {where.shape}")
    return where


def _where_box(where):
    """Bounding box (r0, r1, c0, c1) of the True pixels of ``where``; None when there are none."""
    rows = np.flatnonzero(where.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(where.any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def _crop_columns(b0, b1, width):
    """Widen the columns [b0, b1) of a crop so that OpenCV computes each one as on the full width.

    ``cv2.filter2D`` runs SIMD over the columns of a row and a scalar loop on
    the last ``width % lanes`` ones, whose rounding differs slightly.  A crop
    whose width is a multiple of 64 (every SIMD width) has no such tail, so
    it matches a full width that is itself a multiple of 64 (640); for any
    other full width the crop runs to the right border from a 64-aligned
    start, which leaves the same tail columns as the full width.
    """
    if width % _LANES:
        return b0 - b0 % _LANES, width
    grow = -(b1 - b0) % _LANES
    b1n = min(b1 + grow, width)
    return b0 - (grow - (b1n - b1)), b1n


def _hessian_box(image, sigma, box):
    """The Hessian of :func:`_hessian` on ``box`` = (r0, r1, c0, c1) only, bit for bit.

    Filtered over the box grown by the support of two successive separable
    passes (2 x the kernel radius, per axis), clipped to the image, then
    widened by :func:`_crop_columns`: a pixel of the box then never sees the
    crop's own reflected border, and where the crop touches the image's
    border that border is the image's.  Kernels of ``_MAX_CROP_TAPS`` taps
    or more filter the whole frame (OpenCV may switch to a DFT there, whose
    rounding depends on the image size).

    Returns
    -------
    ((Hrr, Hrc, Hcc), (0, j0), (r1 - r0, c1 - c0))
        The Hessian on the box's rows and the crop's columns, C-contiguous;
        the box starts at its column ``j0`` (see :func:`_response`).
    """
    h, w = image.shape
    r0, r1, c0, c1 = box
    g, _ = _kernels(float(sigma), _TRIM32 if image.dtype == np.float32 else 0.0)
    m = 2 * (len(g) // 2)
    if len(g) >= _MAX_CROP_TAPS:
        return _hessian(image, sigma), (r0, c0), (r1 - r0, c1 - c0)
    a0, a1 = max(r0 - m, 0), min(r1 + m, h)
    b0, b1 = _crop_columns(max(c0 - m, 0), min(c1 + m, w), w)
    parts = _hessian(image[a0:a1, b0:b1], sigma, r0 - a0, a1 - r1)
    return parts, (0, c0 - b0), (r1 - r0, c1 - c0)


# OpenCV's filter2D may use a DFT for kernels of 50 taps and more (its threshold
# depends on the type and the CPU); its result then depends on the image size.
_MAX_CROP_TAPS = 50
# a multiple of every SIMD width (in float32 lanes) that OpenCV may use
_LANES = 64


def frangi(
    image,
    sigmas=range(1, 10, 2),
    alpha=0.5,
    beta=0.5,
    gamma=None,
    black_ridges=True,
    *,
    where=None,
    workers=2,
):
    """Multiscale Frangi vesselness, equal to ``skimage.filters.frangi`` (2D, mode 'reflect').

    Parameters
    ----------
    image : (H, W) array_like, real, NaN-free
        E.g. the NaN-filled depth in metres (:func:`fill_nan`).
    sigmas : iterable of float
        Scales in pixels (all > 0).
    alpha : float
        Plate sensitivity; no effect in 2D (kept for signature parity).
    beta : float
        Blobness sensitivity (> 0).
    gamma : float or None
        Structuredness sensitivity; None: half the maximum Hessian norm at the
        first sigma over the whole image (scikit-image's rule), whatever ``where``.
    black_ridges : bool
        True detects dark ridges (local minima: wrinkles raised towards the
        camera in a depth image); False bright ridges.
    where : (H, W) bool array_like or None, keyword-only
        Pixels whose response is wanted (e.g. the garment mask).  The result
        there is bit for bit the one without ``where``; elsewhere it is 0.  Only
        the bounding box of ``where`` grown by the filters' support is
        filtered (and the whole image at the first sigma when ``gamma`` is
        None, for its maximum).  None: every pixel.
    workers : int, keyword-only
        Threads over which the scales are spread (at most the CPU count);
        1 computes in the calling thread.  The values do not depend on it.
        Two threads cut the wall time on an idle 2-core machine but cost
        more CPU time (measured 0-15 % on the real frames), which matters
        when the other core is busy (the pipeline's key-part stages).

    Returns
    -------
    (H, W) ndarray, float32 for float16/float32 input, float64 otherwise
        Maximum response over the scales, in [0, 1).

    Notes
    -----
    On float64 input the values equal scikit-image's to ~1e-15; on float32
    both compute in float32 and differ by rounding (criterion of ``docs/design.md``).
    """
    image, dtype = _check_image(image)
    img = np.ascontiguousarray(image, dtype=dtype)
    if not np.isfinite(img).all():
        raise ValueError("image must be finite (NaN-fill the depth first: fill_nan)")
    sigmas = _check_sigmas(sigmas)
    if not beta > 0:
        raise ValueError(f"beta must be > 0, got {beta!r}")
    if gamma is not None and not gamma > 0:
        raise ValueError(f"gamma must be > 0 or None, got {gamma!r}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)):
        raise TypeError(f"workers must be an int, got {type(workers).__name__}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
    h, w = img.shape
    box = (0, h, 0, w)
    if where is not None:
        where = _check_where(where, img.shape)
        box = _where_box(where)
        if box is None:
            return np.zeros_like(img)
    if not black_ridges:
        img = -img
    if img.dtype == np.float32:
        # derivatives ignore a constant: removing it keeps float32 precision
        # for the small depth variations (max error against float64 skimage
        # 1e-4 -> see tests); float64 is left untouched (exact parity).
        img = img - np.float32(np.median(img[::8, ::8]))
    r0, r1, c0, c1 = box
    g = None if gamma is None else dtype(gamma)

    def hessian(i, sigma):
        if i == 0 and g is None:
            # gamma needs the maximum over the whole image at the first sigma
            return _hessian(img, sigma), (r0, c0), (r1 - r0, c1 - c0)
        return _hessian_box(img, sigma, box)

    # cv2.filter2D is single-threaded and releases the GIL, so do numba (nogil) and numpy's exp:
    # the scales can run in a pool of threads.
    parallel = workers > 1 and len(sigmas) > 1 and (r1 - r0) * (c1 - c0) >= 4096
    idx = range(len(sigmas))
    if parallel:
        hessians = list(_pool(int(workers)).map(hessian, idx, sigmas))
    else:
        hessians = [hessian(i, s) for i, s in zip(idx, sigmas)]
    if g is None:
        g = _eig_norm_max(*hessians[0][0]) / dtype(2)
        if g == 0:
            g = dtype(1)
    if parallel:
        responses = _pool(int(workers)).map(
            _response, hessians, [float(beta)] * len(sigmas), [dtype(g)] * len(sigmas)
        )
    else:
        responses = (_response(hs, float(beta), dtype(g)) for hs in hessians)
    best = np.zeros((r1 - r0, c1 - c0), img.dtype)
    for v in responses:
        np.maximum(best, v, out=best)
    if where is None:
        return best
    out = np.zeros_like(img)
    out[r0:r1, c0:c1] = np.where(where[r0:r1, c0:c1], best, 0)
    return out
