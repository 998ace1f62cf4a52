"""The detector's configuration: one dataclass, one field per ROS parameter.

Every field carries its description and, where it has one, its range in the
dataclass metadata; the nodes declare their ROS parameters from these fields
(same names, same defaults), so ``config/clothgrasp.yaml``, the nodes and the
offline ``clothgrasp`` command cannot drift apart.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import Any, Dict, Optional, Tuple

from .fields import param, validate

__all__ = ["GraspDetectorConfig", "param", "config_from_dict", "describe"]


#: What a ``keypart_detector`` value looks like (:mod:`.keypart.detector`): a registered name,
#: or ``package.module:Class``.
DETECTOR_NAME = re.compile(r"^(?:[a-z][a-z0-9_]*|[A-Za-z_][\w.]*:[A-Za-z_]\w*)$")


@dataclass
class GraspDetectorConfig:
    """Parameters of :class:`~clothgrasp_ros.perception.pipeline.GraspDetector`.

    Distances are metres unless the name ends in ``_px`` (pixels of the
    640 x 480 image).  The defaults are those of ``config/clothgrasp.yaml``.
    """

    # -- 1. garment segmentation ------------------------------------------
    table_distance: float = param(
        0.012,
        "RANSAC inlier distance of the table plane (m)",
        low=0.001,
        high=0.1,
        stage="segmentation",
    )
    min_height: float = param(
        0.0035,
        "height above the table from which a point belongs to the garment (m)",
        low=0.0,
        high=0.2,
        stage="segmentation",
    )
    min_garment_area_px: int = param(
        1500, "smallest garment area kept (pixels)", low=0, high=307200, stage="segmentation"
    )
    segmentation_colour: bool = param(
        True,
        "segment by colour against the table as well as by height (false: height alone)",
        stage="segmentation",
    )
    stage_mask: str = param(
        "raised",
        "mask the key-part and wrinkle stages work on: raised (what stands above the table, "
        "its components mostly off the outline dropped; the bundled model's) or outline "
        "(the whole garment by height and colour)",
        choices=("outline", "raised"),
        stage="segmentation",
    )
    seed_height: float = param(
        0.006,
        "height above the table from which a pixel seeds the garment (m)",
        low=0.0,
        high=0.2,
        stage="segmentation",
    )
    colour_weak: float = param(
        0.7,
        "colour evidence (1 = garment colour) from which a pixel is garment-like",
        low=0.0,
        high=10.0,
        stage="segmentation",
    )
    colour_strong: float = param(
        1.5,
        "colour evidence from which a pixel seeds the garment",
        low=0.0,
        high=10.0,
        stage="segmentation",
    )
    # -- 2. normals -------------------------------------------------------
    normal_smoothing_px: int = param(
        2,
        "half-side of the NaN-aware box mean before the image-space normals (pixels)",
        low=0,
        high=15,
        stage="normals",
    )
    normal_step_px: int = param(
        2,
        "pixel offset of the central differences of the normals",
        low=1,
        high=10,
        stage="normals",
    )
    # -- 3-7. key part ----------------------------------------------------
    keypart_detector: str = param(
        "net",
        "key-part detector: net (a small fully convolutional network labelling every pixel: "
        "the net_ parameters), paper (the paper's orientation entropy, active contours, VFH "
        "and k-NN: the entropy to classifier parameters), another detector's name, or "
        "package.module:Class for a detector of one's own",
        pattern=DETECTOR_NAME,
        stage="keypart",
    )
    model_path: str = param(
        "",
        "the key-part detector's model file (paper: a k-NN model .npz; net: an .onnx net); "
        "empty: the model bundled with the package",
        stage="keypart",
    )
    net_min_confidence: float = param(
        0.6,
        "net: least mean probability of its class over a key-part region for a detection "
        "(lower: more detections, more false ones)",
        low=0.0,
        high=1.0,
        stage="keypart",
    )
    net_min_area_px: int = param(
        3000,
        "net: smallest key-part region kept (pixels of a 640 x 480 frame with the table "
        "1 m from the camera: the same area on the table at other distances and resolutions)",
        low=0,
        high=307200,
        stage="keypart",
    )
    net_region: str = param(
        "keypart",
        "net: what a key-part region is: class (connected pixels whose most probable class "
        "is one key-part class) or keypart (connected pixels whose key-part classes together "
        "outweigh the table and the garment, labelled by the largest of them)",
        choices=("class", "keypart"),
        stage="keypart",
    )
    net_garment_head: str = param(
        "reject",
        "net: how the answer of a net with a garment head (the whole garment's class) is "
        "used: label (the key part is the one of the most probable garment), reject (no "
        "detection when a textile is the most probable), both, or regions (the regions alone; "
        "a net without the head is always read so)",
        choices=("regions", "label", "reject", "both"),
        stage="keypart",
    )
    net_fallback_garment: float = param(
        0.7,
        "net with a garment head: where no region passes net_min_confidence and "
        "net_min_area_px, a garment (shirt, t-shirt, pants) the head gives at least this "
        "probability takes its key part's most confident region from "
        "net_fallback_min_confidence and net_fallback_min_area_px; 0: off",
        low=0.0,
        high=1.0,
        stage="keypart",
    )
    net_fallback_min_confidence: float = param(
        0.4,
        "net: least mean probability over the fallback's region (as net_min_confidence)",
        low=0.0,
        high=1.0,
        stage="keypart",
    )
    net_fallback_min_area_px: int = param(
        1500,
        "net: smallest region the fallback takes (pixels of a 640 x 480 frame with the table "
        "1 m from the camera, as net_min_area_px)",
        low=0,
        high=307200,
        stage="keypart",
    )
    # -- 3. entropy -------------------------------------------------------
    entropy_radius_px: int = param(
        6, "half-side of the square entropy window (pixels)", low=1, high=31, stage="entropy"
    )
    entropy_bins: int = param(
        64,
        "bins per angle of the (inclination, azimuth) histogram",
        low=2,
        high=256,
        stage="entropy",
    )
    entropy_stride: int = param(
        2,
        "compute the entropy on every n-th pixel (1 = every pixel)",
        low=1,
        high=8,
        stage="entropy",
    )
    # -- 4. candidates ----------------------------------------------------
    candidate_min_distance_px: int = param(
        25,
        "smallest distance between two key-part candidates (pixels)",
        low=1,
        high=200,
        stage="candidates",
    )
    max_candidates: int = param(
        8, "most key-part candidates examined per frame", low=1, high=100, stage="candidates"
    )
    hole_candidates: int = param(
        4,
        "candidates at the centroids of the largest interior holes of the garment "
        "mask (neck openings), examined before the entropy maxima; 0: the paper's "
        "entropy maxima only",
        low=0,
        high=20,
        stage="candidates",
    )
    hole_min_area_px: int = param(
        300,
        "smallest garment-mask hole that gives a candidate (pixels)",
        low=1,
        high=307200,
        stage="candidates",
    )
    opening_gap_px: int = param(
        7,
        "narrow gaps of the garment mask (what a closing of this half-side adds: "
        "the waist opening) are openings too: candidates and shape features; 0: holes "
        "only",
        low=0,
        high=30,
        stage="candidates",
    )
    candidate_priority: str = param(
        "openings",
        "which recognised candidate is the key part: openings (a "
        "candidate at a garment-mask opening first, then the most k-NN votes) or "
        "votes (the most votes, then the smallest mean neighbour distance)",
        choices=("openings", "votes"),
        stage="candidates",
    )
    # -- 5. key-part contour ----------------------------------------------
    contour_method: str = param(
        "snake",
        "region around a candidate: snake (active contour)",
        choices=("snake",),
        stage="contour",
    )
    contour_radius_px: int = param(
        45,
        "radius of the initial contour and half-size of its crop (pixels)",
        low=5,
        high=200,
        stage="contour",
    )
    opening_contour_scale: float = param(
        1.5,
        "a candidate on a garment-mask opening whose equivalent radius "
        "times this exceeds contour_radius_px gets a contour of that radius, so "
        "that it reaches the band around a large opening (0: off)",
        low=0.0,
        high=5.0,
        stage="contour",
    )
    neck_ring_px: int = param(
        10,
        "after a neck is recognised, add a ring of this width around the opening its "
        "contour encloses, so the key-part mask holds the opening as a hole (0: off)",
        low=0,
        high=100,
        stage="contour",
    )
    waist_band_extend: bool = param(
        True,
        "after a waist is recognised, extend its region along the waist "
        "opening to the whole waistband (else the snake's region)",
        stage="contour",
    )
    # -- 6. descriptor ----------------------------------------------------
    voxel_leaf_size: float = param(
        0.005,
        "voxel-grid leaf size before the VFH descriptor (m)",
        low=0.0005,
        high=0.1,
        stage="descriptor",
    )
    descriptor_normal_radius: float = param(
        0.015,
        "radius of the patch normals of the descriptor (m)",
        low=0.002,
        high=0.2,
        stage="descriptor",
    )
    descriptor: str = param(
        "vfh+shape+context",
        "key-part descriptor: vfh (PCL VFH, 308 bins, the paper's), "
        "vfh+shape (VFH times descriptor_vfh_weight, then 5 region shape features: opening "
        "area and elongation, prominence, outline fraction, area) or vfh+shape+context "
        "(vfh+shape, then 16 context features: the extent, circularity and band height "
        "profile of the opening under the region, the garment's area, extents and solidity)",
        choices=("vfh", "vfh+shape", "vfh+shape+context"),
        stage="descriptor",
    )
    descriptor_vfh_weight: float = param(
        1.0,
        "weight of the VFH bins in the vfh+shape and vfh+shape+context descriptors",
        low=0.0,
        high=10.0,
        stage="descriptor",
    )
    # -- 7. classifier ----------------------------------------------------
    knn_k: int = param(
        10,
        "neighbours of the k-NN vote of a model trained with this config (clothgrasp train); "
        "a model file keeps the k it was trained with",
        low=1,
        high=100,
        stage="classifier",
    )
    fallback_min_votes: int = param(
        0,
        "when no candidate is recognised (each one's k-NN majority is none), the "
        "candidate with the most votes for one key part is taken if it has at least "
        "this many; 0: off (no detection: the bundled model, trained with textiles, "
        "rejects them only so)",
        low=0,
        high=100,
        stage="classifier",
    )
    # -- 8. vesselness ----------------------------------------------------
    frangi_sigmas: Tuple[float, ...] = param(
        (2.0, 3.0, 4.0, 5.0),
        "Gaussian scales of the Frangi filter (pixels)",
        low=0.5,
        high=20.0,
        stage="vesselness",
    )
    frangi_alpha: float = param(
        0.5, "Frangi plate-sensitivity alpha", low=0.01, high=10.0, stage="vesselness"
    )
    frangi_beta: float = param(
        0.5, "Frangi blob-sensitivity beta", low=0.01, high=10.0, stage="vesselness"
    )
    frangi_gamma: float = param(
        0.0,
        "Frangi structure-sensitivity gamma; 0: half the largest Hessian norm "
        "of the first scale (scikit-image's default)",
        low=0.0,
        high=1e6,
        stage="vesselness",
    )
    frangi_downsample: int = param(
        2,
        "the depth image is averaged over blocks of this many pixels a side before the "
        "Frangi filter, which runs at the sigmas divided by it, and its response is "
        "interpolated back (2: a quarter of the work, the grasp points as good); 1: the "
        "full-resolution filter (scikit-image's values)",
        low=1,
        high=4,
        stage="vesselness",
    )
    depth_scale: float = param(
        1000.0,
        "depth units fed to the vesselness filter per metre (1000: mm)",
        low=1.0,
        high=1e5,
        stage="vesselness",
    )
    # -- 9. wrinkle candidates --------------------------------------------
    wrinkle_min_distance_px: int = param(
        6,
        "smallest distance between two wrinkle candidates (pixels)",
        low=1,
        high=100,
        stage="wrinkles",
    )
    max_wrinkles: int = param(
        200, "most wrinkle candidates per frame", low=1, high=5000, stage="wrinkles"
    )
    wrinkle_threshold_rel: float = param(
        0.05,
        "wrinkle candidates have at least this fraction of the largest vesselness",
        low=0.0,
        high=1.0,
        stage="wrinkles",
    )
    # -- 10. roughness ----------------------------------------------------
    roughness_bins: int = param(
        64,
        "histogram bins of the vesselness entropy (roughness)",
        low=2,
        high=1024,
        stage="roughness",
    )
    # -- 11. grasp selection ----------------------------------------------
    grasp_method: str = param(
        "improved",
        "grasp selection: paper (Algorithms 2/3 on the wrinkle candidates) "
        "or improved (points from the neck opening's frame / the waistband's inset ends, "
        "the paper's rule where that geometry is missing)",
        choices=("improved", "paper"),
        stage="grasp",
    )
    ring_px: int = param(
        20,
        "width of the ring around the key part where grasp candidates are taken (pixels)",
        low=1,
        high=200,
        stage="grasp",
    )

    grasp_margin_px: int = param(
        12,
        "grasp points lie at least this far inside the garment's outer outline (pixels; "
        "12, the least that keeps them 10 px inside the labelled garment on the tuning "
        "scenes; less moves them less off a key part on the garment's edge, such as a "
        "shirt's neckline)",
        low=0,
        high=50,
        stage="grasp",
    )
    grasp_inside: str = param(
        "nearest_pixel",
        "where an improved grasp point off the garment (or inside its margin) goes: "
        "nearest_candidate (the nearest wrinkle candidate on it) or nearest_pixel "
        "(the nearest pixel on it, the least move)",
        choices=("nearest_candidate", "nearest_pixel"),
        stage="grasp",
    )

    def __post_init__(self):
        validate(self)

    def replace(self, **changes) -> "GraspDetectorConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> Dict[str, Any]:
        return {
            f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
            for f in dataclasses.fields(self)
        }


def describe(name: str) -> Dict[str, Any]:
    """Metadata of one field: description, low, high, choices, stage, default."""
    for f in dataclasses.fields(GraspDetectorConfig):
        if f.name == name:
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            return dict(f.metadata, default=default, type=type(default))
    raise KeyError(name)


def config_from_dict(
    values: Optional[Dict[str, Any]] = None, *, source: str = "config"
) -> GraspDetectorConfig:
    """Build a config from a dict, refusing unknown keys (the message names ``source`` and the key)."""
    values = dict(values or {})
    names = {f.name for f in dataclasses.fields(GraspDetectorConfig)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"{source}: unknown parameter(s) {', '.join(unknown)}")
    try:
        return GraspDetectorConfig(**values)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{source}: {exc}") from None
