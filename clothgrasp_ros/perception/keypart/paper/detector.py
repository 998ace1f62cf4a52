"""The paper's key-part detector (stages 3-7): ``keypart_detector: paper``.

Martínez & Ruiz-del-Solar (arXiv 1706.06694), Sec. 3.1: the orientation
entropy of the normals (:mod:`.entropy`), its maxima as candidates (and, an
addition, the garment's openings: :mod:`..openings`), an active contour around
each (:mod:`.contour`), the VFH of the region inside (:mod:`.vfh`, with shape
and context features: :mod:`.descriptor`), the k-NN vote of each region
(:mod:`.classifier`) and the choice among the candidates (:mod:`.vote`).
A recognised neck region is made to enclose its opening and a waist region
is extended to the whole band (:func:`..openings.neck_ring_region`,
:func:`..openings.waist_band_region`).

:class:`PaperDetector` owns these stages.  What one stage computes for
another is passed on as a value: the garment's openings (made beside the
entropy on the stage pool) and the per-frame descriptor maps (made once, for
both batches of candidates).  Its methods :meth:`~PaperDetector.candidates`
and :meth:`~PaperDetector.describe` are also what training and the tools use,
so the regions they learn from are the ones detection sees.
"""

from __future__ import annotations

from typing import List, NamedTuple, Optional

import numpy as np

from ... import labels as L
from ..._threads import StageTimer, one_blas_thread, submit
from ...config import GraspDetectorConfig
from ...results import Frame, KeypartResult, empty_keypart
from ..geometry import region_contour
from ..openings import hole_candidates, neck_ring_region, opening_map, waist_band_region
from .contour import keypart_regions
from .descriptor import ContextFeatures, frame_shape_maps, region_descriptor, region_shape_features
from .entropy import entropy_candidates, orientation_entropy
from .model import bundled_model_path, check_model, load_model
from .vote import choose_candidate

__all__ = ["PaperDetector", "Candidates", "FrameMaps"]


class Candidates(NamedTuple):
    """Where the key-part contours start (stage 4)."""

    #: (H, W) float32 orientation entropy, nats (NaN off the garment).
    entropy: np.ndarray
    #: (N, 2) int (row, col): the garment's openings first, then the entropy maxima.
    rc: np.ndarray
    #: How many of the first rows of ``rc`` are openings.
    n_openings: int


class FrameMaps(NamedTuple):
    """What the shape and context descriptors of every region of one frame share."""

    #: :func:`.descriptor.frame_shape_maps` of the garment, or None (descriptor ``vfh``).
    shape_maps: Optional[tuple]
    #: :class:`.descriptor.ContextFeatures` of the frame, or None (no context features).
    context: Optional[ContextFeatures]


def _value(openings):
    """The opening map of ``openings`` (a Future or :class:`._threads.Done` of it, or the map)."""
    return openings.result() if hasattr(openings, "result") else openings


class PaperDetector:
    """The paper's chain of stages 3-7 on a :class:`~clothgrasp_ros.perception.results.Frame`.

    Parameters
    ----------
    config : GraspDetectorConfig, optional
        Its stages' parameters (entropy to classifier); defaults of ``config/clothgrasp.yaml``.
    model : KeypartClassifier, optional
        The k-NN model; needed by :meth:`detect` only (training and the tools
        use :meth:`candidates` and :meth:`describe` without one).

    Raises
    ------
    ValueError
        ``model`` was trained with other descriptors than ``config``'s.
    """

    name = "paper"

    def __init__(self, config: Optional[GraspDetectorConfig] = None, model=None):
        self.config = config if config is not None else GraspDetectorConfig()
        if model is not None:
            check_model(model, self.config)
        self.model = model

    @classmethod
    def from_config(cls, config: GraspDetectorConfig, model=None) -> "PaperDetector":
        """The detector with its k-NN model: ``model`` (a KeypartClassifier or a file), else
        ``config.model_path``, else the bundled ``clothgrasp_ros/data/keypart_model.npz``.

        Raises
        ------
        ValueError
            Naming the file: not a model, or one of other descriptors than ``config``'s.
        OSError
            The file cannot be read.
        """
        if model is None or not hasattr(model, "predict_with_scores"):
            model = load_model(
                model if model is not None else config.model_path or bundled_model_path()
            )
        return cls(config, model)

    # -- the stages ---------------------------------------------------------------------------
    def needs_openings(self) -> bool:
        """Whether the stages use the garment's openings with this config."""
        c = self.config
        return bool(
            c.hole_candidates > 0
            or c.opening_contour_scale > 0
            or c.descriptor != "vfh"
            or c.neck_ring_px > 0
            or c.waist_band_extend
        )

    def opening_map(self, frame: Frame):
        """:func:`..openings.opening_map` of the garment with the stages' settings."""
        return opening_map(
            frame.garment, crack_px=2, gap_px=self.config.opening_gap_px, min_area=30
        )

    def candidates(self, frame: Frame, openings=None) -> Candidates:
        """The entropy image and the candidates on the garment (stages 3-4).

        ``openings``: the frame's :meth:`opening_map` (or a Future of it);
        None: made here when the config uses them.
        """
        c = self.config
        t = StageTimer(frame.timings_ms)
        with t("entropy"):
            # The garment's normals only (``only``: as if the others were NaN, without the copy).
            ent = orientation_entropy(
                frame.normals,
                c.entropy_radius_px,
                bins=c.entropy_bins,
                mask=frame.garment,
                stride=c.entropy_stride,
                only=frame.garment,
            )
        with t("candidates"):
            cands = np.asarray(
                entropy_candidates(
                    ent,
                    frame.garment,
                    min_distance=c.candidate_min_distance_px,
                    max_candidates=c.max_candidates,
                ),
                int,
            ).reshape(-1, 2)
            n_open = 0
            if c.hole_candidates > 0:
                holes = hole_candidates(
                    frame.garment,
                    min_area=c.hole_min_area_px,
                    max_holes=c.hole_candidates,
                    gap_px=c.opening_gap_px,
                    openings=_value(openings) if openings is not None else self.opening_map(frame),
                )
                n_open = len(holes)
                cands = np.vstack([holes.astype(int).reshape(-1, 2), cands])
        return Candidates(ent, cands, n_open)

    def frame_maps(self, frame: Frame, openings=None) -> FrameMaps:
        """The per-frame maps of the shape and context descriptors (none for ``vfh``)."""
        c = self.config
        if c.descriptor == "vfh":
            return FrameMaps(None, None)
        openings = _value(openings) if openings is not None else self.opening_map(frame)
        shape_maps = frame_shape_maps(frame.garment, gap_px=c.opening_gap_px, openings=openings)
        context = None
        if c.descriptor == "vfh+shape+context":
            fx = frame.cloud.camera().fx
            context = ContextFeatures(frame.garment, frame.depth_filled, openings[0], fx=fx)
        return FrameMaps(shape_maps, context)

    def describe(
        self, frame: Frame, candidates_rc, openings=None, maps: Optional[FrameMaps] = None
    ):
        """Active contours around the candidates and the descriptor of each region (stages 5-6).

        Parameters
        ----------
        frame : Frame
        candidates_rc : (N, 2) int
            Where the contours start, (row, col).
        openings : opening map, Future of it, or None
            The frame's :meth:`opening_map`; None: made here when needed.
        maps : FrameMaps, optional
            The frame's :meth:`frame_maps`; None: made here when needed.

        Returns
        -------
        list
            One ``(contour_rc (M, 2) float64, region (H, W) bool, descriptor (D,) or None)``
            per candidate, in order.
        """
        c = self.config
        t = StageTimer(frame.timings_ms)
        candidates_rc = np.asarray(candidates_rc, int).reshape(-1, 2)
        if len(candidates_rc) == 0:
            return []
        if openings is None and self.needs_openings():
            openings = self.opening_map(frame)
        with t("contour"):
            radii = np.full(len(candidates_rc), int(c.contour_radius_px), np.int64)
            if c.opening_contour_scale > 0:
                # A candidate on a large opening (a t-shirt's neck seen close up) gets a contour
                # large enough to reach the band around the opening.
                lab, areas, _ = _value(openings)
                k = lab[candidates_rc[:, 0], candidates_rc[:, 1]]
                on = k > 0
                if on.any():
                    r_eq = np.sqrt(areas[k[on] - 1] / np.pi) * c.opening_contour_scale
                    radii[on] = np.maximum(radii[on], np.ceil(r_eq).astype(np.int64))
            regions = [None] * len(candidates_rc)
            for radius in np.unique(radii):
                idx = np.flatnonzero(radii == radius)
                found = keypart_regions(
                    frame.depth_filled, frame.garment, candidates_rc[idx], crop_radius=int(radius)
                )
                for i, reg in zip(idx, found):
                    regions[i] = reg
        out = []
        with t("descriptor"):
            if maps is None:
                maps = self.frame_maps(frame, openings)
            fx = frame.cloud.camera().fx
            for contour, region in regions:
                contour = np.asarray(contour, float).reshape(-1, 2)
                # keypart_regions fills the rounded contour (and-ed with the mask): the region
                # lies in the contour's bounding box, so the descriptor of the box's crop is the
                # descriptor of the region (the same points in the same order).
                box = (slice(None), slice(None))
                if len(contour):
                    cr = np.rint(contour).astype(np.int64)
                    lo = np.maximum(cr.min(axis=0), 0)
                    hi = cr.max(axis=0) + 1
                    box = (slice(int(lo[0]), int(hi[0])), slice(int(lo[1]), int(hi[1])))
                desc = region_descriptor(
                    frame.cloud.xyz[box],
                    region[box],
                    leaf_size=c.voxel_leaf_size,
                    normal_radius=c.descriptor_normal_radius,
                )
                if desc is not None and maps.shape_maps is not None:
                    feats = region_shape_features(
                        frame.depth_filled, region, contour, *maps.shape_maps, fx=fx
                    )
                    parts = [desc * c.descriptor_vfh_weight, feats]
                    if maps.context is not None:
                        parts.append(maps.context(contour))
                    desc = np.concatenate(parts)
                out.append((contour, region, desc))
        return out

    # -- the whole chain ----------------------------------------------------------------------
    @one_blas_thread
    def detect(self, frame: Frame, pool=None) -> KeypartResult:
        """Stages 3-7: the key part's label, region and contour, or no detection.

        ``pool``: the garment's openings are made there, beside the entropy.

        Raises
        ------
        ValueError
            The detector has no model.
        """
        if self.model is None:
            raise ValueError(
                "PaperDetector.detect needs a model (PaperDetector.from_config loads one)"
            )
        c = self.config
        shape = frame.shape
        openings = None
        if self.needs_openings():
            openings = submit(pool, frame.timings_ms, "openings", self.opening_map, frame)
        ent, cands, n_open = self.candidates(frame, openings)
        t = StageTimer(frame.timings_ms)
        labels_out: List[str] = []
        # The classified candidates of every batch, in order: their (contour, region) and
        # k-NN votes.
        regions, labs, dsums, votes = [], [], [], []
        # With candidate_priority "openings" a recognised opening of the garment mask beats
        # every entropy maximum, so the openings are examined first and the maxima only when
        # none is recognised.
        n_first = n_open if c.candidate_priority == "openings" else 0
        batches = (
            [(0, n_first), (n_first, len(cands))]
            if 0 < n_first < len(cands)
            else [(0, len(cands))]
        )
        maps = None  # made once, by the first batch that has candidates
        for start, stop in batches:
            if any(lab != L.NONE for lab in labs):
                break  # an opening was recognised (first batch)
            if maps is None and stop > start:
                with t("descriptor"):
                    maps = self.frame_maps(frame, openings)
            described = self.describe(frame, cands[start:stop], openings, maps)
            batch_labels = [L.NONE] * len(described)
            keep = [i for i, (_, _, d) in enumerate(described) if d is not None]
            if keep:
                with t("classifier"):
                    b_labs, b_dsum, b_votes = self.model.predict_with_scores(
                        np.stack([described[i][2] for i in keep])
                    )
                for j, i in enumerate(keep):
                    batch_labels[i] = b_labs[j]
                regions.extend(described[i][:2] for i in keep)
                labs.extend(b_labs)
                dsums.append(b_dsum)
                votes.append(b_votes)
            labels_out.extend(batch_labels)
        won = None
        if labs:
            won = choose_candidate(
                labs,
                np.concatenate(votes),
                np.concatenate(dsums),
                self.model.labels,
                min_votes=c.fallback_min_votes,
            )
        if won is None:
            none = empty_keypart(shape)
            return KeypartResult(
                label=None,
                mask=none.mask,
                contour_rc=none.contour_rc,
                candidates_rc=cands,
                candidate_labels=labels_out,
                score=none.score,
                entropy=ent,
            )
        row, label, score = won
        contour, region = regions[row]
        if label in (L.NECK_SHIRT, L.NECK_TSHIRT) and c.neck_ring_px > 0:
            with t("neck_ring"):
                ring = neck_ring_region(
                    frame.garment,
                    region,
                    contour,
                    ring_px=c.neck_ring_px,
                    gap_px=c.opening_gap_px,
                    openings=_value(openings),
                )
            if ring is not None:
                region = ring
                contour = region_contour(ring, contour)
        if label == L.WAIST and c.waist_band_extend:
            with t("waist_band"):
                band = waist_band_region(
                    frame.garment, region, gap_px=c.opening_gap_px, openings=_value(openings)
                )
            if band is not None:
                region = band
                contour = region_contour(band, contour)
        return KeypartResult(
            label=label,
            mask=region,
            contour_rc=contour,
            candidates_rc=cands,
            candidate_labels=labels_out,
            score=score,
            entropy=ent,
        )
