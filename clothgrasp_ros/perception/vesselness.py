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
``exp``; the scales run in a 2-thread pool (cv2 and numba release the GIL).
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

from ._threads import thread_pool
from .depth_fill import fill_nan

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


def _hessian(image, sigma):
    """Hrr, Hrc, Hcc as skimage's ``_hessian_matrix_with_gaussian`` (2D, mode reflect)."""
    g, d = _kernels(float(sigma), _TRIM32 if image.dtype == np.float32 else 0.0)
    grad_r = _reflect_filter(image, d, g)
    grad_c = _reflect_filter(image, g, d)
    hrr = _reflect_filter(grad_r, d, g)
    hrc = _reflect_filter(grad_r, g, d)
    hcc = _reflect_filter(grad_c, g, d)
    return hrr, hrc, hcc


def _pool():
    return thread_pool("frangi")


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
def _exponents(hrr, hrc, hcc, den_b, den_g, arg_b, arg_g):
    """The two exponents of Frangi's 2-D response, skimage's arithmetic in the input dtype.

    ``arg_b = -rb**2 / (2 beta**2)`` with ``rb = |l1| / max(l2, 1e-10)`` and
    ``arg_g = -s**2 / (2 gamma**2)``, eigenvalues sorted by absolute value
    (stable: on a tie the larger one is l1).  Branch-free so that LLVM
    vectorises it; the exponentials are left to numpy's SIMD ``exp``.
    """
    h, w = hrr.shape
    two = hrr.dtype.type(2.0)
    clip = hrr.dtype.type(1e-10)
    for i in range(h):
        for j in range(w):
            a = hrr[i, j]
            b = hrc[i, j]
            c = hcc[i, j]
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
    """Frangi response of one scale (H, W): exp(arg_b) * (1 - exp(arg_g)), eq. (13)/(15)."""
    hrr, hrc, hcc = hessian
    dt = hrr.dtype.type
    arg_b = np.empty_like(hrr)
    arg_g = np.empty_like(hrr)
    _exponents(hrr, hrc, hcc, dt(2.0 * beta**2), dt(2.0) * gamma**2, arg_b, arg_g)
    np.exp(arg_b, out=arg_b)
    np.exp(arg_g, out=arg_g)
    np.subtract(dt(1.0), arg_g, out=arg_g)
    arg_b *= arg_g
    return arg_b


def frangi(image, sigmas=range(1, 10, 2), alpha=0.5, beta=0.5, gamma=None, black_ridges=True):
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
        first sigma (scikit-image's rule).
    black_ridges : bool
        True detects dark ridges (local minima: wrinkles raised towards the
        camera in a depth image); False bright ridges.

    Returns
    -------
    (H, W) ndarray, float32 for float16/float32 input, float64 otherwise
        Maximum response over the scales, in [0, 1).

    Notes
    -----
    On float64 input the values equal scikit-image's to ~1e-15; on float32
    both compute in float32 and differ by rounding (criterion of ``docs/design.md``).
    """
    image = np.asarray(image)
    if image.ndim != 2:
        raise ValueError(f"image must be 2-D (H, W), got shape {image.shape}")
    if not (np.issubdtype(image.dtype, np.number) or image.dtype == bool):
        raise TypeError(f"image must be numeric, got {image.dtype}")
    if np.iscomplexobj(image):
        raise TypeError("image must be real")
    dtype = np.float32 if image.dtype in (np.float16, np.float32) else np.float64
    img = np.ascontiguousarray(image, dtype=dtype)
    if not np.isfinite(img).all():
        raise ValueError("image must be finite (NaN-fill the depth first: fill_nan)")
    sigmas = [float(s) for s in sigmas]
    if not sigmas or min(sigmas) <= 0:
        raise ValueError(
            f"sigmas must be a non-empty sequence of positive numbers, got {sigmas!r}"
        )
    if not beta > 0:
        raise ValueError(f"beta must be > 0, got {beta!r}")
    if gamma is not None and not gamma > 0:
        raise ValueError(f"gamma must be > 0 or None, got {gamma!r}")
    if not black_ridges:
        img = -img
    if img.dtype == np.float32:
        # derivatives ignore a constant: removing it keeps float32 precision
        # for the small depth variations (max error against float64 skimage
        # 1e-4 -> see tests); float64 is left untouched (exact parity).
        img = img - np.float32(np.median(img[::8, ::8]))
    out = np.zeros_like(img)
    g = None if gamma is None else dtype(gamma)
    # cv2.filter2D is single-threaded and releases the GIL, so do numba (nogil) and numpy's exp:
    # the scales run in a 2-thread pool.
    parallel = len(sigmas) > 1 and img.size >= 4096
    if parallel:
        hessians = list(_pool().map(_hessian, [img] * len(sigmas), sigmas))
    else:
        hessians = [_hessian(img, s) for s in sigmas]
    if g is None:
        g = _eig_norm_max(*hessians[0]) / dtype(2)
        if g == 0:
            g = dtype(1)
    if parallel:
        responses = _pool().map(
            _response, hessians, [float(beta)] * len(sigmas), [dtype(g)] * len(sigmas)
        )
    else:
        responses = (_response(h, float(beta), dtype(g)) for h in hessians)
    for v in responses:
        np.maximum(out, v, out=out)
    return out
