"""The key-part stages before the vote: entropy candidates, active contours, region descriptors.

:class:`~.pipeline.GraspDetector` calls these (its ``keypart_candidates`` and
``describe_candidates`` methods are these functions with its config); they are
pure functions of the config and the frame's :class:`~.results.Prepared`, which
caches what a frame's calls share (``openings``, ``frame_features``: the shape maps and
the context features) so that a second ``describe_candidates`` call on the frame does not
rebuild them.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Dict

import numpy as np

from ...results import Prepared
from .contour import keypart_regions
from .descriptor import ContextFeatures, frame_shape_maps, region_descriptor, region_shape_features
from .entropy import entropy_candidates, orientation_entropy
from .openings import hole_candidates, opening_map

__all__ = [
    "StageTimer",
    "frame_openings",
    "frame_opening_map",
    "keypart_candidates",
    "describe_candidates",
]


class StageTimer:
    """``with timer("stage"):`` adds the block's wall time (ms) to ``timings[stage]``."""

    def __init__(self, timings: Dict[str, float]):
        self.timings = timings

    @contextmanager
    def __call__(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[name] = self.timings.get(name, 0.0) + (time.perf_counter() - t0) * 1e3


def frame_openings(config, prep: Prepared):
    """The garment's openings (:func:`.openings.opening_map`), computed once per frame (or
    awaited, when another thread makes them: ``prep.openings_pending``)."""
    if prep.openings is None:
        if prep.openings_pending is not None:
            prep.openings = prep.openings_pending.result()
        else:
            prep.openings = frame_opening_map(config, prep.garment)
    return prep.openings


def frame_opening_map(config, garment):
    """:func:`.openings.opening_map` of the garment mask with the stages' settings."""
    return opening_map(garment, crack_px=2, gap_px=config.opening_gap_px, min_area=30)


def keypart_candidates(config, prep: Prepared):
    """Entropy image and its maxima on the garment: ((H, W) float32, (N, 2) int rc)."""
    c = config
    t = StageTimer(prep.timings_ms)
    with t("entropy"):
        # The garment's normals only (``only``: as if the others were NaN, without the copy).
        ent = orientation_entropy(
            prep.normals,
            c.entropy_radius_px,
            bins=c.entropy_bins,
            mask=prep.garment,
            stride=c.entropy_stride,
            only=prep.garment,
        )
    with t("candidates"):
        cands = np.asarray(
            entropy_candidates(
                ent,
                prep.garment,
                min_distance=c.candidate_min_distance_px,
                max_candidates=c.max_candidates,
            ),
            int,
        ).reshape(-1, 2)
        prep.n_opening_candidates = 0
        if c.hole_candidates > 0:
            holes = hole_candidates(
                prep.garment,
                min_area=c.hole_min_area_px,
                max_holes=c.hole_candidates,
                gap_px=c.opening_gap_px,
                openings=frame_openings(config, prep),
            )
            prep.n_opening_candidates = len(holes)
            cands = np.vstack([holes.astype(int).reshape(-1, 2), cands])
    return ent, cands


def describe_candidates(config, prep: Prepared, candidates_rc):
    """Active contours around the candidates and the VFH of each region.

    Returns a list, one ``(contour_rc (M, 2), region (H, W) bool,
    descriptor (308,) or None)`` per candidate, in order.
    """
    c = config
    t = StageTimer(prep.timings_ms)
    candidates_rc = np.asarray(candidates_rc, int).reshape(-1, 2)
    if len(candidates_rc) == 0:
        return []
    with t("contour"):
        radii = np.full(len(candidates_rc), int(c.contour_radius_px), np.int64)
        if c.opening_contour_scale > 0:
            # A candidate on a large opening (a t-shirt's neck seen close up) gets a contour
            # large enough to reach the band around the opening.
            lab, areas, _ = frame_openings(config, prep)
            k = lab[candidates_rc[:, 0], candidates_rc[:, 1]]
            on = k > 0
            if on.any():
                r_eq = np.sqrt(areas[k[on] - 1] / np.pi) * c.opening_contour_scale
                radii[on] = np.maximum(radii[on], np.ceil(r_eq).astype(np.int64))
        regions = [None] * len(candidates_rc)
        for radius in np.unique(radii):
            idx = np.flatnonzero(radii == radius)
            for i, reg in zip(
                idx,
                keypart_regions(
                    prep.depth_filled,
                    prep.garment,
                    candidates_rc[idx],
                    crop_radius=int(radius),
                ),
            ):
                regions[i] = reg
    out = []
    with t("descriptor"):
        shape_maps = context = None
        # The per-frame maps once per frame: a frame whose openings are recognised as nothing
        # has its entropy maxima described in a second call.
        if prep.frame_features is None:
            prep.frame_features = {}
        cache = prep.frame_features
        fx = prep.cloud.camera().fx
        if c.descriptor != "vfh":
            key = ("shape_maps", c.opening_gap_px)
            if key not in cache:
                cache[key] = frame_shape_maps(
                    prep.garment, gap_px=c.opening_gap_px, openings=frame_openings(config, prep)
                )
            shape_maps = cache[key]
        if c.descriptor == "vfh+shape+context":
            key = ("context", fx)
            if key not in cache:
                cache[key] = ContextFeatures(
                    prep.garment, prep.depth_filled, frame_openings(config, prep)[0], fx=fx
                )
            context = cache[key]
        for contour, region in regions:
            contour = np.asarray(contour, float).reshape(-1, 2)
            # keypart_regions fills the rounded contour (and-ed with the mask): the region lies
            # in the contour's bounding box, so the descriptor of the box's crop is the
            # descriptor of the region (the same points in the same order).
            box = (slice(None), slice(None))
            if len(contour):
                cr = np.rint(contour).astype(np.int64)
                lo = np.maximum(cr.min(axis=0), 0)
                hi = cr.max(axis=0) + 1
                box = (slice(int(lo[0]), int(hi[0])), slice(int(lo[1]), int(hi[1])))
            desc = region_descriptor(
                prep.cloud.xyz[box],
                region[box],
                leaf_size=c.voxel_leaf_size,
                normal_radius=c.descriptor_normal_radius,
            )
            if desc is not None and shape_maps is not None:
                feats = region_shape_features(
                    prep.depth_filled, region, contour, *shape_maps, fx=fx
                )
                parts = [desc * c.descriptor_vfh_weight, feats]
                if context is not None:
                    parts.append(context(contour))
                desc = np.concatenate(parts)
            out.append((contour, region, desc))
    return out
