"""Scoring one sample and aggregating the evaluate JSON: Tables 1-3, rejection, segmentation.

The truth of recognition is the sample's key part when it can be seen, and
``none`` for a textile (class ``none``) and for a garment whose key part is
hidden (``keypart.visible`` false): there the right answer is no detection.
Table 1 has a ``none`` row for them (its ND column: correctly rejected);
Tables 2 and 3 score the grasp points of the garments whose visible key part
was recognised, as in the paper.
"""

from __future__ import annotations

import numbers
from typing import Iterable

import numpy as np

from ..perception.labels import GARMENT_OF_LABEL, KEYPART_LABELS, LABEL_OF_GARMENT, NONE
from . import metrics
from .paper import paper_values

__all__ = [
    "sample_truth",
    "detection_dict",
    "score_sample",
    "summarize",
    "rejection_summary",
    "segmentation_summary",
    "localisation_summary",
    "worst_records",
]


def sample_truth(meta: dict) -> dict:
    """Ground truth of one sample from its JSON meta (``io/dataset.py``, the sample format).

    Parameters
    ----------
    meta : dict
        ``{"class": .., "keypart": {"label": .., "visible": ..},
        "grasp_points": [{"uv": [u, v], "visible": bool}, ..], ..}``.

    Returns
    -------
    dict
        ``class`` (garment, or ``none`` for a textile), ``label`` (the right
        answer of recognition: the key part, or ``none`` for a textile and for
        a garment whose key part is hidden), ``keypart_label`` (the garment's
        key part, ``none`` for a textile), ``keypart_visible`` (bool, default
        True), ``none_kind`` (``"textile"``, ``"hidden"`` or None),
        ``gt_uv`` (list of the visible ground-truth (u, v)), ``gt_visible``
        (list of bool, one per ground-truth point), ``polygon_uv`` (the true
        key-part polygon, may be empty).
    """
    if not isinstance(meta, dict):
        raise TypeError(f"meta must be a dict, got {type(meta).__name__}")
    garment = meta.get("class")
    keypart = meta.get("keypart") or {}
    if garment == NONE:
        label = keypart.get("label", NONE)
        if label != NONE:
            raise ValueError(f"meta keypart label must be 'none' for class 'none', got {label!r}")
    else:
        label = keypart.get("label", LABEL_OF_GARMENT.get(garment))
        if label not in KEYPART_LABELS:
            raise ValueError(f"meta keypart label must be one of {KEYPART_LABELS}, got {label!r}")
        if garment is None:
            garment = GARMENT_OF_LABEL[label]
        if garment not in metrics.GARMENTS:
            raise ValueError(
                f"meta class must be one of {metrics.GARMENTS + (NONE,)}, got {garment!r}"
            )
    visible = garment != NONE and bool(keypart.get("visible", True))
    points = meta.get("grasp_points") or []
    gt_uv, gt_visible = [], []
    for i, gp in enumerate(points):
        uv = gp.get("uv")
        if uv is None or len(uv) != 2:
            raise ValueError(f"meta grasp_points[{i}].uv must be [u, v], got {uv!r}")
        seen = bool(gp.get("visible", True))
        gt_visible.append(seen)
        if seen:
            gt_uv.append([float(uv[0]), float(uv[1])])
    return {
        "class": garment,
        "label": label if visible else NONE,
        "keypart_label": label,
        "keypart_visible": visible,
        "none_kind": None if visible else ("textile" if garment == NONE else "hidden"),
        "gt_uv": gt_uv,
        "gt_visible": gt_visible,
        "polygon_uv": [[float(p[0]), float(p[1])] for p in (keypart.get("polygon_uv") or [])],
    }


def detection_dict(result) -> dict:
    """The detect-JSON fields of a detector's answer.

    Parameters
    ----------
    result : dict or object with ``to_json_dict()``

    Returns
    -------
    dict
        ``label`` (str or None), ``grasp_uv`` (list of (u, v)),
        ``contour_uv`` (list of (u, v)), ``grasp_points`` (as given),
        ``garment_iou`` (float or None: the IoU of the detector's garment mask
        with the sample's ``NAME_mask.png``, when the detector gave it),
        ``keypart_distance_m`` (float or None: :func:`metrics.keypart_distance`).
    """
    if hasattr(result, "to_json_dict"):
        result = result.to_json_dict()
    if not isinstance(result, dict):
        raise TypeError(
            f"detect_fn must return a dict or an object with to_json_dict(), got {type(result).__name__}"
        )
    label = metrics.normalize_label(result.get("label"))
    grasp_points = list(result.get("grasp_points") or [])
    grasp_uv = []
    for i, gp in enumerate(grasp_points):
        uv = gp.get("uv") if isinstance(gp, dict) else None
        if uv is None or len(uv) != 2:
            raise ValueError(f"detection grasp_points[{i}].uv must be [u, v], got {uv!r}")
        grasp_uv.append([float(uv[0]), float(uv[1])])
    contour = result.get("contour_uv") or []
    garment_iou = result.get("garment_iou")
    if garment_iou is not None and not isinstance(garment_iou, numbers.Real):
        raise TypeError(f"detection garment_iou must be a number, got {garment_iou!r}")
    distance = result.get("keypart_distance_m")
    if distance is not None and not isinstance(distance, numbers.Real):
        raise TypeError(f"detection keypart_distance_m must be a number, got {distance!r}")
    return {
        "label": label,
        "keypart_distance_m": None if distance is None else float(distance),
        "grasp_uv": grasp_uv,
        "contour_uv": [[float(p[0]), float(p[1])] for p in contour],
        "grasp_points": grasp_points,
        "garment_iou": None if garment_iou is None else float(garment_iou),
    }


def score_sample(
    meta: dict, detection, size: int = metrics.BOX_SIZE, threshold: float = metrics.IOU_THRESHOLD
) -> dict:
    """Per-sample record: truth, prediction and grasp-point scores.

    Parameters
    ----------
    meta : dict
        The sample's JSON meta.
    detection : dict or Detection
        The detector's answer (see :func:`detection_dict`).
    size, threshold
        Box side (pixels) and IoU threshold.

    Returns
    -------
    dict
        The keys of :func:`sample_truth` plus ``pred_label``, ``correct``
        (for a ``none`` truth: no detection), ``garment_iou``, ``keypart_distance_m``,
        ``located`` (a visible key part recognised with its region within
        ``metrics.LOCATE_DISTANCE_M`` of the label), ``located_any_label`` (the same
        with any key-part label),
        ``det_uv``, ``contour_uv``, ``eligible`` (counts in Tables 2/3:
        key part visible and recognised correctly, at least one visible
        ground-truth point) and, where a ground-truth point is visible, the
        keys of :func:`metrics.grasp_point_scores` (computed whether or not
        the label was right, so failures can be ranked).
    """
    truth = sample_truth(meta)
    det = detection_dict(detection)
    rec = dict(truth)
    rec["pred_label"] = det["label"]
    rec["correct"] = (det["label"] or NONE) == truth["label"]
    rec["garment_iou"] = det["garment_iou"]
    # Localisation: a visible key part is found when a key part is detected with its region's
    # centroid within LOCATE_DISTANCE_M of the label; ``located`` also asks for the right label.
    dist = det["keypart_distance_m"] if truth["keypart_visible"] else None
    rec["keypart_distance_m"] = dist
    near = dist is not None and det["label"] is not None and dist <= metrics.LOCATE_DISTANCE_M
    rec["located_any_label"] = bool(near)
    rec["located"] = bool(near and rec["correct"])
    rec["det_uv"] = det["grasp_uv"]
    rec["contour_uv"] = det["contour_uv"]
    has_gt = len(truth["gt_uv"]) > 0
    rec["eligible"] = bool(truth["keypart_visible"] and rec["correct"] and has_gt)
    if has_gt:
        rec.update(metrics.grasp_point_scores(det["grasp_uv"], truth["gt_uv"], size, threshold))
    return rec


# --------------------------------------------------------------------------- aggregate
def summarize(
    records: Iterable[dict],
    size: int = metrics.BOX_SIZE,
    threshold: float = metrics.IOU_THRESHOLD,
    keep_records: bool = True,
) -> dict:
    """The evaluate JSON of ``docs/design.md`` from per-sample records.

    Parameters
    ----------
    records : iterable of dict
        From :func:`score_sample` (an ``error`` key marks a sample whose
        detection failed; it counts as no detection).
    size, threshold
        Recorded under ``parameters``.
    keep_records : bool, optional
        Include the records under ``records``.

    Returns
    -------
    dict
        ``table1`` (percent; its ``none`` row holds the textiles and hidden
        key parts), ``table2`` (IoU 0-1), ``table3`` (percent), ``counts``,
        ``rejection`` (:func:`rejection_summary`), ``segmentation``
        (:func:`segmentation_summary`), ``localisation`` (:func:`localisation_summary`),
        ``paper`` (the published values, ``None`` where unknown), ``parameters`` and optionally ``records``.
    """
    records = list(records)
    t1_counts, table1 = metrics.confusion_matrix(
        [r["label"] for r in records], [r["pred_label"] for r in records]
    )
    eligible = [r for r in records if r["eligible"]]
    table2, table3, grasp_counts = metrics.aggregate_grasp_scores(eligible)
    counts = {
        "samples": len(records),
        "table1": {row: sum(cells.values()) for row, cells in t1_counts.items()},
        "table1_matrix": t1_counts,
        "table2": {
            g: {"samples": c["samples"], "points": c["points"]} for g, c in grasp_counts.items()
        },
        "table3": {
            g: {"one": c["samples"], "both": c["both_samples"]} for g, c in grasp_counts.items()
        },
        "keypart_hidden": sum(1 for r in records if r.get("none_kind") == "hidden"),
        "textiles": sum(1 for r in records if r.get("none_kind") == "textile"),
        "correct_without_visible_grasp": sum(
            1 for r in records if r["keypart_visible"] and r["correct"] and not r["gt_uv"]
        ),
        "errors": sum(1 for r in records if r.get("error")),
    }
    out = {
        "table1": table1,
        "table2": table2,
        "table3": table3,
        "counts": counts,
        "rejection": rejection_summary(records),
        "segmentation": segmentation_summary(records),
        "localisation": localisation_summary(records),
        "paper": paper_values(),
        "parameters": {"box_size": int(size), "iou_threshold": float(threshold)},
    }
    if keep_records:
        out["records"] = records
    return out


def rejection_summary(records: Iterable[dict]) -> dict:
    """How many of the samples with nothing to detect got no detection.

    Parameters
    ----------
    records : iterable of dict
        From :func:`score_sample` (``none_kind``, ``pred_label``).

    Returns
    -------
    dict
        ``{"textiles": row, "hidden": row, "all": row}`` with ``row =
        {"samples": int, "rejected": int, "percent": float or None,
        "detected_as": {label: int}}``: the textiles of class ``none``, the
        garments whose key part is hidden, and both.
    """
    groups = {"textiles": "textile", "hidden": "hidden", "all": None}
    out = {}
    records = [r for r in records if r.get("none_kind")]
    for key, kind in groups.items():
        rows = [r for r in records if kind is None or r["none_kind"] == kind]
        rejected = sum(1 for r in rows if r["pred_label"] is None)
        detected: dict = {}
        for r in rows:
            if r["pred_label"] is not None:
                detected[r["pred_label"]] = detected.get(r["pred_label"], 0) + 1
        out[key] = {
            "samples": len(rows),
            "rejected": rejected,
            "percent": 100.0 * rejected / len(rows) if rows else None,
            "detected_as": dict(sorted(detected.items())),
        }
    return out


def localisation_summary(records: Iterable[dict]) -> dict:
    """How many visible key parts were found within ``metrics.LOCATE_DISTANCE_M``.

    Parameters
    ----------
    records : iterable of dict
        From :func:`score_sample` (``label``, ``keypart_visible``, ``located``,
        ``located_any_label``); records without ``located`` (no key-part
        label to measure against) count as not found.

    Returns
    -------
    dict
        ``{"distance_m": float, "rows": {row: {"samples", "located", "located_any_label",
        "percent"}}}`` with one row per key part (``NS``, ``NTS``, ``W``) and ``all``, over
        the samples whose key part is visible; ``percent`` is that of ``located`` (right
        label and place; None without samples).
    """
    visible = [r for r in records if r.get("keypart_visible") and r.get("label") in KEYPART_LABELS]
    groups = [(metrics.ABBREVIATIONS[k], k) for k in KEYPART_LABELS] + [("all", None)]
    rows = {}
    for key, label in groups:
        rs = [r for r in visible if label is None or r["label"] == label]
        located = sum(1 for r in rs if r.get("located"))
        rows[key] = {
            "samples": len(rs),
            "located": located,
            "located_any_label": sum(1 for r in rs if r.get("located_any_label")),
            "percent": 100.0 * located / len(rs) if rs else None,
        }
    return {"distance_m": metrics.LOCATE_DISTANCE_M, "rows": rows}


def segmentation_summary(records: Iterable[dict]) -> dict:
    """IoU of the detector's garment mask with the samples' ``NAME_mask.png``.

    Parameters
    ----------
    records : iterable of dict
        From :func:`score_sample`; those without a ``garment_iou`` (no mask
        file, or a detector that does not report it) are left out.

    Returns
    -------
    dict
        ``samples`` (int), ``median``, ``mean``, ``min`` (IoU 0-1, None
        without samples), ``min_name`` (the sample with the lowest IoU) and
        ``per_sample`` (``{name: IoU}``, 4 decimals).
    """
    pairs = [
        (str(r.get("name", i)), float(r["garment_iou"]))
        for i, r in enumerate(records)
        if r.get("garment_iou") is not None
    ]
    if not pairs:
        return {
            "samples": 0,
            "median": None,
            "mean": None,
            "min": None,
            "min_name": None,
            "per_sample": {},
        }
    values = np.array([v for _, v in pairs])
    k = int(np.argmin(values))
    return {
        "samples": len(pairs),
        "median": float(np.median(values)),
        "mean": float(values.mean()),
        "min": float(values[k]),
        "min_name": pairs[k][0],
        "per_sample": {name: round(v, 4) for name, v in pairs},
    }


def worst_records(records: Iterable[dict], n: int = 5) -> list:
    """The ``n`` samples with the lowest mean grasp-point IoU.

    Only samples with a visible key part and a visible ground-truth point
    are ranked (whether or not their key part was recognised: a wrong label
    usually explains a low IoU); ties go by name.
    """
    scored = [r for r in records if "mean_iou" in r and r.get("keypart_visible", True)]
    scored.sort(key=lambda r: (r["mean_iou"], r["best_iou"], str(r.get("name", ""))))
    return scored[: max(0, int(n))]
