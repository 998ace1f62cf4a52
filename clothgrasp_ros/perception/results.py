"""What the stages of :class:`~clothgrasp_ros.perception.pipeline.GraspDetector` return.

:class:`Frame` (the scene stages' output) is what the key-part and the
wrinkle stages of one frame read; :class:`KeypartResult` (stages 3-7),
:class:`WrinkleResult` (stages 8-10) and :class:`GraspResult` (stage 11) are
what keypart_node, wrinkle_node and grasp_node publish; :class:`Detection`
holds all three.  The ``empty_*`` constructors give the "no detection" value
of each, of a frame's shape.
All pixel coordinates are (row, col) = ``rc``; points are metres in the
camera frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from ..types import OrganizedCloud
from . import labels as L

__all__ = [
    "Frame",
    "Prepared",
    "KeypartResult",
    "WrinkleResult",
    "GraspResult",
    "Detection",
    "empty_keypart",
    "empty_wrinkles",
    "empty_grasp",
]


@dataclass(frozen=True)
class Frame:
    """One frame after the scene stages: what every later stage reads, and nothing else.

    Immutable: a stage that computes something for another returns it; it
    never writes it here.  The arrays are read-only (``flags.writeable``
    False), so a stage cannot change what a stage beside it reads.  The one
    record that grows is ``timings_ms``: each stage adds its own wall time
    under its own name, and no stage reads it.

    Attributes
    ----------
    cloud : OrganizedCloud
        The frame, points beyond ``MAX_RANGE_M`` already NaN.
    garment : (H, W) bool
        The pixels the key-part and wrinkle stages work on: the raised part
        of the garment (height above the table), whose holes are the
        openings the paper's key-part candidates start from (the bundled
        model was trained on these regions); ``stage_mask: outline`` makes it
        the outline.
    normals : (H, W, 3) float32
        Unit normals toward the camera, NaN where undefined (computed on the
        garment's bounding box only).
    depth_filled : (H, W) float32
        Depth in metres, NaN-free.
    outline : (H, W) bool or None
        The whole garment (:func:`.scene.outline.segment_garment_rgbd`:
        height and colour), which ``garment`` lies within; grasp points are
        kept on it.  None: the same as ``garment``.
    plane : (4,) float64 or None
        The table plane ``[a, b, c, d]`` RANSAC fitted (unit normal toward
        the camera; :func:`.scene.segmentation.fit_table_plane`); None when
        the garment mask was given or no plane was found.
    timings_ms : dict of str to float
        Wall time of each stage run so far, milliseconds.
    """

    cloud: OrganizedCloud
    garment: np.ndarray
    normals: np.ndarray
    depth_filled: np.ndarray
    outline: Optional[np.ndarray] = None
    plane: Optional[np.ndarray] = None
    timings_ms: Dict[str, float] = field(default_factory=dict, compare=False)

    @property
    def garment_outline(self) -> np.ndarray:
        """The whole garment: ``outline``, or ``garment`` when there is none."""
        return self.garment if self.outline is None else self.outline

    @property
    def shape(self):
        """(H, W) of the frame."""
        return self.cloud.shape


#: The former name of :class:`Frame`.
Prepared = Frame


@dataclass
class KeypartResult:
    """The recognised key part of one frame (stages 3-7): what every key-part detector returns.

    Grasp selection, the nodes and the command line read ``label``, ``mask``
    and ``contour_rc``; the other fields are each detector's evidence, for
    figures and debugging (a detector without candidates leaves them empty).

    Attributes
    ----------
    label : str or None
        ``neck_shirt``, ``neck_tshirt``, ``waist``, or None (no detection).
    mask : (H, W) bool
        The key-part region (all False on no detection).
    contour_rc : (M, 2) float64
        Its contour, (row, col).
    candidates_rc : (N, 2) int
        The candidate places the detector examined (the paper's: the openings
        of the garment mask, then the entropy maxima); may be empty.
    candidate_labels : list of str
        The label each of the first candidates was given; the rest were not examined.
    score : float
        How far the answer is from certain, smaller is better (the paper's:
        the mean distance of the winning label's k-NN neighbours); inf with no
        detection.
    entropy : (H, W) float32 or None
        An image of the detector's evidence, for debugging and figures (the
        paper's: the orientation entropy).
    """

    label: Optional[str]
    mask: np.ndarray
    contour_rc: np.ndarray
    candidates_rc: np.ndarray
    candidate_labels: List[str]
    score: float
    entropy: Optional[np.ndarray] = None

    @property
    def label_mask(self) -> np.ndarray:
        """(H, W) uint8 label-coded mask of the ``clothgrasp/keypart/mask`` topic."""
        code = L.LABEL_CODES.get(self.label or L.NONE, 0)
        return self.mask.astype(np.uint8) * np.uint8(code)


@dataclass
class WrinkleResult:
    """The wrinkle candidates and roughness of one frame (stages 8-10).

    Attributes
    ----------
    vesselness : (H, W) float32
        Frangi vesselness of the depth image, 0 off the garment.
    rc : (N, 2) int
        Candidate pixels (row, col).
    scores : (N,) float32
        Vesselness at each candidate.
    xyz : (N, 3) float32
        Candidate points, metres.
    normals : (N, 3) float32
        Unit normals at the candidates, toward the camera.
    roughness : dict of str to float
        ``entropy`` (nats) and ``mean`` of the vesselness over the garment.
    """

    vesselness: np.ndarray
    rc: np.ndarray
    scores: np.ndarray
    xyz: np.ndarray
    normals: np.ndarray
    roughness: Dict[str, float]


@dataclass
class GraspResult:
    """The grasp points of one frame (stage 11).

    Attributes
    ----------
    rc : (k, 2) int
        Pixels (row, col), k in {0, 2}.
    xyz : (k, 3) float32
        Points, metres.
    normals : (k, 3) float32
        Unit normals toward the camera.
    indices : tuple of int
        Indices into the wrinkle candidates; empty when the points are not candidates.
    """

    rc: np.ndarray
    xyz: np.ndarray
    normals: np.ndarray
    indices: tuple = ()


@dataclass
class Detection:
    """Everything :meth:`GraspDetector.detect` found in one frame.

    ``reason`` says why there is no detection when ``label`` is None.
    """

    label: Optional[str]
    keypart: KeypartResult
    wrinkles: WrinkleResult
    grasp: GraspResult
    garment: np.ndarray
    timings_ms: Dict[str, float]
    reason: Optional[str] = None

    @property
    def contour_uv(self) -> np.ndarray:
        """(M, 2) float64 key-part contour as (u, v) = (col, row)."""
        return self.keypart.contour_rc[:, ::-1].copy()

    @property
    def grasp_uv(self) -> np.ndarray:
        """(k, 2) int grasp pixels as (u, v) = (col, row)."""
        return self.grasp.rc[:, ::-1].copy()

    @property
    def roughness(self) -> Dict[str, float]:
        return self.wrinkles.roughness

    def to_json_dict(self) -> dict:
        """The ``clothgrasp detect --json`` object (without the ``file`` key)."""
        points = []
        if self.label is not None:
            for uv, p, n in zip(self.grasp_uv, self.grasp.xyz, self.grasp.normals):
                points.append(
                    {
                        "uv": [int(uv[0]), int(uv[1])],
                        "xyz": [round(float(v), 5) for v in p],
                        "normal": [round(float(v), 5) for v in n],
                    }
                )
        out = {
            "label": self.label,
            "contour_uv": [[round(float(u), 1), round(float(v), 1)] for u, v in self.contour_uv],
            "grasp_points": points,
            "roughness": {k: round(float(v), 5) for k, v in self.roughness.items()},
            "timings_ms": {k: round(float(v), 2) for k, v in self.timings_ms.items()},
        }
        if self.label is None:
            out["reason"] = self.reason or "no key part recognised"
        return out


def empty_keypart(shape) -> KeypartResult:
    """No key part in an ``(H, W)`` frame: empty mask, contour and candidates, score inf."""
    return KeypartResult(
        label=None,
        mask=np.zeros(shape, bool),
        contour_rc=np.zeros((0, 2)),
        candidates_rc=np.zeros((0, 2), int),
        candidate_labels=[],
        score=float("inf"),
    )


def empty_wrinkles(shape) -> WrinkleResult:
    """No wrinkle in an ``(H, W)`` frame: zero vesselness, no candidate, roughness 0."""
    return WrinkleResult(
        vesselness=np.zeros(shape, np.float32),
        rc=np.zeros((0, 2), int),
        scores=np.zeros(0, np.float32),
        xyz=np.zeros((0, 3), np.float32),
        normals=np.zeros((0, 3), np.float32),
        roughness={"entropy": 0.0, "mean": 0.0},
    )


def empty_grasp() -> GraspResult:
    """No grasp point."""
    return GraspResult(
        rc=np.zeros((0, 2), int),
        xyz=np.zeros((0, 3), np.float32),
        normals=np.zeros((0, 3), np.float32),
    )
