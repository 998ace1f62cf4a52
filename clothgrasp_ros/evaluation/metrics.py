"""The paper's metrics: key-part confusion matrix and grasp-point box IoU.

Martínez & Ruiz-del-Solar (arXiv 1706.06694) score a grasp point by the
Intersection over Union of a 51 x 51 pixel box centred at the detected point
with the same box centred at the ground-truth point (Tables 2 and 3), and the
key-part recognition by a confusion matrix in percent (Table 1).

Conventions chosen here (the paper does not spell them out; see the
docstrings):

* A box is the *pixel set* ``[u - h, u - h + size - 1] x [v - h, v - h + size - 1]``
  with ``h = size // 2`` (for the odd default 51: ``[u - 25, u + 25]``), so
  IoU is an exact ratio of pixel counts. Boxes are not clipped at the image
  border (the same box on both sides, so clipping would only change the
  ratio for points at the very edge).
* Float points are rounded to the nearest pixel, halves upward
  (``floor(x + 0.5)``), before the boxes are built.
* Detected points are assigned to the *visible* ground-truth points by the
  assignment that maximises the total IoU (Hungarian method); an invisible
  ground-truth point is not matched and not scored.
* "Mean IoU over all points" (Table 2) is the mean, over every visible
  ground-truth point of the class, of the IoU of the detected point assigned
  to it; a ground-truth point left without a detected point (the detector
  returned fewer points) scores 0. Detected points beyond the number of
  visible ground-truth points are ignored.
* "Best point" is the largest of those per-point IoUs of a sample; its class
  mean averages over samples.
* Recall "one" is the share of samples whose best IoU exceeds the threshold
  (0.5, strictly greater); recall "both" is the share, among the samples
  whose two ground-truth points are visible, with both IoUs above it.
"""

from __future__ import annotations

import numbers
from typing import Iterable, Optional, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..perception.labels import ABBREVIATIONS, GARMENT_OF_LABEL, KEYPART_LABELS, NONE

__all__ = [
    "BOX_SIZE",
    "IOU_THRESHOLD",
    "TABLE1_ROWS",
    "TABLE1_TRUTH_ROWS",
    "TABLE1_NONE_ROW",
    "TABLE1_COLUMNS",
    "GARMENTS",
    "round_uv",
    "box_iou",
    "iou_matrix",
    "match_points",
    "grasp_point_scores",
    "normalize_label",
    "confusion_matrix",
    "aggregate_grasp_scores",
    "mask_iou",
    "LOCATE_DISTANCE_M",
    "keypart_distance",
]

#: A recognised key part counts as found when its region's centroid lies this close (metres)
#: to the labelled key part (the accuracy targets' "within 5 cm", docs/accuracy.md).
LOCATE_DISTANCE_M = 0.05

#: Side of the square box around each grasp point, pixels (paper: 51 x 51).
BOX_SIZE = 51
#: A point counts as found when its IoU is strictly greater than this.
IOU_THRESHOLD = 0.5

#: Table 1 rows (true key part) and columns (prediction, ND = no detection).
TABLE1_ROWS = tuple(ABBREVIATIONS[label] for label in KEYPART_LABELS)  # NS, NTS, W
TABLE1_COLUMNS = TABLE1_ROWS + (ABBREVIATIONS[NONE],)  # NS, NTS, W, ND
#: Table 1's row of the frames with no key part to see (textiles, hidden key parts): its ND
#: column is the share correctly rejected. Not in the paper.
TABLE1_NONE_ROW = NONE
TABLE1_TRUTH_ROWS = TABLE1_ROWS + (TABLE1_NONE_ROW,)  # NS, NTS, W, none
#: Table 2 / 3 rows: garment classes in the order of the key parts.
GARMENTS = tuple(GARMENT_OF_LABEL[label] for label in KEYPART_LABELS)  # shirt, tshirt, pants


def _check_size(size) -> int:
    if isinstance(size, bool) or not isinstance(size, numbers.Integral):
        raise TypeError(f"size must be an int, got {type(size).__name__}")
    if size <= 0:
        raise ValueError(f"size must be positive, got {size}")
    return int(size)


def _points(value, name: str) -> np.ndarray:
    """(n, 2) float64 array of finite (u, v) points; empty input gives (0, 2)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (n, 2) of (u, v) pixels, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def round_uv(uv) -> np.ndarray:
    """Round pixel coordinates to the nearest pixel, halves upward.

    Parameters
    ----------
    uv : array_like of float, shape (..., 2)
        Pixel coordinates (u = column, v = row).

    Returns
    -------
    ndarray of int64, shape (..., 2)
        ``floor(uv + 0.5)``.
    """
    return np.floor(np.asarray(uv, dtype=np.float64) + 0.5).astype(np.int64)


def box_iou(p_uv, q_uv, size: int = BOX_SIZE) -> float:
    """IoU of the ``size`` x ``size`` pixel boxes centred at two points.

    Parameters
    ----------
    p_uv, q_uv : array_like, shape (2,)
        Pixel (u, v) of the two points; floats are rounded with
        :func:`round_uv`.
    size : int, optional
        Box side in pixels (default 51, the paper's window).

    Returns
    -------
    float
        Exact pixel-count IoU in [0, 1]: with ``du``, ``dv`` the rounded
        offsets, ``I = max(0, size - |du|) * max(0, size - |dv|)`` and
        ``IoU = I / (2 size^2 - I)``. Identical points give 1, points
        ``size`` or more pixels apart in u or v give 0.
    """
    points = []
    for name, value in (("p_uv", p_uv), ("q_uv", q_uv)):
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (2,):
            raise ValueError(
                f"{name} must be one (u, v) point of shape (2,), got shape {arr.shape}"
            )
        points.append(_points(arr[None, :], name))
    return float(iou_matrix(points[0], points[1], size)[0, 0])


def iou_matrix(detected_uv, truth_uv, size: int = BOX_SIZE) -> np.ndarray:
    """Box IoU of every detected point with every ground-truth point.

    Parameters
    ----------
    detected_uv : array_like, shape (n, 2)
        Detected pixels (u, v).
    truth_uv : array_like, shape (m, 2)
        Ground-truth pixels (u, v).
    size : int, optional
        Box side in pixels.

    Returns
    -------
    ndarray of float64, shape (n, m)
        ``out[i, j] = box_iou(detected_uv[i], truth_uv[j], size)``.
    """
    size = _check_size(size)
    d = round_uv(_points(detected_uv, "detected_uv"))
    t = round_uv(_points(truth_uv, "truth_uv"))
    diff = np.abs(d[:, None, :] - t[None, :, :])  # (n, m, 2) int64
    overlap = np.clip(size - diff, 0, None)
    inter = (overlap[..., 0] * overlap[..., 1]).astype(np.float64)
    return inter / (2.0 * size * size - inter)


def match_points(detected, truth, size: int = BOX_SIZE):
    """Assign detected points to ground-truth points maximising the total IoU.

    Parameters
    ----------
    detected : array_like, shape (n, 2)
        Detected pixels (u, v).
    truth : array_like, shape (m, 2)
        Ground-truth pixels (u, v) (pass only the visible ones).
    size : int, optional
        Box side in pixels.

    Returns
    -------
    pairs : ndarray of int64, shape (min(n, m), 2)
        Rows ``(detected index, truth index)``, sorted by truth index. Every
        point of the smaller set is assigned, also at IoU 0.
    ious : ndarray of float64, shape (min(n, m),)
        IoU of each pair.

    Notes
    -----
    ``scipy.optimize.linear_sum_assignment`` on ``-IoU`` (optimal, unlike a
    greedy best-first match).
    """
    iou = iou_matrix(detected, truth, size)
    if iou.size == 0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.float64)
    rows, cols = linear_sum_assignment(-iou)
    order = np.argsort(cols, kind="stable")
    rows, cols = rows[order], cols[order]
    pairs = np.stack([rows, cols], axis=1).astype(np.int64)
    return pairs, iou[rows, cols].astype(np.float64)


def grasp_point_scores(
    detected_uv, truth_uv, size: int = BOX_SIZE, threshold: float = IOU_THRESHOLD
) -> dict:
    """Per-sample grasp-point scores (one row of Tables 2 and 3).

    Parameters
    ----------
    detected_uv : array_like, shape (n, 2)
        Detected grasp pixels (u, v); ``n`` may be 0.
    truth_uv : array_like, shape (m, 2)
        The *visible* ground-truth grasp pixels; ``m`` >= 1.
    size : int, optional
        Box side in pixels.
    threshold : float, optional
        IoU a point must exceed to count as found.

    Returns
    -------
    dict
        ``point_ious`` (list of m floats: IoU of the detected point assigned
        to each ground-truth point, 0 where none is), ``pairs`` (list of
        ``[detected index, truth index]``), ``mean_iou`` (mean of
        ``point_ious``), ``best_iou`` (max), ``one`` (bool, best > threshold),
        ``both`` (bool, every point above threshold; ``None`` unless m == 2).
    """
    truth = _points(truth_uv, "truth_uv")
    if truth.shape[0] == 0:
        raise ValueError("truth_uv must hold at least one visible ground-truth point")
    if not (isinstance(threshold, numbers.Real) and 0.0 <= float(threshold) < 1.0):
        raise ValueError(f"threshold must be a number in [0, 1), got {threshold!r}")
    pairs, ious = match_points(detected_uv, truth, size)
    point_ious = np.zeros(truth.shape[0], dtype=np.float64)
    point_ious[pairs[:, 1]] = ious
    found = point_ious > float(threshold)
    return {
        "point_ious": [float(x) for x in point_ious],
        "pairs": pairs.tolist(),
        "mean_iou": float(point_ious.mean()),
        "best_iou": float(point_ious.max()),
        "one": bool(found.any()),
        "both": bool(found.all()) if truth.shape[0] == 2 else None,
    }


def normalize_label(label) -> Optional[str]:
    """Key-part label of a detection, ``None`` for no detection.

    Parameters
    ----------
    label : str or None
        ``"neck_shirt"``, ``"neck_tshirt"``, ``"waist"``; ``None``, ``""`` or
        ``"none"`` mean no detection.

    Returns
    -------
    str or None
    """
    if label is None or label == "" or label == NONE:
        return None
    if not isinstance(label, str):
        raise TypeError(f"label must be a str or None, got {type(label).__name__}")
    if label not in KEYPART_LABELS:
        raise ValueError(f"label must be one of {KEYPART_LABELS} or None, got {label!r}")
    return label


def confusion_matrix(true_labels: Sequence[str], pred_labels: Sequence[Optional[str]]):
    """Table 1: key-part confusion matrix, counts and percent of each row.

    Parameters
    ----------
    true_labels : sequence of str
        True key part of each sample (``"neck_shirt"``, ``"neck_tshirt"``,
        ``"waist"``), or ``"none"`` for a frame with no key part to see (a
        textile, a hidden key part).
    pred_labels : sequence of str or None
        Recognised key part, ``None`` / ``"none"`` for no detection.

    Returns
    -------
    counts : dict
        ``counts[row][col]`` int, rows NS, NTS, W, none and columns NS, NTS, W, ND.
    percent : dict
        Same layout, ``100 * count / row total``; ``None`` in a row with no
        sample.
    """
    true_labels = list(true_labels)
    pred_labels = list(pred_labels)
    if len(true_labels) != len(pred_labels):
        raise ValueError(
            f"true_labels and pred_labels must have the same length, got {len(true_labels)} and {len(pred_labels)}"
        )
    counts = {row: {col: 0 for col in TABLE1_COLUMNS} for row in TABLE1_TRUTH_ROWS}
    for truth, pred in zip(true_labels, pred_labels):
        if truth == NONE:
            row = TABLE1_NONE_ROW
        else:
            t = normalize_label(truth)
            if t is None:
                raise ValueError(f"true_labels must hold key-part labels or 'none', got {truth!r}")
            row = ABBREVIATIONS[t]
        p = normalize_label(pred)
        counts[row][ABBREVIATIONS[p if p is not None else NONE]] += 1
    percent = {}
    for row, cells in counts.items():
        total = sum(cells.values())
        percent[row] = {col: (100.0 * n / total if total else None) for col, n in cells.items()}
    return counts, percent


def mask_iou(a, b) -> float:
    """Intersection over union of two (H, W) masks (pixel counts).

    Parameters
    ----------
    a, b : (H, W) array_like of bool
        E.g. the detector's garment mask and the dataset's ``NAME_mask.png``.

    Returns
    -------
    float
        ``|a & b| / |a | b|`` in [0, 1]; 1.0 when both are empty.

    Raises
    ------
    ValueError
        The masks are not 2-D or differ in shape.
    """
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.ndim != 2 or a.shape != b.shape:
        raise ValueError(f"masks must be 2-D of one shape, got {a.shape} and {b.shape}")
    union = int(np.count_nonzero(a | b))
    if union == 0:
        return 1.0
    return int(np.count_nonzero(a & b)) / union


def keypart_distance(xyz, region, truth) -> Optional[float]:
    """How far (metres) the detected key-part region lies from the labelled key part.

    The distance from the 3-D centroid of ``region``'s points to the nearest point of
    ``truth``: 0 up to the sampling when the centroid falls on the labelled part. A neck's
    label is its polygon (the opening and the band around it), so a detection on the band
    or in the opening is at about 0.

    Parameters
    ----------
    xyz : (H, W, 3) float array
        The organized cloud, metres (NaN where the sensor gave no depth).
    region : (H, W) array_like of bool
        The detected key part (``KeypartResult.mask``).
    truth : (H, W) array_like of bool
        The labelled key part (its polygon filled).

    Returns
    -------
    float or None
        Metres; None when either mask has no point with depth.

    Raises
    ------
    ValueError
        ``xyz`` is not (H, W, 3) or a mask is not (H, W).
    """
    xyz = np.asarray(xyz)
    if xyz.ndim != 3 or xyz.shape[2] != 3:
        raise ValueError(f"xyz must be (H, W, 3), got shape {xyz.shape}")
    masks = []
    for name, m in (("region", region), ("truth", truth)):
        m = np.asarray(m, bool)
        if m.shape != xyz.shape[:2]:
            raise ValueError(f"{name} must be (H, W) = {xyz.shape[:2]}, got shape {m.shape}")
        pts = xyz[m].astype(np.float64)
        masks.append(pts[np.isfinite(pts).all(axis=1)])
    det, lab = masks
    if len(det) == 0 or len(lab) == 0:
        return None
    centre = det.mean(axis=0)
    return float(np.sqrt(((lab - centre) ** 2).sum(axis=1).min()))


def aggregate_grasp_scores(records: Iterable[dict]):
    """Tables 2 and 3 per garment class from per-sample scores.

    Parameters
    ----------
    records : iterable of dict
        Each with ``"class"`` (``"shirt"``, ``"tshirt"``, ``"pants"``) and the
        keys of :func:`grasp_point_scores` (``point_ious``, ``best_iou``,
        ``one``, ``both``). Pass only the eligible samples (key part
        recognised correctly, at least one visible ground-truth point).

    Returns
    -------
    table2 : dict
        ``table2[garment] = {"mean_all": mean IoU over all points,
        "mean_best": mean best-point IoU}`` (IoU 0-1, ``None`` without samples).
    table3 : dict
        ``table3[garment] = {"one": %, "both": %}`` (``both`` over the samples
        with two visible ground-truth points; ``None`` without any).
    counts : dict
        ``counts[garment] = {"samples": .., "points": .., "both_samples": ..}``:
        how many samples / points each cell averages.
    """
    acc = {g: {"points": [], "best": [], "one": [], "both": []} for g in GARMENTS}
    for rec in records:
        garment = rec.get("class")
        if garment not in acc:
            raise ValueError(f"record class must be one of {GARMENTS}, got {garment!r}")
        a = acc[garment]
        a["points"].extend(float(x) for x in rec["point_ious"])
        a["best"].append(float(rec["best_iou"]))
        a["one"].append(bool(rec["one"]))
        if rec.get("both") is not None:
            a["both"].append(bool(rec["both"]))

    def mean(values, scale=1.0):
        return scale * float(np.mean(values)) if values else None

    table2, table3, counts = {}, {}, {}
    for g, a in acc.items():
        table2[g] = {"mean_all": mean(a["points"]), "mean_best": mean(a["best"])}
        table3[g] = {"one": mean(a["one"], 100.0), "both": mean(a["both"], 100.0)}
        counts[g] = {
            "samples": len(a["best"]),
            "points": len(a["points"]),
            "both_samples": len(a["both"]),
        }
    return table2, table3, counts
