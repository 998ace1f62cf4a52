"""Stages 1-2 of one frame: the garment's pixels, the normals and the NaN-free depth.

:func:`prepare_frame` runs them as a small task graph when given a pool (the
two-worker pool of :class:`~.pipeline.GraspDetector` with ``parallel``): the
depth fill from the start; the table plane and the raised mask on the calling
thread; the outline (:mod:`.outline`) as soon as the plane is known;
the normals, on the raised mask's bounding box, as soon as that mask is.
Every stage is a pure function of the cloud, so the answer does not depend on
the schedule.  No task of the pool waits for another task of it (only the
calling thread waits), so two workers cannot deadlock.
"""

from __future__ import annotations

from typing import Dict

import numpy as np

from ...types import OrganizedCloud
from .._threads import StageTimer, submit
from ..results import Frame
from .cloud_check import check_inputs, sanitize_cloud
from .depth_fill import fill_nan
from .normals import estimate_normals
from .outline import components_within, segment_garment_rgbd, table_plane
from .segmentation import fit_table_plane, segment_garment

__all__ = ["prepare_cloud", "prepare_frame", "outline_of"]


def prepare_cloud(config, cloud: OrganizedCloud, garment_mask=None, pool=None) -> Frame:
    """:func:`prepare_frame` of any cloud: checked, then sanitized (:func:`.cloud_check.sanitize_cloud`).

    Raises
    ------
    TypeError
        ``cloud`` is not an OrganizedCloud.
    ValueError
        ``garment_mask`` does not have the cloud's (H, W) shape.
    """
    garment_mask = check_inputs(cloud, garment_mask)
    return prepare_frame(config, sanitize_cloud(cloud), garment_mask, pool)


def prepare_frame(config, cloud: OrganizedCloud, garment_mask=None, pool=None) -> Frame:
    """Stages 1-2 of a sanitized cloud (:func:`.cloud_check.sanitize_cloud`) and a checked mask.

    Parameters
    ----------
    config : GraspDetectorConfig
    cloud : OrganizedCloud
        Points beyond ``MAX_RANGE_M`` already NaN.
    garment_mask : (H, W) bool ndarray or None
        Replaces the segmentation when given.
    pool : concurrent.futures.Executor or None
        Where the depth fill, the outline and the normals run beside this
        thread (module docstring); None: all here, one after the other.

    Returns
    -------
    Frame
        Its arrays read-only.
    """
    c = config
    timings: Dict[str, float] = {}
    t = StageTimer(timings)
    cloud.valid  # noqa: B018 - cached here, before the threads read it
    depth_f = submit(pool, timings, "fill_depth", lambda: fill_nan(cloud.depth))

    def normals_within(mask):
        # The stages use the normals on the garment only (the entropy's windows count the
        # garment's normals, the wrinkles are on it): its bounding box is enough.
        return submit(
            pool,
            timings,
            "normals",
            estimate_normals,
            cloud.xyz,
            smoothing=c.normal_smoothing_px,
            step=c.normal_step_px,
            within=mask,
        )

    outline_f = normals_f = ransac = None
    if garment_mask is not None:
        with t("segmentation"):
            garment = np.asarray(garment_mask, bool) & cloud.valid
        normals_f = normals_within(garment)
    else:
        if c.stage_mask != "raised":
            normals_f = normals_within(None)  # the stage mask is known only at the end
        with t("segmentation"):
            try:
                ransac, _ = fit_table_plane(cloud, distance=c.table_distance, _inliers=False)
            except ValueError:
                pass  # too few points: segment_garment says "nothing"
            if c.segmentation_colour and cloud.rgb is not None and ransac is not None:
                outline_f = submit(pool, timings, "outline", outline_of, config, cloud, ransac)
            # The RANSAC plane as fitted (its inlier band takes a thin garment in and sits
            # a few mm above the table): the raised mask, its thresholds and the bundled
            # model were all made with it.
            garment = (
                segment_garment(
                    cloud,
                    min_height=c.min_height,
                    plane=ransac,
                    distance=c.table_distance,
                    min_area=c.min_garment_area_px,
                )
                if ransac is not None
                else np.zeros(cloud.shape, bool)
            )
        if normals_f is None:
            normals_f = normals_within(garment)  # the stage mask lies within the raised one
    outline = None
    if outline_f is not None:
        with t("outline_wait"):  # what of the outline did not overlap the stages above
            outline = outline_f.result()
        if c.stage_mask == "outline":
            garment = outline
        else:
            # "raised": what stands above the table (its openings are where the key-part
            # candidates start), less the patches that lie mostly off the whole garment
            # (the table's edge, a depth artefact).
            with t("components"):
                kept = components_within(garment, outline)
            if kept.any() or not garment.any():
                garment = kept
            else:
                # Not one raised patch lies mostly within the outline: the outline is not of
                # this garment (a fine check or stripe pattern, whose colour evidence
                # alternates from check to check, breaks into pieces its openings drop,
                # and the table's depth bands are taken instead).  What stands above the
                # table is the garment, and its outline too.
                outline = None
    with t("prepare_wait"):
        normals = normals_f.result()
        depth = depth_f.result()
    return Frame(
        cloud=cloud,
        garment=_read_only(garment),
        normals=_read_only(normals),
        depth_filled=_read_only(depth),
        outline=None if outline is None else _read_only(outline),
        plane=None if ransac is None else _read_only(np.array(ransac, np.float64)),
        timings_ms=timings,
    )


def _read_only(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only (a view when ``a`` is shared with someone else: the mask given)."""
    a = a.view()
    a.flags.writeable = False
    return a


def outline_of(config, cloud, ransac) -> np.ndarray:
    """The garment's outline (:func:`.outline.segment_garment_rgbd`) on the table
    plane of :func:`.outline.table_plane` (``ransac`` moved down when needed)."""
    c = config
    return segment_garment_rgbd(
        cloud,
        cloud.rgb,
        plane=table_plane(cloud, ransac=ransac),
        min_height=c.min_height,
        seed_height=c.seed_height,
        colour_weak=c.colour_weak,
        colour_strong=c.colour_strong,
        distance=c.table_distance,
        min_area=c.min_garment_area_px,
    )
