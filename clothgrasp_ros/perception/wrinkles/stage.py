"""Stages 8-10 on one frame: vesselness of the depth image, its maxima on the garment, roughness.

Martínez & Ruiz-del-Solar (arXiv 1706.06694), Sec. 3.2 (:mod:`.vesselness`,
:mod:`.candidates`); what wrinkle_node runs and publishes.
"""

from __future__ import annotations

import numpy as np

from .._threads import StageTimer, one_blas_thread
from ..config import GraspDetectorConfig
from ..results import Frame, WrinkleResult
from .candidates import roughness, wrinkle_candidates
from .reduced import frangi_reduced

__all__ = ["analyse_wrinkles"]


@one_blas_thread
def analyse_wrinkles(config: GraspDetectorConfig, frame: Frame) -> WrinkleResult:
    """The wrinkle candidates and the roughness of ``frame``'s garment.

    Parameters
    ----------
    config : GraspDetectorConfig
        Its vesselness, wrinkles and roughness parameters.
    frame : Frame
        The scene stages' output (:func:`..scene.prepare.prepare_frame`).

    Returns
    -------
    WrinkleResult
        The vesselness (0 off the garment), the candidates with a finite
        point and normal, their scores, and the roughness ``entropy`` and ``mean``.
    """
    c = config
    t = StageTimer(frame.timings_ms)
    with t("vesselness"):
        gamma = c.frangi_gamma if c.frangi_gamma > 0 else None
        ves = frangi_reduced(
            frame.depth_filled.astype(np.float32) * np.float32(c.depth_scale),
            c.frangi_sigmas,
            c.frangi_downsample,
            alpha=c.frangi_alpha,
            beta=c.frangi_beta,
            gamma=gamma,
            black_ridges=True,
            where=frame.garment,  # the garment's values only (0 elsewhere): the same bits there
        )
    with t("wrinkles"):
        rc, scores = wrinkle_candidates(
            ves,
            frame.garment,
            min_distance=c.wrinkle_min_distance_px,
            max_candidates=c.max_wrinkles,
            threshold_rel=c.wrinkle_threshold_rel,
        )
        rc = np.asarray(rc, int).reshape(-1, 2)
        xyz = frame.cloud.xyz[rc[:, 0], rc[:, 1]].astype(np.float32)
        nrm = frame.normals[rc[:, 0], rc[:, 1]].astype(np.float32)
        ok = np.isfinite(xyz).all(1) & np.isfinite(nrm).all(1)
        rc, scores, xyz, nrm = rc[ok], np.asarray(scores, np.float32)[ok], xyz[ok], nrm[ok]
    with t("roughness"):
        rough = {
            k: float(v)
            for k, v in roughness(ves, frame.garment, bins=c.roughness_bins).items()
            if k in ("entropy", "mean")
        }
    return WrinkleResult(
        vesselness=ves, rc=rc, scores=scores, xyz=xyz, normals=nrm, roughness=rough
    )
