"""The naive composition of the method's stages with plain library calls.

Only for ``clothgrasp bench --naive``: the speed baseline, the way one would
first write the pipeline.  Each stage gets the same inputs and
parameters as the detector's and computes the same quantity, with the plain
library call instead of the fast path:

* ``normals``: Open3D k-NN (30) normals of every valid point, oriented to the
  camera, scattered back to the organized image;
* ``entropy``: the orientation entropy of those normals computed directly,
  window by window with ``np.bincount``, at every garment pixel (same radius
  and bins; the detector's stride is one of its speed-ups);
* ``contour``: ``skimage.segmentation.active_contour`` for each candidate on
  the whole frame's energy image (the same energy as the detector's: edge
  strength of the smoothed height; same initial circle, same snake
  parameters; the detector's crops are one of its speed-ups);
* ``vesselness``: ``skimage.filters.frangi`` on the same float32 depth image
  with the same sigmas, alpha, beta and gamma, masked to the garment.

The other stages (segmentation, candidates, descriptor, classifier,
wrinkles, grasp) are the same calls in both compositions; ``bench`` counts
them at the fast path's time.  Nothing here is used by the detector.
"""

from __future__ import annotations

import time
from typing import Dict

import numpy as np

from ..perception.keypart.paper.contour import _energy
from ..perception.keypart.paper.detector import PaperDetector

__all__ = ["naive_stage_times", "direct_entropy", "NAIVE_STAGES"]

#: The stages the naive composition replaces.
NAIVE_STAGES = ("normals", "entropy", "contour", "vesselness")


def direct_entropy(normals: np.ndarray, radius: int, bins: int, mask: np.ndarray) -> np.ndarray:
    """Orientation entropy computed window by window with ``np.bincount`` (on ``mask`` pixels).

    Parameters
    ----------
    normals : (H, W, 3) float, NaN where undefined
    radius : int, half side of the window (pixels)
    bins : int, bins per angle
    mask : (H, W) bool, pixels to compute

    Returns
    -------
    (H, W) float32, nats; NaN off ``mask`` and where the window holds no valid normal.
    """
    h, w = mask.shape
    nz = np.clip(normals[..., 2], -1, 1)
    with np.errstate(invalid="ignore"):
        inc = np.arccos(nz)
        azi = np.arctan2(normals[..., 1], normals[..., 0])
        bi = np.clip(np.floor(inc / np.pi * bins), 0, bins - 1)
        ba = np.clip(np.floor((azi + np.pi) / (2 * np.pi) * bins), 0, bins - 1)
    ok = np.isfinite(normals).all(axis=2)
    joint = np.where(ok, bi * bins + ba, -1).astype(np.int64)
    out = np.full((h, w), np.nan, np.float32)
    for r, c in zip(*np.nonzero(mask)):
        win = joint[
            max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1
        ].ravel()
        win = win[win >= 0]
        if win.size:
            p = np.bincount(win).astype(np.float64)
            p = p[p > 0] / win.size
            out[r, c] = -(p * np.log(p)).sum()
    return out


def naive_stage_times(cloud, detector, prep=None) -> Dict[str, float]:
    """Milliseconds of each naive stage on one cloud (same parameters as ``detector``).

    Parameters
    ----------
    cloud : OrganizedCloud
    detector : GraspDetector
        Its config gives every parameter; its fast ``prepare`` and the paper
        detector's ``candidates`` give the shared inputs (garment, filled
        depth, candidates).
    prep : Frame, optional
        ``detector.prepare(cloud)`` when already computed.

    Returns
    -------
    dict
        ``normals``, ``entropy``, ``contour`` (all candidates), ``vesselness``
        and their ``total``, in ms.
    """
    # the naive composition's own libraries (open3d is large): only bench --naive loads them
    import open3d as o3d
    from skimage.filters import frangi as sk_frangi
    from skimage.segmentation import active_contour

    c = detector.config
    if prep is None:
        prep = detector.prepare(cloud)
    times: Dict[str, float] = {}

    t0 = time.perf_counter()
    pts = cloud.xyz.reshape(-1, 3)
    ok = np.isfinite(pts).all(axis=1)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[ok].astype(np.float64)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(30))
    pcd.orient_normals_towards_camera_location(np.zeros(3))
    normals = np.full(pts.shape, np.nan, np.float32)
    normals[ok] = np.asarray(pcd.normals, np.float32)
    normals = normals.reshape(cloud.xyz.shape)
    times["normals"] = (time.perf_counter() - t0) * 1e3

    t0 = time.perf_counter()
    direct_entropy(
        np.where(prep.garment[..., None], normals, np.nan),
        c.entropy_radius_px,
        c.entropy_bins,
        prep.garment,
    )
    times["entropy"] = (time.perf_counter() - t0) * 1e3

    cands = PaperDetector(c).candidates(prep).rc
    t0 = time.perf_counter()
    if len(cands):
        depth = np.where(prep.garment, prep.depth_filled, np.nan).astype(np.float32)
        energy = _energy(depth, 2.0).astype(np.float64)
        t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
        rad = 0.9 * c.contour_radius_px
        for r0, c0 in cands:
            init = np.stack([r0 + rad * np.sin(t), c0 + rad * np.cos(t)], axis=1)
            active_contour(
                energy,
                init,
                alpha=0.01,
                beta=0.1,
                gamma=0.01,
                w_line=1.0,
                w_edge=0.0,
                max_px_move=1.0,
                max_num_iter=200,
                convergence=0.1,
            )
    times["contour"] = (time.perf_counter() - t0) * 1e3

    t0 = time.perf_counter()
    gamma = c.frangi_gamma if c.frangi_gamma > 0 else None
    ves = sk_frangi(
        prep.depth_filled.astype(np.float32) * np.float32(c.depth_scale),
        sigmas=c.frangi_sigmas,
        alpha=c.frangi_alpha,
        beta=c.frangi_beta,
        gamma=gamma,
        black_ridges=True,
    )
    np.where(prep.garment, ves, 0).astype(np.float32)
    times["vesselness"] = (time.perf_counter() - t0) * 1e3
    times["total"] = sum(times.values())
    return times
