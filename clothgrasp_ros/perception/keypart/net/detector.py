"""The learned key-part detector, ``keypart_detector: net``: a small fully convolutional net.

The frame's channels (:mod:`.channels`) at the net's resolution go through
the net (:mod:`.model`, ``cv2.dnn``; no torch at run time), which gives each
pixel a probability for each class (table, garment, neck_shirt,
neck_tshirt, waist).  The key part is the most confident connected region
of one key-part class: the pixels whose most probable class it is, grouped
into connected regions, each scored by the mean probability of its class;
the best region whose score reaches ``net_min_confidence`` and whose area
reaches ``net_min_area_px`` (pixels of a 640 x 480 frame with the table 1 m
away: :func:`min_region_px`) is the answer, brought to the
frame's resolution and kept on the garment (a neck on the raised mask, so
that it encloses the opening, a waist on the outline, extended to the whole
band with ``waist_band_extend`` when that band covers at least
:data:`BAND_MIN_SHARE` of the net's region).  No such region: no
detection (how textiles and hidden key parts are rejected).

A net with a garment head also gives the whole garment's class (a
textile, a shirt, a t-shirt, pants): with ``net_garment_head`` the key
part is the one of the most probable garment (``label``) and a frame whose
most probable class is a textile gets no detection (``reject``):
:func:`garment_answer`.  Where no region passes, a garment the head is
sure of (``net_fallback_garment``) takes its key part's most confident
region from lower thresholds (:func:`head_fallback`).
"""

from __future__ import annotations

from typing import Optional

import cv2
import numpy as np

from ... import labels as L
from ..._threads import StageTimer
from ...config import GraspDetectorConfig
from ...results import Frame, KeypartResult, empty_keypart
from ..geometry import region_contour
from ..openings import waist_band_region
from .channels import CLASSES, GARMENTS, KEYPART_CLASSES, frame_channels, frame_part
from .model import NetModel, load_net

__all__ = [
    "NetDetector",
    "best_region",
    "config_fallback",
    "garment_answer",
    "head_fallback",
    "min_region_px",
    "sure_keypart",
]

NECKS = (L.NECK_SHIRT, L.NECK_TSHIRT)
#: Least share of the net's waist region that the waistband found from it must cover to
#: replace it: the band search may follow another opening of the garment (the gap between
#: flat pants' legs) far from where the net put the waist.  Chosen on the training seeds'
#: held-out scenes (docs/accuracy.md): 0.25 locates as many waists as no band at all (22
#: of 29 physics, 24 of 25 procedural, against 9 and 22 with any overlap) and keeps the
#: procedural pants' grasp points (both right 80 %; 16 % at 0.5 and without the band).
BAND_MIN_SHARE = 0.25
#: The frame size (pixels) in which ``net_min_area_px`` is counted: the Kinect's 640 x 480.
AREA_FRAME_PX = 640 * 480
#: The camera's distance to the table (m) at which ``net_min_area_px`` is counted: the same
#: area on the table at any distance (a region's pixel count falls with the distance squared).
AREA_TABLE_DISTANCE_M = 1.0
#: Table distances (m) beyond which the area is scaled as at these bounds (a plane fitted
#: through the camera or past the sensor's range is not a table).
_TABLE_DISTANCE_RANGE_M = (0.3, 3.0)


def min_region_px(min_area_px: float, net_shape, plane=None) -> float:
    """``net_min_area_px`` in pixels of the net's output for a frame of table ``plane``.

    Parameters
    ----------
    min_area_px : float
        Pixels of a 640 x 480 frame (:data:`AREA_FRAME_PX`) with the table
        :data:`AREA_TABLE_DISTANCE_M` from the camera.
    net_shape : (int, int)
        (h, w) of the net's resolution (a frame of another aspect ratio is
        seen at the scale of a 4:3 frame of that size: the same threshold).
    plane : (4,) float, optional
        The frame's table plane ``a x + b y + c z + d = 0``
        (:attr:`.results.Frame.plane`, camera frame, metres): the camera's
        distance to it is ``|d| / |(a, b, c)|``.
        None: the area is counted as at :data:`AREA_TABLE_DISTANCE_M`.

    Returns
    -------
    float
        The same share of a 4:3 view at any resolution, and the same area on the
        table at any distance: (AREA_TABLE_DISTANCE_M / distance)^2 of it.
    """
    h, w = net_shape
    px = float(min_area_px) * (h * w) / float(AREA_FRAME_PX)
    if plane is not None:
        a, b, c, d = (float(v) for v in plane)
        norm = np.sqrt(a * a + b * b + c * c)
        distance = abs(d) / norm if norm > 0 else AREA_TABLE_DISTANCE_M
        distance = float(np.clip(distance, *_TABLE_DISTANCE_RANGE_M))
        px *= (AREA_TABLE_DISTANCE_M / distance) ** 2
    return px


def best_region(
    prob: np.ndarray,
    min_confidence: float,
    min_area: float,
    merge: bool = False,
    only: Optional[str] = None,
):
    """The most confident connected key-part region of per-pixel class probabilities.

    Parameters
    ----------
    prob : (K, h, w) float32
        Class probabilities in :data:`.channels.CLASSES` order.
    min_confidence : float
        Least mean probability over the region: of the region's class, or with
        ``merge`` of the key-part classes together.
    min_area : float
        Least region area, in pixels of ``prob``.
    merge : bool
        False: a region is connected pixels whose most probable class is one
        key-part class.  True: connected pixels whose key-part classes together
        are more probable than the table and than the garment, labelled with the
        key-part class of the largest summed probability over the region (a
        neck the net is unsure whether of a shirt or a t-shirt, or of a waist,
        is still one region).
    only : str, optional
        A key-part class: the regions of that label alone.

    Returns
    -------
    (label str, region (h, w) bool, confidence float) or None
    """
    first = len(CLASSES) - len(KEYPART_CLASSES)
    if merge:
        kp = prob[first:].sum(axis=0)
        masks = [(None, (kp > prob[:first].max(axis=0)).astype(np.uint8), kp)]
    else:
        arg = prob.argmax(axis=0)
        masks = [
            (label, (arg == k).astype(np.uint8), prob[k])
            for k, label in enumerate(CLASSES)
            if label in KEYPART_CLASSES and (only is None or label == only)
        ]
    best = None
    for label, mask, score in masks:
        if not mask.any():
            continue
        n, comp, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for c in range(1, n):
            if stats[c, cv2.CC_STAT_AREA] < min_area:
                continue
            region = comp == c
            conf = float(score[region].mean())
            if conf >= min_confidence and (best is None or conf > best[2]):
                kind = label
                if kind is None:
                    sums = prob[first:, region].sum(axis=1)
                    kind = KEYPART_CLASSES[int(np.argmax(sums))]
                if only is None or kind == only:
                    best = (kind, region, conf)
    return best


def garment_answer(found, garment: Optional[np.ndarray], use: str = "reject"):
    """:func:`best_region`'s answer read with the garment head's probabilities.

    Parameters
    ----------
    found : (label, region, confidence) or None
        :func:`best_region`'s answer.
    garment : (G,) float or None
        The garment head's probabilities in :data:`.channels.GARMENTS` order;
        None (a net without the head): ``found`` itself.
    use : {"reject", "label", "both", "regions"}
        ``label``: the region's label is the key part of the most probable of
        the garments (shirt, t-shirt, pants); ``reject``: None when the most
        probable class of all is a textile (``none``); ``both``; ``regions``:
        ``found`` itself.

    Returns
    -------
    (label str, region, confidence float) or None
    """
    if garment is None or use == "regions" or found is None:
        return found
    garment = np.asarray(garment, np.float64)
    if use in ("reject", "both") and GARMENTS[int(np.argmax(garment))] == L.NONE:
        return None
    if use in ("label", "both"):
        kinds = [k for k, g in enumerate(GARMENTS) if g != L.NONE]
        best = GARMENTS[kinds[int(np.argmax(garment[kinds]))]]
        return (L.LABEL_OF_GARMENT[best],) + tuple(found[1:])
    return found


def head_fallback(
    prob: np.ndarray,
    garment: Optional[np.ndarray],
    min_garment: float,
    min_confidence: float,
    min_area: float,
    merge: bool = False,
    use: str = "reject",
):
    """The key part of a garment the head is sure of, from a weaker region: ``net_fallback_*``.

    Where no region passes the detector's thresholds, a garment head that
    calls the garment a shirt, a t-shirt or pants with probability at least
    ``min_garment`` says that its key part lies somewhere: the most
    confident region of that key part's class is taken from the lower
    ``min_confidence`` and ``min_area`` (:func:`best_region` with ``only``).
    Chosen on the training seeds' held-out tenths (docs/accuracy.md, "The
    garment head's fallback"): it finds the necks and waists of physics
    t-shirts and pants whose region the net draws but doubts.

    Parameters
    ----------
    prob : (K, h, w) float32
        Class probabilities in :data:`.channels.CLASSES` order.
    garment : (G,) float or None
        The garment head's probabilities (:data:`.channels.GARMENTS` order);
        None (a net without the head): None.
    min_garment : float
        Least probability of the most probable garment; 0: no fallback.
    min_confidence, min_area : float
        As :func:`best_region`'s (``min_area`` in pixels of ``prob``).
    merge : bool
        As :func:`best_region`'s.
    use : str
        ``net_garment_head``: ``regions`` (the head unread) gives None.

    Returns
    -------
    (label str, region (h, w) bool, confidence float) or None
    """
    want = None if use == "regions" else sure_keypart(garment, min_garment)
    if want is None:
        return None
    return best_region(prob, min_confidence, min_area, merge=merge, only=want)


def sure_keypart(garment: Optional[np.ndarray], min_garment: float) -> Optional[str]:
    """The key-part label of the garment the head gives at least ``min_garment`` (its most
    probable class, a shirt, a t-shirt or pants), or None (a textile, unsure, no head, or
    ``min_garment`` 0: the fallback off)."""
    if garment is None or not min_garment > 0:
        return None
    garment = np.asarray(garment, np.float64)
    k = int(np.argmax(garment))
    if GARMENTS[k] == L.NONE or garment[k] < min_garment:
        return None
    return L.LABEL_OF_GARMENT[GARMENTS[k]]


def config_fallback(
    prob: np.ndarray, garment: Optional[np.ndarray], config: GraspDetectorConfig, min_area: float
):
    """:func:`head_fallback` with ``config``'s ``net_fallback_*``, ``net_region`` and
    ``net_garment_head`` (``min_area``: ``net_fallback_min_area_px`` in pixels of ``prob``)."""
    return head_fallback(
        prob,
        garment,
        config.net_fallback_garment,
        config.net_fallback_min_confidence,
        min_area,
        merge=config.net_region == "keypart",
        use=config.net_garment_head,
    )


class NetDetector:
    """``keypart_detector: net`` (see the module docstring).

    Parameters
    ----------
    config : GraspDetectorConfig, optional
        ``net_min_confidence``, ``net_min_area_px``, ``net_region``, ``net_garment_head`` and
        the fallback's ``net_fallback_*``.
    model : NetModel
        The loaded net.
    """

    name = "net"

    def __init__(self, config: Optional[GraspDetectorConfig] = None, model: NetModel = None):
        self.config = config if config is not None else GraspDetectorConfig()
        if not isinstance(model, NetModel):
            raise TypeError(f"model must be a NetModel, got {type(model).__name__}")
        self.model = model

    @classmethod
    def from_config(cls, config: GraspDetectorConfig, model=None) -> "NetDetector":
        """The detector with its net: ``model`` (a :class:`NetModel`, an object with a
        NetModel ``model``, or an ``.onnx`` file), else ``config.model_path``, else the
        bundled ``clothgrasp_ros/data/keypart_net.onnx``.

        Raises
        ------
        ValueError
            Naming the file: not a net, or one of other channels, classes or version.
        OSError
            The file cannot be read.
        """
        if isinstance(getattr(model, "model", None), NetModel):
            model = model.model
        if not isinstance(model, NetModel):
            model = load_net(model if model is not None else config.model_path or None)
        return cls(config, model)

    def probabilities(self, frame: Frame) -> np.ndarray:
        """(K, h, w) float32 class probabilities of a frame, at the net's scale.

        (h, w) is the net's resolution for a 4:3 frame; a frame of another
        aspect ratio at the scale of a 4:3 one, its longer side longer
        (:func:`.channels.content_box`).
        """
        return self.outputs(frame)[0]

    def outputs(self, frame: Frame):
        """``(prob, garment)``: :meth:`probabilities`, and the garment head's (G,)
        probabilities in :data:`.channels.GARMENTS` order (None: a net without one)."""
        size = self.model.resolution
        prob, garment = self.model.outputs(frame_channels(frame, size, self.model.channels))
        return frame_part(prob, frame.shape, size), garment

    def detect(self, frame: Frame, pool=None) -> KeypartResult:
        """The key part of ``frame`` (see the module docstring); ``pool`` is not used."""
        with StageTimer(frame.timings_ms)("keypart_net"):
            prob, garment = self.outputs(frame)
            label, mask, conf = self._region(frame, prob, garment)
        H, W = frame.shape
        evidence = cv2.resize(prob[2:].max(axis=0), (W, H), interpolation=cv2.INTER_LINEAR)
        if label is None:
            res = empty_keypart(frame.shape)
            res.entropy = evidence
            return res
        rows, cols = np.nonzero(mask)
        centre = np.array([[int(rows.mean()), int(cols.mean())]])
        return KeypartResult(
            label=label,
            mask=mask,
            contour_rc=region_contour(mask, np.zeros((0, 2))),
            candidates_rc=centre,
            candidate_labels=[label],
            score=1.0 - conf,
            entropy=evidence,
        )

    def _region(self, frame: Frame, prob: np.ndarray, garment: Optional[np.ndarray] = None):
        """(label, (H, W) bool region, confidence) of the best region, or (None, None, 0.0)."""
        H, W = frame.shape
        w, h = self.model.resolution
        # net_min_area_px: pixels of a 640 x 480 frame with the table 1 m away, the same
        # share of a 4:3 view at any resolution (a frame of another aspect ratio is seen at
        # the scale of a 4:3 one) and the same area on the table at any distance
        c = self.config
        found = best_region(
            prob,
            c.net_min_confidence,
            min_region_px(c.net_min_area_px, (h, w), frame.plane),
            merge=c.net_region == "keypart",
        )
        found = garment_answer(found, garment, c.net_garment_head)
        mask = None if found is None else self.frame_region(frame, found[0], found[1])
        if mask is None or not mask.any():
            # none kept on the garment: a garment the head is sure of, from a weaker region
            area = min_region_px(c.net_fallback_min_area_px, (h, w), frame.plane)
            found = config_fallback(prob, garment, c, area)
            mask = None if found is None else self.frame_region(frame, found[0], found[1])
            if mask is None or not mask.any():
                return None, None, 0.0
        return found[0], mask, found[2]

    def frame_region(self, frame: Frame, label: str, region: np.ndarray) -> np.ndarray:
        """(H, W) bool: a region of the net's output brought to the frame and kept on the garment.

        A neck on the raised mask, a waist on the outline (the whole band with
        ``waist_band_extend``, see the module docstring); empty when nothing of it
        lies there.
        """
        H, W = frame.shape
        up = cv2.resize(region.astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
        # A neck is kept on the raised mask, whose holes are the garment's openings: the
        # region (trained to cover the opening) then encloses it, as grasp selection's
        # neck rule reads it; a waist on the whole outline.
        on = frame.garment if label in NECKS else frame.garment_outline
        mask = (up >= 0.5) & np.asarray(on, bool)
        if label == L.WAIST and self.config.waist_band_extend and mask.any():
            # the net's waist region covers part of the band: the whole band, followed
            # along the waist opening as the paper's chain does (grasp selection insets
            # the region's ends)
            band = waist_band_region(frame.garment, mask, gap_px=self.config.opening_gap_px)
            covered = 0 if band is None else np.count_nonzero(band & mask)
            if covered and covered >= BAND_MIN_SHARE * np.count_nonzero(mask):
                mask = band & np.asarray(frame.garment_outline, bool)
        return mask
