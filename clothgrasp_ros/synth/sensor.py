"""Sensor model of a Kinect-class structured-light camera, fit to ``shared/realdata``.

Measured on the 29 real frames (see ``test/test_synth_realism.py``):

* depth is quantised in *disparity*: the distinct values of 1/z are
  0.0030 m^-1 apart (so about 3 mm at 1 m, growing as z^2), then stored in
  whole millimetres;
* the table's residual to its plane has a robust spread (1.4826 MAD) of
  about 2.6 mm at 1 m: blocky, spatially correlated noise a few pixels
  across plus vertical bands some 60 px wide, under the quantisation;
* about 1.1 % of the pixels are NaN, nearly all in a band of 7 columns at
  the left border (the projector-camera overlap); elsewhere almost no
  dropouts, even on black cloth, except in the projector's shadow behind
  tall folds.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = [
    "SensorModel",
    "apply_depth_noise",
    "quantise_depth",
    "projector_shadow",
    "thin_runs_removed",
    "shade_rgb",
    "frame_statistics",
]


class SensorModel:
    """Parameters of the depth and colour noise (defaults fit to the real frames).

    Attributes
    ----------
    inv_depth_step : float
        Disparity quantisation as a step of 1/z, m^-1.
    noise_iid, noise_blob, noise_band : float
        Standard deviations at 1 m (metres) of the per-pixel, correlated
        (a few pixels) and column-band noise; all scale with z^2.
    blob_px, band_px : float
        Sizes of the correlated noise and of the bands, pixels.
    nan_columns : int
        Invalid columns at the left border.
    baseline : float
        Projector-camera baseline, metres (projector toward +x).
    dark_dropout : float
        Fraction of dark-cloth pixels (albedo luminance < 0.1) lost.
    edge_dropout : float
        Probability that a pixel at a depth jump of more than 15 mm is lost.
    shadow_min_px : int
        Runs of the projector's shadow along a row narrower than this many
        pixels keep their depth (the sensor matches its pattern over a window
        some pixels wide and fills a thin shadow); 0: every shadow pixel is lost.
    """

    def __init__(
        self,
        inv_depth_step=0.0030,
        noise_iid=0.0006,
        noise_blob=0.0018,
        noise_band=0.0008,
        blob_px=2.5,
        band_px=64.0,
        nan_columns=7,
        baseline=0.075,
        dark_dropout=0.002,
        edge_dropout=0.3,
        rgb_noise=2.0,
        shadow_min_px=0,
    ):
        self.inv_depth_step = inv_depth_step
        self.noise_iid = noise_iid
        self.noise_blob = noise_blob
        self.noise_band = noise_band
        self.blob_px = blob_px
        self.band_px = band_px
        self.nan_columns = nan_columns
        self.baseline = baseline
        self.dark_dropout = dark_dropout
        self.edge_dropout = edge_dropout
        self.rgb_noise = rgb_noise
        self.shadow_min_px = shadow_min_px

    def as_dict(self) -> dict:
        return dict(vars(self))


def apply_depth_noise(depth, rng, model: SensorModel):
    """Add range-dependent correlated noise to a clean depth image (metres, (H, W) float32)."""
    h, w = depth.shape
    z2 = depth.astype(np.float32) ** 2
    n = model.noise_iid * rng.standard_normal((h, w)).astype(np.float32)
    blob = rng.standard_normal((h, w)).astype(np.float32)
    blob = cv2.GaussianBlur(blob, (0, 0), model.blob_px)
    blob /= blob.std() + 1e-9
    n += model.noise_blob * blob
    nb = int(np.ceil(w / model.band_px)) + 2
    offsets = rng.normal(0.0, model.noise_band, nb).astype(np.float32)
    x = (np.arange(w, dtype=np.float32) + rng.uniform(0, model.band_px)) / model.band_px
    band = np.interp(x, np.arange(nb), offsets).astype(np.float32)
    n += band[None, :]
    return depth + n * z2


def quantise_depth(depth, model: SensorModel):
    """Disparity quantisation (steps of 1/z), then whole millimetres, like the sensor driver."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / depth.astype(np.float64)
        inv = np.round(inv / model.inv_depth_step) * model.inv_depth_step
        z = 1.0 / inv
    return (np.round(z * 1000.0) / 1000.0).astype(np.float32)


def projector_shadow(depth, fx, baseline, min_run_px=0) -> np.ndarray:
    """(H, W) bool: pixels the projector cannot light (hidden behind a nearer surface).

    With the projector ``baseline`` metres toward +x, a surface point at column
    u and depth z is lit from projector column ``u - fx b / z``; a pixel is in
    shadow when some pixel to its right maps to a smaller projector column.
    Runs of shadow along a row narrower than ``min_run_px`` are left out
    (:func:`thin_runs_removed`; ``SensorModel.shadow_min_px``).
    """
    h, w = depth.shape
    up = np.arange(w, dtype=np.float32)[None, :] - np.float32(fx * baseline) / depth
    up = np.where(np.isfinite(up), up, np.inf)
    run_min = np.minimum.accumulate(up[:, ::-1], axis=1)[:, ::-1]
    nxt = np.concatenate([run_min[:, 1:], np.full((h, 1), np.inf, np.float32)], axis=1)
    return thin_runs_removed(up > nxt + 0.5, min_run_px)


def thin_runs_removed(mask: np.ndarray, min_px: int) -> np.ndarray:
    """(H, W) bool ``mask`` less its runs along a row narrower than ``min_px`` pixels.

    A morphological opening with a (1, ``min_px``) line; ``min_px`` <= 1 returns
    ``mask`` unchanged.
    """
    if min_px <= 1 or not mask.any():
        return mask
    kernel = np.ones((1, int(min_px)), np.uint8)
    return cv2.morphologyEx(mask.view(np.uint8), cv2.MORPH_OPEN, kernel).astype(bool)


def depth_dropout(depth, dark, rng, model: SensorModel) -> np.ndarray:
    """(H, W) bool: the pixels the sensor loses besides the projector's shadow.

    A share ``model.edge_dropout`` of the pixels beside a depth jump of more than
    15 mm, blobs covering ``model.dark_dropout`` of the ``dark`` pixels, and the
    first ``model.nan_columns`` columns. Both engines call it on their clean
    depth (metres, finite), so they draw from ``rng`` in the same order.
    """
    jump = np.zeros(depth.shape, bool)
    dz = np.abs(np.diff(depth, axis=1)) > 0.015
    jump[:, 1:] |= dz
    jump[:, :-1] |= dz
    dzv = np.abs(np.diff(depth, axis=0)) > 0.015
    jump[1:] |= dzv
    jump[:-1] |= dzv
    invalid = jump & (rng.random(depth.shape) < model.edge_dropout)
    if dark.any():
        blobs = cv2.GaussianBlur(rng.random(depth.shape).astype(np.float32), (0, 0), 2.0)
        thr = (
            np.quantile(blobs[dark], 1.0 - model.dark_dropout)
            if model.dark_dropout > 0
            else np.inf
        )
        invalid |= dark & (blobs > thr)
    invalid[:, : model.nan_columns] = True
    return invalid


def shade_rgb(albedo, shading, rng, model: SensorModel):
    """Colour image: albedo (H, W, 3) in [0, 1] x shading (H, W) -> noisy, slightly blurred uint8."""
    img = albedo * shading[..., None]
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.7)
    img = img * 255.0 + rng.normal(0.0, model.rgb_noise, img.shape).astype(np.float32)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def frame_statistics(cloud, seed: int = 0) -> dict:
    """Sensor statistics of a frame, measured the same way on real and synthetic clouds.

    Parameters
    ----------
    cloud : OrganizedCloud
    seed : int
        Seed of the RANSAC plane fit.

    Returns
    -------
    dict
        ``inv_depth_step`` (m^-1): median gap between consecutive distinct
        values of 1/z within 5 cm of the median depth; ``nan_fraction``:
        share of pixels without depth; ``table_noise_1m`` (metres): robust
        spread (1.4826 MAD) of the residuals to the dominant plane (RANSAC,
        4 mm threshold, then least squares on the points within 6 mm),
        divided by the squared median depth so frames at different ranges
        compare; ``median_depth`` (metres).
    """
    d = cloud.depth
    valid = np.isfinite(d)
    z = d[valid].astype(np.float64)
    if z.size < 100:
        raise ValueError("cloud has fewer than 100 valid points")
    med = float(np.median(z))
    inv = np.unique(1.0 / z[np.abs(z - med) < 0.05])
    gaps = np.diff(inv)
    gaps = gaps[gaps > 1e-6]
    step = float(np.median(gaps)) if gaps.size else float("nan")
    p = cloud.xyz[valid].astype(np.float64)
    rng = np.random.default_rng(seed)
    sub = p[rng.choice(len(p), min(len(p), 20000), replace=False)]
    best = (-1, None, None)
    for _ in range(150):
        a, b, c = sub[rng.choice(len(sub), 3, replace=False)]
        n = np.cross(b - a, c - a)
        nn = np.linalg.norm(n)
        if nn < 1e-12:
            continue
        n /= nn
        k = int((np.abs(sub @ n - n @ a) < 0.004).sum())
        if k > best[0]:
            best = (k, n, n @ a)
    _, n, off = best
    r = p @ n - off
    inl = np.abs(r) < 0.006
    q = p[inl]
    centroid = q.mean(0)
    n = np.linalg.svd(q - centroid, full_matrices=False)[2][-1]
    r = (p - centroid) @ n
    ri = r[np.abs(r) < 0.006]
    mad = 1.4826 * float(np.median(np.abs(ri - np.median(ri))))
    return {
        "inv_depth_step": step,
        "nan_fraction": float(1.0 - valid.mean()),
        "table_noise_1m": mad / med**2,
        "median_depth": med,
    }
