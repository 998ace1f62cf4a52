"""The Frangi vesselness of a depth image reduced by an integer factor, brought back to full size.

The wrinkle stages' cheaper vesselness.  Martínez & Ruiz-del-Solar (arXiv
1706.06694), Sec. 3.2, filter the depth image at scales sigma of 2-5 pixels;
a Gaussian of sigma >= 2 pixels keeps almost nothing that a 2 x 2 block
average loses, so the same scales can be seen on an image ``factor`` times
smaller, at sigma / ``factor`` of its pixels:

1. the image is reduced by block averages of ``factor`` x ``factor`` pixels
   (its last rows and columns repeated up to a multiple of ``factor``);
2. :func:`.vesselness.frangi` runs on it with the sigmas divided by
   ``factor``, on the blocks that hold a pixel of ``where`` and their
   8-neighbours (so that every pixel of ``where`` has its four interpolation
   sources computed);
3. the response is interpolated back bilinearly (``cv2.resize``, pixel
   centres aligned) and set to 0 off ``where``.

The Hessian of the reduced image is ``factor**2`` times the full one (its
pixels are ``factor`` times wider), so a given ``gamma`` is scaled by
``factor**2``; ``gamma=None`` keeps scikit-image's rule (half the largest
Hessian norm at the first sigma) on the reduced image.  Frangi's response
(eq. (13)/(15) of Frangi et al. 1998) depends on ratios of eigenvalues and on
their norm over ``gamma``, so the factor leaves it in [0, 1) and about where
it was: on the 29 real frames (sigmas 2-5, factor 2) the wrinkle candidates
number and lie as before, and the filter's CPU time drops from about 24 ms
to about 6 ms a frame (``docs/benchmarks.md``).  ``factor=1`` is
:func:`.vesselness.frangi` itself, bit for bit scikit-image's response.
"""

from __future__ import annotations

import cv2
import numpy as np

from .vesselness import _check_image, _check_sigmas, _check_where, frangi

__all__ = ["frangi_reduced"]


def _blocks(image, factor):
    """(H, W) -> (ceil(H / f), ceil(W / f)) block means, the edge repeated to a multiple of f.

    ``cv2.resize`` with ``INTER_AREA`` at an integer factor averages the blocks
    (in float32 for a float32 image; a seventieth of the time of a numpy mean over
    the reshaped blocks, 0.05 against 3.4 ms at 640 x 480).
    """
    h, w = image.shape
    ph, pw = -h % factor, -w % factor
    if ph or pw:
        image = cv2.copyMakeBorder(image, 0, ph, 0, pw, cv2.BORDER_REPLICATE)
    hh, ww = image.shape[0] // factor, image.shape[1] // factor
    return cv2.resize(image, (ww, hh), interpolation=cv2.INTER_AREA)


def frangi_reduced(
    image,
    sigmas,
    factor=2,
    alpha=0.5,
    beta=0.5,
    gamma=None,
    black_ridges=True,
    *,
    where=None,
    workers=2,
):
    """Multiscale Frangi vesselness computed on the image reduced ``factor`` times.

    Parameters
    ----------
    image : (H, W) array_like, real, NaN-free
        E.g. the NaN-filled depth (:func:`.vesselness.fill_nan`).
    sigmas : iterable of float
        Scales in pixels of ``image`` (all > 0); the reduced image is filtered
        at ``sigma / factor``.
    factor : int, >= 1
        Side of the averaged blocks; 1: :func:`.vesselness.frangi` unchanged.
    alpha, beta, black_ridges, workers
        As :func:`.vesselness.frangi`.
    gamma : float or None
        Structuredness sensitivity for ``image``'s own Hessian (scaled by
        ``factor**2`` for the reduced one); None: scikit-image's rule on the
        reduced image.
    where : (H, W) bool array_like or None, keyword-only
        Pixels whose response is wanted; 0 elsewhere.  None: every pixel.

    Returns
    -------
    (H, W) ndarray, float32 for float16/float32 input, float64 otherwise
        The response in [0, 1), at ``image``'s resolution.
    """
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)):
        raise TypeError(f"factor must be an int, got {type(factor).__name__}")
    if factor < 1:
        raise ValueError(f"factor must be >= 1, got {factor!r}")
    if factor == 1:
        return frangi(
            image, sigmas, alpha, beta, gamma, black_ridges, where=where, workers=workers
        )
    image, dtype = _check_image(image)
    sigmas = _check_sigmas(sigmas)
    h, w = image.shape
    small_where = None
    if where is not None:
        where = _check_where(where, image.shape)
        if not where.any():
            return np.zeros((h, w), dtype)
        # the blocks holding a pixel of where, and their 8-neighbours: bilinear
        # interpolation at a pixel reads the 2 x 2 block centres around it
        # 255 per pixel of where: a block that holds one pixel of it averages to > 0
        small_where = _blocks(where.astype(np.uint8) * np.uint8(255), factor)
        small_where = cv2.dilate(small_where, np.ones((3, 3), np.uint8)) > 0
    small = _blocks(np.ascontiguousarray(image, dtype=dtype), factor)
    v = frangi(
        small,
        [s / factor for s in sigmas],
        alpha,
        beta,
        None if gamma is None else gamma * factor**2,
        black_ridges,
        where=small_where,
        workers=workers,
    )
    hh, ww = small.shape
    out = cv2.resize(v, (ww * factor, hh * factor), interpolation=cv2.INTER_LINEAR)[:h, :w]
    if where is not None:
        out[~where] = 0
    return np.ascontiguousarray(out, dtype=dtype)
