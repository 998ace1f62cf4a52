"""The whole method, stage after stage: :class:`GraspDetector` (contract).

The three parts the ROS nodes run separately are public here too, so a frame
gives the same answer on and off the graph:

* :meth:`GraspDetector.detect_keypart` (keypart_node): segmentation, normals,
  orientation entropy, candidates, active contours, VFH + k-NN;
* :meth:`GraspDetector.analyse_wrinkles` (wrinkle_node): Frangi vesselness,
  its maxima, roughness;
* :func:`.grasp.select_grasps` (grasp_node): Algorithm 2 or 3 of the paper from
  the label-coded key-part mask and the wrinkle candidates only.

Additions to the paper, each a config field, so the paper's variant is
``hole_candidates=0, descriptor="vfh", candidate_priority="votes",
neck_ring_px=0, waist_band_extend=False, grasp_method="paper", fallback_min_votes=0,
opening_contour_scale=0``: the garment mask's openings as candidates before
the entropy maxima (:mod:`.openings`), region shape and context features next
to the VFH (:func:`.descriptor.region_shape_features`,
:class:`.descriptor.ContextFeatures`), the most-voted key part when no
candidate's majority is one (:mod:`.vote`), a larger contour on a large
opening (``opening_contour_scale``), the recognised neck region made to
enclose its opening and the waist region extended to the whole band, and
grasp points from that geometry (:mod:`.grasp_improved`).

The result types are in :mod:`.results`, the usable-cloud rule in
:mod:`.cloud_check`, the model checks in :mod:`.model`; their names are
re-exported here.
"""

from __future__ import annotations

import os
import time
from typing import List, Optional

import numpy as np

from ..types import OrganizedCloud
from . import labels as L
from ._threads import one_blas_thread, thread_pool
from .config import GraspDetectorConfig
from .grasp.select import select_grasps
from .keypart.geometry import region_contour
from .keypart.paper import detector as keypart_stage
from .keypart.paper.detector import StageTimer
from .keypart.paper.model import bundled_model_path, check_model, load_model
from .keypart.paper.openings import neck_ring_region, waist_band_region
from .keypart.paper.vote import choose_candidate
from .results import (
    Detection,
    GraspResult,
    KeypartResult,
    Prepared,
    WrinkleResult,
    empty_grasp,
    empty_keypart,
    empty_wrinkles,
)
from .scene.cloud_check import (
    MAX_RANGE_M,
    MIN_SIDE,
    check_garment_mask,
    sanitize_cloud,
    unusable_reason,
)
from .scene.prepare import STAGE_POOL, prepare_frame, submit
from .warmup import warmup_cloud
from .wrinkles.candidates import roughness, wrinkle_candidates
from .wrinkles.vesselness import frangi

__all__ = [
    "GraspDetector",
    "Detection",
    "KeypartResult",
    "WrinkleResult",
    "GraspResult",
    "Prepared",
    "select_grasps",
    "bundled_model_path",
    "sanitize_cloud",
    "MAX_RANGE_M",
    "MIN_SIDE",
]


class GraspDetector:
    """The paper's pipeline on one organized cloud.

    Parameters
    ----------
    config : GraspDetectorConfig, optional
        Defaults of ``config/clothgrasp.yaml``.
    model : KeypartClassifier or str or path, optional
        The key-part model; default ``config.model_path`` or, when that is
        empty, the model bundled with the package.
    parallel : bool or None, optional
        Run the wrinkle stages (vesselness, maxima, roughness) on a second
        thread while the key-part stages run (numba, OpenCV and numpy release
        the GIL; both read only the shared :class:`Prepared` data, so the
        answers are the same).  None: when the machine has 2 or more CPUs.
        Per-stage timings then overlap (their sum exceeds ``total``).
    """

    def __init__(
        self,
        config: Optional[GraspDetectorConfig] = None,
        model=None,
        parallel: Optional[bool] = None,
    ):
        self.config = config if config is not None else GraspDetectorConfig()
        self._model = model
        if model is not None and not hasattr(model, "predict_with_scores"):
            self._model = load_model(model)
        if self._model is not None:
            check_model(self._model, self.config)
        self.parallel = (os.cpu_count() or 1) >= 2 if parallel is None else bool(parallel)

    def warmup(self, shape=(240, 320)) -> float:
        """Run :meth:`detect` once on :func:`.warmup.warmup_cloud` so that the first
        real frame does not pay the one-time costs (numba's cache loads, the
        model load, the thread pools).

        Parameters
        ----------
        shape : (int, int)
            (H, W) of the warm-up scene, pixels.

        Returns
        -------
        float
            Milliseconds it took.
        """
        t0 = time.perf_counter()
        cloud = warmup_cloud(shape)
        self.model  # noqa: B018 - load it now
        self.detect(cloud)
        return (time.perf_counter() - t0) * 1e3

    @property
    def model(self):
        """The key-part classifier, loaded on first use (training needs none)."""
        if self._model is None:
            self._model = load_model(self.config.model_path or bundled_model_path())
            check_model(self._model, self.config)
        return self._model

    # -- shared preparation -------------------------------------------------
    @one_blas_thread
    def prepare(
        self, cloud: OrganizedCloud, garment_mask: Optional[np.ndarray] = None
    ) -> Prepared:
        """Stages 1-2: the garment's pixels, the normals and the NaN-free depth of one cloud.

        ``garment_mask`` (H, W) bool, when given, replaces the segmentation.
        Raises TypeError for a cloud that is not an OrganizedCloud and
        ValueError for a mask of another shape (see :meth:`detect`).

        With ``parallel`` the depth fill runs on the stage pool from the
        start, the garment's outline as soon as the table plane is known and
        the normals (on the raised mask's bounding box) as soon as that mask
        is, while this thread fits the plane and segments what stands above
        the table (the answers are the same: every stage is a pure function
        of the cloud).
        """
        if not isinstance(cloud, OrganizedCloud):
            raise TypeError(f"cloud must be an OrganizedCloud, got {type(cloud).__name__}")
        if garment_mask is not None:
            garment_mask = check_garment_mask(garment_mask, cloud.shape)
        return self._prepare(sanitize_cloud(cloud), garment_mask)

    def _prepare(self, cloud: OrganizedCloud, garment_mask) -> Prepared:
        """:meth:`prepare` of a sanitized cloud and a checked mask (:func:`.prepare.prepare_frame`)."""
        pool = self._stage_pool()
        return prepare_frame(self.config, cloud, garment_mask, pool)

    # -- key part (keypart_node) ---------------------------------------------
    def keypart_candidates(self, prep: Prepared):
        """Entropy image and its maxima on the garment (:func:`.keypart_stage.keypart_candidates`)."""
        return keypart_stage.keypart_candidates(self.config, prep)

    def describe_candidates(self, prep: Prepared, candidates_rc):
        """Contours, regions and descriptors (:func:`.keypart_stage.describe_candidates`)."""
        return keypart_stage.describe_candidates(self.config, prep, candidates_rc)

    @one_blas_thread
    def detect_keypart(self, prep: Prepared) -> KeypartResult:
        """Stages 3-7: the key part's label, region and contour, or no detection."""
        shape = prep.cloud.shape
        if not prep.garment.any():
            return empty_keypart(shape)
        self._start_openings(prep)
        ent, cands = self.keypart_candidates(prep)
        t = StageTimer(prep.timings_ms)
        labels_out: List[str] = []
        # The classified candidates of every batch, in order: their (contour, region) and k-NN
        # votes.
        regions, labs, dsums, votes = [], [], [], []
        # With candidate_priority "openings" a recognised opening of the garment mask beats every
        # entropy
        # maximum, so the openings are examined first and the maxima only when none is recognised.
        openings_first = self.config.candidate_priority == "openings"
        n_open = prep.n_opening_candidates if openings_first else 0
        batches = (
            [(0, n_open), (n_open, len(cands))] if 0 < n_open < len(cands) else [(0, len(cands))]
        )
        for start, stop in batches:
            if any(lab != L.NONE for lab in labs):
                break  # an opening was recognised (first batch)
            described = self.describe_candidates(prep, cands[start:stop])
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
                min_votes=self.config.fallback_min_votes,
            )
        if won is None:
            res = empty_keypart(shape)
            res.candidates_rc, res.candidate_labels, res.entropy = cands, labels_out, ent
            return res
        row, label, score = won
        contour, region = regions[row]
        if label in (L.NECK_SHIRT, L.NECK_TSHIRT) and self.config.neck_ring_px > 0:
            with t("neck_ring"):
                ring = neck_ring_region(
                    prep.garment,
                    region,
                    contour,
                    ring_px=self.config.neck_ring_px,
                    gap_px=self.config.opening_gap_px,
                    openings=keypart_stage.frame_openings(self.config, prep),
                )
            if ring is not None:
                region = ring
                contour = region_contour(ring, contour)
        if label == L.WAIST and self.config.waist_band_extend:
            with t("waist_band"):
                band = waist_band_region(
                    prep.garment,
                    region,
                    gap_px=self.config.opening_gap_px,
                    openings=keypart_stage.frame_openings(self.config, prep),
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

    # -- wrinkles (wrinkle_node) --------------------------------------------
    @one_blas_thread
    def analyse_wrinkles(self, prep: Prepared) -> WrinkleResult:
        """Stages 8-10: vesselness of the depth image, its maxima on the garment, roughness."""
        c = self.config
        t = StageTimer(prep.timings_ms)
        with t("vesselness"):
            gamma = c.frangi_gamma if c.frangi_gamma > 0 else None
            ves = frangi(
                prep.depth_filled.astype(np.float32) * np.float32(c.depth_scale),
                c.frangi_sigmas,
                alpha=c.frangi_alpha,
                beta=c.frangi_beta,
                gamma=gamma,
                black_ridges=True,
                where=prep.garment,  # the garment's values only (0 elsewhere): the same bits there
            )
        with t("wrinkles"):
            rc, scores = wrinkle_candidates(
                ves,
                prep.garment,
                min_distance=c.wrinkle_min_distance_px,
                max_candidates=c.max_wrinkles,
                threshold_rel=c.wrinkle_threshold_rel,
            )
            rc = np.asarray(rc, int).reshape(-1, 2)
            xyz = prep.cloud.xyz[rc[:, 0], rc[:, 1]].astype(np.float32)
            nrm = prep.normals[rc[:, 0], rc[:, 1]].astype(np.float32)
            ok = np.isfinite(xyz).all(1) & np.isfinite(nrm).all(1)
            rc, scores, xyz, nrm = rc[ok], np.asarray(scores, np.float32)[ok], xyz[ok], nrm[ok]
        with t("roughness"):
            rough = {
                k: float(v)
                for k, v in roughness(ves, prep.garment, bins=c.roughness_bins).items()
                if k in ("entropy", "mean")
            }
        return WrinkleResult(
            vesselness=ves, rc=rc, scores=scores, xyz=xyz, normals=nrm, roughness=rough
        )

    # -- everything -----------------------------------------------------------
    @one_blas_thread
    def detect(
        self, cloud: OrganizedCloud, garment_mask: Optional[np.ndarray] = None
    ) -> Detection:
        """Run stages 1-11 on one cloud.

        Parameters
        ----------
        cloud : OrganizedCloud
            An organized cloud (H > 1); an unorganized one gives no detection.
        garment_mask : (H, W) bool, optional
            The garment's foreground when known (a dataset's ``NAME_mask.png``);
            otherwise it is segmented as what stands above the table.

        Returns
        -------
        Detection
            ``label`` None with a ``reason`` for every degenerate input
            (:func:`.cloud_check.unusable_reason`: unorganized, smaller than
            ``MIN_SIDE``, no valid point; no valid point within ``MAX_RANGE_M``,
            nothing above the table, no key part); points beyond ``MAX_RANGE_M``
            are treated as missing (:func:`sanitize_cloud`).

        Raises
        ------
        TypeError
            ``cloud`` is not an OrganizedCloud.
        ValueError
            ``garment_mask`` does not have the cloud's (H, W) shape.
        """
        t0 = time.perf_counter()
        if not isinstance(cloud, OrganizedCloud):
            raise TypeError(f"cloud must be an OrganizedCloud, got {type(cloud).__name__}")
        if garment_mask is not None:
            garment_mask = check_garment_mask(garment_mask, cloud.shape)
        reason = unusable_reason(cloud)
        if reason is None:
            cloud = sanitize_cloud(cloud)
            if not cloud.valid.any():
                reason = f"no valid point within {MAX_RANGE_M:g} m of the camera (a cloud in millimetres?)"
        if reason is not None:
            return self._nothing(cloud, reason, t0)
        prep = self._prepare(cloud, garment_mask)  # sanitized and checked above
        if not prep.garment.any():
            return self._nothing(cloud, "no garment above the table", t0, prep)
        if self.parallel:
            # The wrinkle stages on the stage pool while the key-part stages run here: numba,
            # OpenCV and numpy release the GIL, and both read only ``prep``.
            self.model  # noqa: B018 - loaded here, not in a worker
            future = self._stage_pool().submit(self.analyse_wrinkles, prep)
            try:
                keypart = self.detect_keypart(prep)
            finally:
                wrinkles = future.result()
        else:
            keypart = self.detect_keypart(prep)
            wrinkles = self.analyse_wrinkles(prep)
        t = StageTimer(prep.timings_ms)
        with t("grasp"):
            grasp = select_grasps(
                keypart.label_mask,
                wrinkles.rc,
                wrinkles.scores,
                wrinkles.xyz,
                wrinkles.normals,
                ring_px=self.config.ring_px,
                method=self.config.grasp_method,
                allowed=prep.garment_outline,
                margin_px=self.config.grasp_margin_px,
            )
        prep.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
        return Detection(
            label=keypart.label,
            keypart=keypart,
            wrinkles=wrinkles,
            grasp=grasp,
            garment=prep.garment_outline,
            timings_ms=prep.timings_ms,
            reason=None if keypart.label else "no key part recognised",
        )

    def _start_openings(self, prep: Prepared) -> None:
        """The garment's openings (``prep.openings``), made beside the entropy on the stage pool
        when ``parallel`` (both need only the garment), else here, timed as "openings"."""
        if prep.openings is not None or prep.openings_pending is not None:
            return
        if not self._needs_openings():
            return
        pool = self._stage_pool()
        openings = submit(
            pool,
            prep.timings_ms,
            "openings",
            keypart_stage.frame_opening_map,
            self.config,
            prep.garment,
        )
        if pool is None:
            prep.openings = openings.result()
        else:
            prep.openings_pending = openings

    def _stage_pool(self):
        """The two-worker stage pool (:data:`.prepare.STAGE_POOL`) with ``parallel``, else None."""
        return thread_pool(STAGE_POOL, workers=2) if self.parallel else None

    def _needs_openings(self) -> bool:
        """Whether the key-part stages use the garment's openings with this config."""
        c = self.config
        return bool(
            c.hole_candidates > 0
            or c.opening_contour_scale > 0
            or c.descriptor != "vfh"
            or c.neck_ring_px > 0
            or c.waist_band_extend
        )

    @staticmethod
    def _nothing(cloud, reason, t0, prep=None) -> Detection:
        shape = cloud.shape
        timings = prep.timings_ms if prep is not None else {}
        timings["total"] = (time.perf_counter() - t0) * 1e3
        return Detection(
            label=None,
            keypart=empty_keypart(shape),
            wrinkles=empty_wrinkles(shape),
            grasp=empty_grasp(),
            garment=prep.garment_outline if prep is not None else np.zeros(shape, bool),
            timings_ms=timings,
            reason=reason,
        )
