"""The whole method, stage after stage: :class:`GraspDetector` (contract).

It composes the stage packages in the order of the data flow:

1. :mod:`.scene` (stages 1-2): the usable-cloud rule, the table plane and the
   garment's raised mask and outline, the normals, the filled depth ->
   an immutable :class:`~.results.Frame`;
2. :mod:`.keypart` (stages 3-7): the key-part detector that
   ``keypart_detector`` names (:func:`.keypart.detector.load_detector`;
   ``paper``: :mod:`.keypart.paper`) -> :class:`~.results.KeypartResult`;
3. :mod:`.wrinkles` (stages 8-10): Frangi vesselness, its maxima, roughness
   -> :class:`~.results.WrinkleResult`;
4. :mod:`.grasp` (stage 11): Algorithm 2 or 3 of the paper, or the improved
   rule, from the label-coded key-part mask and the wrinkle candidates only
   -> :class:`~.results.GraspResult`.

The three parts the ROS nodes run separately are public here too
(:meth:`GraspDetector.detect_keypart` for keypart_node,
:meth:`GraspDetector.analyse_wrinkles` for wrinkle_node, :func:`.grasp.select_grasps`
for grasp_node), so a frame gives the same answer on and off the graph.

Additions to the paper, each a config field, so the paper's variant is
``hole_candidates=0, descriptor="vfh", candidate_priority="votes",
neck_ring_px=0, waist_band_extend=False, grasp_method="paper", fallback_min_votes=0,
opening_contour_scale=0`` (:mod:`.keypart.paper.detector`, :mod:`.grasp.improved`).
"""

from __future__ import annotations

import os
import time
import warnings
from typing import Optional

import numpy as np

from ..types import OrganizedCloud
from ._threads import STAGE_POOL, StageTimer, one_blas_thread, thread_pool
from .config import GraspDetectorConfig
from .grasp import select_grasps
from .keypart.detector import KeypartDetector, load_detector
from .results import (
    Detection,
    Frame,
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
    check_inputs,
    sanitize_cloud,
    unusable_reason,
)
from .scene.prepare import prepare_cloud, prepare_frame
from .warmup import warmup_cloud
from .wrinkles.stage import analyse_wrinkles

__all__ = [
    "GraspDetector",
    "Detection",
    "Frame",
    "KeypartResult",
    "WrinkleResult",
    "GraspResult",
    "Prepared",
    "select_grasps",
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
    model : str or path or object, optional
        The key-part detector's model (the paper's: a KeypartClassifier or
        its ``.npz`` file); default ``config.model_path`` or, when that is
        empty, the detector's bundled model.  Loaded on first use
        (:func:`.keypart.detector.load_detector`), or now when it is an object.
    parallel : bool or None, optional
        Run the scene stages as a task graph and the wrinkle stages (vesselness,
        maxima, roughness) on the stage pool while the key-part stages run
        (numba, OpenCV and numpy release the GIL; every stage reads only the
        immutable :class:`~.results.Frame`, so the answers are the same).
        None: when the machine has 2 or more CPUs.  Per-stage timings then
        overlap (their sum exceeds ``total``).
    """

    def __init__(
        self,
        config: Optional[GraspDetectorConfig] = None,
        model=None,
        parallel: Optional[bool] = None,
    ):
        self.config = config if config is not None else GraspDetectorConfig()
        self._model = model
        self._keypart: Optional[KeypartDetector] = None
        if model is not None and not isinstance(model, (str, os.PathLike)):
            self._keypart = load_detector(self.config, model)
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
        self.keypart_detector  # noqa: B018 - load it now
        self.detect(cloud)
        return (time.perf_counter() - t0) * 1e3

    @property
    def keypart_detector(self) -> KeypartDetector:
        """The key-part detector ``config.keypart_detector`` names, with its model, built on
        first use (:func:`.keypart.detector.load_detector`)."""
        if self._keypart is None:
            self._keypart = load_detector(self.config, self._model)
        return self._keypart

    @property
    def model(self):
        """The key-part detector's model (the paper's: its KeypartClassifier)."""
        return self.keypart_detector.model

    # -- shared preparation -------------------------------------------------
    @one_blas_thread
    def prepare(self, cloud: OrganizedCloud, garment_mask: Optional[np.ndarray] = None) -> Frame:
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
        return prepare_cloud(self.config, cloud, garment_mask, self._stage_pool())

    def _prepare(self, cloud: OrganizedCloud, garment_mask) -> Frame:
        """:meth:`prepare` of a sanitized cloud and a checked mask (:func:`.scene.prepare.prepare_frame`)."""
        return prepare_frame(self.config, cloud, garment_mask, self._stage_pool())

    # -- key part (keypart_node) ---------------------------------------------
    @one_blas_thread
    def detect_keypart(self, frame: Frame) -> KeypartResult:
        """Stages 3-7: the key part's label, region and contour, or no detection
        (the :attr:`keypart_detector`'s answer; no detection on a frame without garment)."""
        if not frame.garment.any():
            return empty_keypart(frame.shape)
        return self.keypart_detector.detect(frame, pool=self._stage_pool())

    # -- wrinkles (wrinkle_node) --------------------------------------------
    def analyse_wrinkles(self, frame: Frame) -> WrinkleResult:
        """Stages 8-10: vesselness of the depth image, its maxima on the garment, roughness
        (:func:`.wrinkles.stage.analyse_wrinkles`)."""
        return analyse_wrinkles(self.config, frame)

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
        garment_mask = check_inputs(cloud, garment_mask)
        reason = unusable_reason(cloud)
        if reason is None:
            cloud = sanitize_cloud(cloud)
            if not cloud.valid.any():
                reason = f"no valid point within {MAX_RANGE_M:g} m of the camera (a cloud in millimetres?)"
        if reason is not None:
            return self._nothing(cloud, reason, t0)
        frame = self._prepare(cloud, garment_mask)  # sanitized and checked above
        if not frame.garment.any():
            return self._nothing(cloud, "no garment above the table", t0, frame)
        if self.parallel:
            # The wrinkle stages on the stage pool while the key-part stages run here: numba,
            # OpenCV and numpy release the GIL, and both read only the immutable ``frame``.
            self.keypart_detector  # noqa: B018 - loaded here, not in a worker
            future = self._stage_pool().submit(self.analyse_wrinkles, frame)
            try:
                keypart = self.detect_keypart(frame)
            finally:
                wrinkles = future.result()
        else:
            keypart = self.detect_keypart(frame)
            wrinkles = self.analyse_wrinkles(frame)
        t = StageTimer(frame.timings_ms)
        with t("grasp"):
            grasp = select_grasps(
                keypart.label_mask,
                wrinkles.rc,
                wrinkles.scores,
                wrinkles.xyz,
                wrinkles.normals,
                ring_px=self.config.ring_px,
                method=self.config.grasp_method,
                allowed=frame.garment_outline,
                margin_px=self.config.grasp_margin_px,
                inside=self.config.grasp_inside,
            )
        frame.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
        return Detection(
            label=keypart.label,
            keypart=keypart,
            wrinkles=wrinkles,
            grasp=grasp,
            garment=frame.garment_outline,
            timings_ms=frame.timings_ms,
            reason=None if keypart.label else "no key part recognised",
        )

    def _stage_pool(self):
        """The two-worker stage pool (:data:`._threads.STAGE_POOL`) with ``parallel``, else None."""
        return thread_pool(STAGE_POOL, workers=2) if self.parallel else None

    @staticmethod
    def _nothing(cloud, reason, t0, frame=None) -> Detection:
        shape = cloud.shape
        timings = frame.timings_ms if frame is not None else {}
        timings["total"] = (time.perf_counter() - t0) * 1e3
        return Detection(
            label=None,
            keypart=empty_keypart(shape),
            wrinkles=empty_wrinkles(shape),
            grasp=empty_grasp(),
            garment=frame.garment_outline if frame is not None else np.zeros(shape, bool),
            timings_ms=timings,
            reason=reason,
        )


def __getattr__(name):
    """Names this module exported before the key-part detector seam, kept with a warning."""
    if name == "bundled_model_path":
        warnings.warn(
            "clothgrasp_ros.perception.pipeline.bundled_model_path is deprecated: it is the "
            "paper detector's, clothgrasp_ros.perception.keypart.paper.model.bundled_model_path",
            DeprecationWarning,
            stacklevel=2,
        )
        # the paper detector's module, loaded only for this deprecated name
        from .keypart.paper.model import bundled_model_path

        return bundled_model_path
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
