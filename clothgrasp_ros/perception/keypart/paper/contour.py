"""Key-part contour around a candidate: an active contour on a local crop (stage 5).

Martínez & Ruiz-del-Solar (arXiv 1706.06694), Sec. 3.1: a snake is initialised
around each candidate point (a local maximum of the orientation entropy) and
adapts to the key part: the collar band with the neck opening, or the
waistband.  The points inside the snake are the region whose VFH descriptor is
classified.

The snake is the Kass-Witkin-Terzopoulos model as scikit-image implements it
(``skimage.segmentation.active_contour``): internal energy
``alpha |v'|^2 + beta |v''|^2``, external energy ``-E(v)``, a semi-implicit
Euler step ``v <- (A + gamma I)^-1 (gamma v + grad E(v))`` with each point's
move bounded by ``max_px_move * tanh(.)``, closed (periodic) contour.  Here:

- the external image ``E`` is the edge strength of the height above the crop's
  farthest point (Sobel magnitude of the Gaussian-smoothed, NaN-filled depth,
  scaled to [0, 1] in the crop): the collar band's and waistband's steps;
- it runs on a crop of side ``2 crop_radius + 1`` around the candidate,
  downsampled ``downsample`` times (the band's step survives; the cost drops
  with the square);
- initialised as a circle of ``init_radius`` around the candidate, it shrinks
  (elasticity ``alpha``) until the outer edge of the band holds it.

``method="snake"`` (default) is our own vectorised implementation of exactly
those update equations: the pentadiagonal matrix inverse is computed once per
(n_points, alpha, beta, gamma) and cached, the gradient of ``E`` is
precomputed and sampled bilinearly, and all candidates of a frame move
together as one (n_points, K) array (a snake that has converged stops), so a
frame with K candidates costs one Python loop, not K.  ``method="skimage"``
calls ``skimage.segmentation.active_contour`` on the same crop and energy
image (``w_line=1, w_edge=0``, so both see the same ``E``): the reference.  On the
synthetic collar of ``test/test_contour.py`` both reach the same IoU (0.95 at
``sigma`` 2, full resolution, the defaults); with more noise skimage can stop
at its initial circle while the snake does not.

Each crop is cut from the frame (NaN outside it) and each region filled on its crop, not
on padded or full-frame images; the kernel sums the matrix product of a row in order, four
rows at a time.  Both are bit for bit the previous code (``test/test_descriptor_fast.py``).
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
from numba import njit

__all__ = ["keypart_region", "keypart_regions", "snake_matrix", "evolve_snakes"]

_METHODS = ("snake", "skimage")


@functools.lru_cache(maxsize=16)
def snake_matrix(n, alpha, beta, gamma):
    """``(A + gamma I)^-1`` of the periodic snake, as scikit-image builds it.

    Parameters
    ----------
    n : int, number of snake points (>= 5)
    alpha, beta, gamma : float

    Returns
    -------
    (n, n) float64, read-only (cached per argument tuple).
    """
    eye = np.eye(n)
    a = np.roll(eye, -1, axis=0) + np.roll(eye, -1, axis=1) - 2 * eye
    b = (
        np.roll(eye, -2, axis=0)
        + np.roll(eye, -2, axis=1)
        - 4 * np.roll(eye, -1, axis=0)
        - 4 * np.roll(eye, -1, axis=1)
        + 6 * eye
    )
    A = -alpha * a + beta * b
    inv = np.linalg.inv(A + gamma * eye)
    inv.setflags(write=False)
    return inv


def evolve_snakes(
    gx, gy, x, y, alpha=0.01, beta=0.1, gamma=0.01, max_px_move=1.0, max_iter=200, convergence=0.1
):
    """Move K closed snakes on K external-force images together.

    The update of ``skimage.segmentation.active_contour`` (periodic boundary),
    including its convergence test (every 11th iteration, the smallest over the
    last 10 saved states of the largest per-point L1 move is below
    ``convergence``), applied to every snake until all have converged.

    Parameters
    ----------
    gx, gy : (K, h, w) float arrays
        d E / d col and d E / d row of each snake's external image.
    x, y : (n, K) float64 arrays
        Column and row of the n points of each snake, in the crop's pixels;
        modified in place and returned.

    Returns
    -------
    x, y : (n, K) float64
    iterations : int
    """
    K, h, w = gx.shape
    n = x.shape[0]
    inv = snake_matrix(int(n), float(alpha), float(beta), float(gamma))
    # One numba loop over the iterations, the update equations above; the matrix product is
    # summed in order instead of by BLAS, so points differ from the numpy loop
    # (test/test_fast_paths.py) by ~1e-12 px.
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    it = _evolve(
        np.ascontiguousarray(gx).reshape(-1),
        np.ascontiguousarray(gy).reshape(-1),
        K,
        h,
        w,
        inv,
        x,
        y,
        float(gamma),
        float(max_px_move),
        int(max_iter),
        float(convergence),
    )
    return x, y, it


@njit(cache=True, nogil=True)
def _evolve(fgx, fgy, K, h, w, inv, x, y, gamma, max_px_move, max_iter, convergence):
    """The iterations of :func:`evolve_snakes` in place on ``x``, ``y``; returns the count."""
    n = x.shape[0]
    order = 10
    xsave = np.empty((order, n, K))
    ysave = np.empty((order, n, K))
    fx = np.empty((n, K))
    fy = np.empty((n, K))
    mx = np.empty((n, K))
    my = np.empty((n, K))
    active = np.ones(K, np.bool_)
    invt = np.ascontiguousarray(inv.T)
    sx = np.empty(n)
    sy = np.empty(n)
    fk = np.empty(n)
    gk = np.empty(n)
    hw = h * w
    it = 0
    for it in range(max_iter):
        for i in range(n):
            for k in range(K):
                xc = min(max(x[i, k], 0.0), w - 1.000001)
                yc = min(max(y[i, k], 0.0), h - 1.000001)
                x0 = int(xc)
                y0 = int(yc)
                fx_ = xc - x0
                fy_ = yc - y0
                i00 = k * hw + y0 * w + x0
                w00 = (1 - fx_) * (1 - fy_)
                w01 = fx_ * (1 - fy_)
                w10 = (1 - fx_) * fy_
                w11 = fx_ * fy_
                fx[i, k] = (
                    fgx[i00] * w00
                    + fgx[i00 + 1] * w01
                    + fgx[i00 + w] * w10
                    + fgx[i00 + w + 1] * w11
                )
                fy[i, k] = (
                    fgy[i00] * w00
                    + fgy[i00 + 1] * w01
                    + fgy[i00 + w] * w10
                    + fgy[i00 + w + 1] * w11
                )
        for i in range(n):
            for k in range(K):
                fx[i, k] += gamma * x[i, k]
                fy[i, k] += gamma * y[i, k]
        for k in range(K):
            if not active[k]:
                continue
            # (inv @ f)[i] = sum over j of inv[i, j] f[j], each summed in order j = 0 .. n-1
            # (the bits of the previous one-row-at-a-time loop), but four rows at once in
            # registers: four independent addition chains instead of one long dependent one.
            # 6 snakes x 40 points x 200 iterations: 3.2 -> 1.9 ms (np.tanh is ~0.7 ms of it).
            for j in range(n):
                fk[j] = fx[j, k]
                gk[j] = fy[j, k]
            i0 = 0
            while i0 + 4 <= n:
                # four rows' sums in registers (no store per step)
                a0 = 0.0
                a1 = 0.0
                a2 = 0.0
                a3 = 0.0
                b0 = 0.0
                b1 = 0.0
                b2 = 0.0
                b3 = 0.0
                for j in range(n):
                    u = fk[j]
                    v = gk[j]
                    a0 += invt[j, i0] * u
                    a1 += invt[j, i0 + 1] * u
                    a2 += invt[j, i0 + 2] * u
                    a3 += invt[j, i0 + 3] * u
                    b0 += invt[j, i0] * v
                    b1 += invt[j, i0 + 1] * v
                    b2 += invt[j, i0 + 2] * v
                    b3 += invt[j, i0 + 3] * v
                sx[i0] = a0
                sx[i0 + 1] = a1
                sx[i0 + 2] = a2
                sx[i0 + 3] = a3
                sy[i0] = b0
                sy[i0 + 1] = b1
                sy[i0 + 2] = b2
                sy[i0 + 3] = b3
                i0 += 4
            for i in range(i0, n):
                a0 = 0.0
                b0 = 0.0
                for j in range(n):
                    a0 += invt[j, i] * fk[j]
                    b0 += invt[j, i] * gk[j]
                sx[i] = a0
                sy[i] = b0
            for i in range(n):
                mx[i, k] = max_px_move * np.tanh(sx[i] - x[i, k])
                my[i, k] = max_px_move * np.tanh(sy[i] - y[i, k])
        for k in range(K):
            if not active[k]:
                continue
            for i in range(n):
                x[i, k] += mx[i, k]
                y[i, k] += my[i, k]
        j = it % (order + 1)
        if j < order:
            xsave[j] = x
            ysave[j] = y
        else:
            anyactive = False
            for k in range(K):
                if not active[k]:
                    continue
                best = np.inf
                for s in range(order):
                    mv = 0.0
                    for i in range(n):
                        d = abs(xsave[s, i, k] - x[i, k]) + abs(ysave[s, i, k] - y[i, k])
                        if d > mv:
                            mv = d
                    if mv < best:
                        best = mv
                if best < convergence:
                    active[k] = False
                else:
                    anyactive = True
            if not anyactive:
                break
    return it + 1


def _check_inputs(depth, garment_mask, candidates_rc):
    d = np.asarray(depth)
    if d.ndim != 2:
        raise ValueError(f"depth must be a 2-D (H, W) array, got shape {d.shape}")
    if not np.issubdtype(d.dtype, np.floating):
        raise TypeError(
            f"depth must be a float array (metres, NaN = no depth), got dtype {d.dtype}"
        )
    if garment_mask is None:
        m = np.isfinite(d)
    else:
        m = np.asarray(garment_mask)
        if m.shape != d.shape:
            raise ValueError(f"garment_mask must have the shape of depth {d.shape}, got {m.shape}")
        if m.dtype != bool:
            raise TypeError(f"garment_mask must be a bool array, got dtype {m.dtype}")
    c = np.asarray(candidates_rc, dtype=np.float64)
    if c.ndim == 1:
        c = c.reshape(1, -1)
    if c.ndim != 2 or c.shape[1] != 2 or not np.isfinite(c).all():
        raise ValueError(
            f"candidate_rc must be finite (row, col) pairs, got shape {np.shape(candidates_rc)}"
        )
    H, W = d.shape
    if ((c[:, 0] < 0) | (c[:, 0] > H - 1) | (c[:, 1] < 0) | (c[:, 1] > W - 1)).any():
        raise ValueError(f"candidate_rc must lie inside the (H, W) = {(H, W)} image")
    return d.astype(np.float32, copy=False), m, c


def _energy(crop, sigma):
    """External image E of one crop: Sobel magnitude of the smoothed height, in [0, 1].

    ``crop`` is float32 depth (metres) with NaN; NaN become the crop's
    farthest valid depth (the lowest surface, i.e. table-like).
    Returns None when the crop holds no valid depth.
    """
    ok = np.isfinite(crop)
    if not ok.any():
        return None
    far = float(crop[ok].max())
    height = np.where(ok, far - crop, 0.0).astype(np.float32)
    if sigma > 0:
        height = cv2.GaussianBlur(height, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    gx = cv2.Sobel(height, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(height, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    # Not cv2.magnitude: its SIMD body and scalar tail round differently, so its result depends
    # on the buffers' alignment; numpy's float32 multiply, add and sqrt are correctly rounded
    # whatever it is.
    e = np.sqrt(gx * gx + gy * gy)
    top = float(e.max())
    return e / top if top > 0 else e


def keypart_regions(
    depth,
    garment_mask,
    candidates_rc,
    crop_radius=60,
    method="snake",
    init_radius=None,
    downsample=1,
    sigma=2.0,
    n_points=40,
    alpha=0.01,
    beta=0.1,
    gamma=0.01,
    max_px_move=1.0,
    max_iter=200,
    convergence=0.1,
):
    """Snakes around several candidates of one frame (see :func:`keypart_region`).

    Returns
    -------
    list of (contour_rc, region), one per candidate, in order.
    """
    d, m, c = _check_inputs(depth, garment_mask, candidates_rc)
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    if (
        isinstance(crop_radius, bool)
        or not isinstance(crop_radius, (int, np.integer))
        or crop_radius < 4
    ):
        raise ValueError(f"crop_radius must be an integer >= 4, got {crop_radius!r}")
    if (
        isinstance(downsample, bool)
        or not isinstance(downsample, (int, np.integer))
        or downsample < 1
    ):
        raise ValueError(f"downsample must be an integer >= 1, got {downsample!r}")
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 8:
        raise ValueError(f"n_points must be an integer >= 8, got {n_points!r}")
    if init_radius is None:
        init_radius = 0.9 * crop_radius
    if not (0 < float(init_radius) <= crop_radius):
        raise ValueError(f"init_radius must be in (0, crop_radius], got {init_radius!r}")
    H, W = d.shape
    R = int(crop_radius)
    s = int(downsample)
    side = 2 * R + 1
    small = (side + s - 1) // s  # crop side after downsampling
    centres = np.rint(c).astype(np.int64)
    energies, valid = [], []
    for r0, c0 in centres:
        # The crop of side 2R + 1 around the candidate, NaN outside the image (what a NaN
        # border of R pixels around the whole frame gives, without padding the frame).
        crop = np.full((side, side), np.nan, np.float32)
        a0, a1 = max(r0 - R, 0), min(r0 + R + 1, H)
        b0, b1 = max(c0 - R, 0), min(c0 + R + 1, W)
        crop[a0 - (r0 - R) : a1 - (r0 - R), b0 - (c0 - R) : b1 - (c0 - R)] = d[a0:a1, b0:b1]
        if s > 1:
            # Area average ignoring NaN: sum of values / count of valid.
            ok = np.isfinite(crop)
            num = cv2.resize(
                np.where(ok, crop, 0).astype(np.float32),
                (small, small),
                interpolation=cv2.INTER_AREA,
            )
            den = cv2.resize(ok.astype(np.float32), (small, small), interpolation=cv2.INTER_AREA)
            with np.errstate(invalid="ignore", divide="ignore"):
                crop = np.where(den > 0, num / den, np.nan).astype(np.float32)
        e = _energy(crop, float(sigma))
        valid.append(e is not None)
        energies.append(e if e is not None else np.zeros((small, small), np.float32))
    E = np.stack(energies)  # (K, small, small)
    # Crop pixel p (full res, 0..side-1) <-> downsampled coordinate (p + 0.5) / s - 0.5.
    t = np.linspace(0, 2 * np.pi, int(n_points), endpoint=False)
    ctr = (R + 0.5) / s - 0.5
    rad = float(init_radius) / s
    K = len(centres)
    x = np.repeat((ctr + rad * np.cos(t))[:, None], K, axis=1)
    y = np.repeat((ctr + rad * np.sin(t))[:, None], K, axis=1)
    if method == "snake":
        gy = np.gradient(E, axis=1)
        gx = np.gradient(E, axis=2)
        x, y, _ = evolve_snakes(
            gx, gy, x, y, alpha, beta, gamma, max_px_move, max_iter, convergence
        )
    else:
        # scikit-image's snake: the reference backend only
        from skimage.segmentation import (
            active_contour,  # the reference method only: a heavy import
        )

        for k in range(K):
            snake = active_contour(
                E[k].astype(np.float64),
                np.stack([y[:, k], x[:, k]], axis=1),
                alpha=alpha,
                beta=beta,
                gamma=gamma,
                w_line=1.0,
                w_edge=0.0,
                max_px_move=max_px_move,
                max_num_iter=max_iter,
                convergence=convergence,
            )
            y[:, k], x[:, k] = snake[:, 0], snake[:, 1]
    out = []
    for k, (r0, c0) in enumerate(centres):
        if not valid[k]:
            out.append((np.empty((0, 2)), np.zeros((H, W), bool)))
            continue
        # Back to full-resolution image pixels, clipped to the crop and the image.
        rows = (y[:, k] + 0.5) * s - 0.5 + (r0 - R)
        cols = (x[:, k] + 0.5) * s - 0.5 + (c0 - R)
        rows = np.clip(rows, max(r0 - R, 0), min(r0 + R, H - 1))
        cols = np.clip(cols, max(c0 - R, 0), min(c0 + R, W - 1))
        contour = np.stack([rows, cols], axis=1)
        # The polygon lies in the crop (clipped above): filled on the crop, with the
        # vertices shifted by whole pixels (the same pixels), and and-ed with the mask
        # there; the rest of the frame stays False.
        pts = np.rint(contour[:, ::-1]).astype(np.int32)
        a0, a1 = max(r0 - R, 0), min(r0 + R, H - 1) + 1
        b0, b1 = max(c0 - R, 0), min(c0 + R, W - 1) + 1
        fill = np.zeros((a1 - a0, b1 - b0), np.uint8)
        cv2.fillPoly(fill, [(pts - np.int32([b0, a0])).reshape(-1, 1, 2)], 1)
        region = np.zeros((H, W), bool)
        region[a0:a1, b0:b1] = fill.view(bool) & m[a0:a1, b0:b1]
        out.append((contour, region))
    return out


def keypart_region(depth, garment_mask, candidate_rc, crop_radius=60, method="snake", **kwargs):
    """Active contour around one candidate and the region it encloses.

    Parameters
    ----------
    depth : (H, W) float32/float64, metres, NaN where no depth
    garment_mask : (H, W) bool or None (None: the valid depth)
    candidate_rc : (2,) (row, col) of the candidate, inside the image
    crop_radius : int, pixels (full resolution)
        Half side of the square crop the snake lives in; the contour never
        leaves it.
    method : {"snake", "skimage"}
        ``"snake"``: the vectorised implementation (default);
        ``"skimage"``: ``skimage.segmentation.active_contour`` (reference).
    **kwargs
        ``init_radius`` (pixels, default 0.9 crop_radius), ``downsample``
        (1), ``sigma`` (2.0, crop pixels after downsampling), ``n_points``
        (40), ``alpha`` (0.01), ``beta`` (0.1), ``gamma`` (0.01),
        ``max_px_move`` (1.0), ``max_iter`` (200), ``convergence`` (0.1): the
        parameters of ``active_contour``, in downsampled crop pixels.

    Returns
    -------
    contour_rc : (M, 2) float64
        Closed contour (the last point joins the first; not repeated) in
        full-resolution image (row, col), in the order of the initial
        circle: starting at the candidate's right (+col) and turning toward
        +row, i.e. clockwise on screen (rows down).
        M = n_points; M = 0 when the crop holds no valid depth.
    region : (H, W) bool
        Polygon fill of the contour (``cv2.fillPoly``) intersected with the
        garment mask.
    """
    return keypart_regions(
        depth,
        garment_mask,
        np.asarray(candidate_rc, dtype=np.float64).reshape(1, 2),
        crop_radius=crop_radius,
        method=method,
        **kwargs,
    )[0]
