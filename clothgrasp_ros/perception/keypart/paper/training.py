"""Training examples of the key-part classifier from a labelled dataset.

The paper trains its k-NN on annotated key-part regions.  A detector,
however, never sees an annotated polygon: it sees the region an active
contour settled on around an entropy maximum.  So the examples here are made
the way detection makes them:

* positives: the region of the contour started at the centre of the
  annotated key part, and the region of every entropy candidate that falls
  on the key part (its region overlaps the annotation by at least
  ``POSITIVE_IOU``);
* more positives (necks): contours started ``JITTER_PX`` pixels from that
  centre in the four image directions (when the start lies on the key part);
* negatives (class ``none``): regions of candidates that do not touch the
  annotated key part (and the candidates of samples whose key part is hidden
  under a fold), at most ``max_negatives`` per sample, in candidate order
  (holes first, then the highest entropy): with every negative kept (~10 per
  sample against ~1.5 positives) the k = 10 vote says ``none`` for most key
  parts; 1 per sample did best on the development sets (seeds 100 and 101).

Candidates in between (touching the key part but overlapping it less) are
ambiguous and left out.
"""

from __future__ import annotations

import gc
from concurrent.futures import ProcessPoolExecutor
from typing import Iterable, List, Optional, Tuple

import cv2
import numpy as np
from tqdm import tqdm

from ....io.dataset import load_sample
from ... import labels as L
from ...config import GraspDetectorConfig
from ...pipeline import GraspDetector
from .classifier import KeypartClassifier

__all__ = ["polygon_mask", "seed_centre", "sample_examples", "train_model", "POSITIVE_IOU"]

#: Least IoU between a candidate's region and the annotated key part for a positive.
POSITIVE_IOU = 0.3
#: Offset (pixels) of the extra positive seeds around the annotated centre.
JITTER_PX = 0
#: Default cap on the negatives of one sample.
MAX_NEGATIVES = 1


def polygon_mask(polygon_uv, shape) -> np.ndarray:
    """(H, W) bool filled polygon given in pixel (u, v)."""
    mask = np.zeros(shape, np.uint8)
    pts = np.round(np.asarray(polygon_uv, np.float64)).astype(np.int32).reshape(-1, 1, 2)
    if len(pts) >= 3:
        cv2.fillPoly(mask, [pts], 1)
    return mask.astype(bool)


def seed_centre(poly) -> np.ndarray:
    """(2,) int (row, col): where a positive contour starts on a filled key-part polygon.

    The polygon's centroid (for a neck, its opening, where the hole candidate starts at
    detection); for a C-shaped part whose centroid lies off it, its nearest pixel.
    ``poly`` must have a pixel set.
    """
    rows, cols = np.nonzero(poly)
    centre = np.array([int(round(rows.mean())), int(round(cols.mean()))])
    if not poly[centre[0], centre[1]]:
        k = np.argmin((rows - centre[0]) ** 2 + (cols - centre[1]) ** 2)
        centre = np.array([rows[k], cols[k]])
    return centre


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else 0.0


def sample_examples(
    detector,
    sample,
    max_negatives: Optional[int] = MAX_NEGATIVES,
    jitter_px: int = JITTER_PX,
    use_dataset_mask: bool = False,
) -> Tuple[List[np.ndarray], List[str]]:
    """Descriptors and labels of one labelled sample (see the module docstring).

    ``max_negatives`` None keeps every negative; ``jitter_px`` 0 adds no
    jittered positive seed.
    """
    meta = sample.meta
    cloud = sample.cloud
    # The garment as detection sees it (segmented, openings left open), not the
    # dataset's NAME_mask.png (openings filled): the regions and their shape
    # features must be made the same way at training and at detection.
    prep = detector.prepare(cloud, sample.mask if use_dataset_mask else None)
    descs: List[np.ndarray] = []
    labels: List[str] = []
    if not prep.garment.any():
        return descs, labels
    keypart = meta.get("keypart") or {}
    label = keypart.get("label")
    visible = bool(keypart.get("visible", True)) and label in L.KEYPART_LABELS
    truth = (
        polygon_mask(keypart.get("polygon_uv", []), cloud.shape) & prep.garment
        if visible
        else None
    )
    if truth is not None and not truth.any():
        truth = None
    _, cands = detector.keypart_candidates(prep)
    starts = cands
    n_seeds = 0
    if truth is not None:
        # The centre of the annotated polygon (opening included: a neck's
        # centre is its opening, where the hole candidate starts at detection).
        poly = polygon_mask(keypart.get("polygon_uv", []), cloud.shape)
        centre = seed_centre(poly)
        seeds = [centre]
        H, W = truth.shape
        # Necks only: jittered waist seeds made every edge patch a "waist"
        # (development set: waist false positives on 55 % of the necks).
        jitter = jitter_px if label != L.WAIST else 0
        for dr, dc in ((jitter, 0), (-jitter, 0), (0, jitter), (0, -jitter)) if jitter else ():
            r, cc = centre[0] + dr, centre[1] + dc
            if 0 <= r < H and 0 <= cc < W and poly[r, cc]:
                seeds.append(np.array([r, cc]))
        n_seeds = len(seeds)
        starts = np.vstack([np.stack(seeds), cands])
    n_neg = 0
    for i, (_, region, desc) in enumerate(detector.describe_candidates(prep, starts)):
        if desc is None:
            continue
        if i < n_seeds:
            descs.append(desc)  # a contour started on the annotated key part
            labels.append(label)
        elif truth is None or not (region & truth).any():
            if max_negatives is not None and n_neg >= max_negatives:
                continue
            n_neg += 1
            descs.append(desc)
            labels.append(L.NONE)
        elif _iou(region, truth) >= POSITIVE_IOU:
            descs.append(desc)
            labels.append(label)
    return descs, labels


_WORKER = {}


def _worker_init(config_dict, options, labels=None):
    gc.freeze()  # a forked worker leaves the parent's objects (rclpy handles among them) to the parent
    _WORKER["detector"] = GraspDetector(GraspDetectorConfig(**config_dict))
    _WORKER["options"] = options
    _WORKER["labels"] = labels


def _worker_run(pcd_path):
    return sample_examples(
        _WORKER["detector"], load_sample(pcd_path, _WORKER.get("labels")), **_WORKER["options"]
    )


def train_model(
    samples: Iterable,
    config: Optional[GraspDetectorConfig] = None,
    jobs: int = 1,
    progress: bool = False,
    max_negatives: Optional[int] = MAX_NEGATIVES,
    jitter_px: int = JITTER_PX,
    labels=None,
    require_keypart: bool = True,
):
    """Fit a :class:`~clothgrasp_ros.perception.keypart.paper.classifier.KeypartClassifier`.

    Parameters
    ----------
    samples : iterable of Sample or of str
        Labelled samples (``clothgrasp_ros.io.dataset``) or the paths of their
        PCD files (read one at a time; with ``jobs > 1`` each worker reads its own).
    config : GraspDetectorConfig, optional
    jobs : int
        Worker processes.
    progress : bool
        Show a progress bar on stderr.
    max_negatives, jitter_px
        See :func:`sample_examples`.
    labels : path, optional
        Folder of the samples' ``NAME.json`` / ``NAME_mask.png`` when not beside
        their PCD files (``load_sample(path, labels)``).
    require_keypart : bool
        Refuse a dataset that gives no key-part region (False: its regions are
        to be added to another model's, :func:`extend_model`).

    Returns
    -------
    (KeypartClassifier, X (N, 308) float64, y list of str)
    """
    config = config or GraspDetectorConfig()
    options = {"max_negatives": max_negatives, "jitter_px": int(jitter_px)}
    samples = list(samples)
    X: List[np.ndarray] = []
    y: List[str] = []
    bar = None
    if progress:
        bar = tqdm(total=len(samples), desc="train", unit="sample")
    if jobs > 1:
        paths = [s if isinstance(s, str) else s.pcd_path for s in samples]
        if any(p is None for p in paths):
            raise ValueError("train_model with jobs > 1 needs samples read from files")
        with ProcessPoolExecutor(
            jobs, initializer=_worker_init, initargs=(config.to_dict(), options, labels)
        ) as pool:
            for d, lab in pool.map(_worker_run, paths, chunksize=2):
                X.extend(d)
                y.extend(lab)
                if bar:
                    bar.update()
    else:
        detector = GraspDetector(config)
        for s in samples:
            d, lab = sample_examples(
                detector, load_sample(s, labels) if isinstance(s, str) else s, **options
            )
            X.extend(d)
            y.extend(lab)
            if bar:
                bar.update()
    if bar:
        bar.close()
    if not X:
        raise ValueError("the dataset gave no training region (no garment found in any sample)")
    present = set(y) - {L.NONE}
    if not present and require_keypart:
        raise ValueError(
            "the dataset gave no key-part region: check the samples' keypart polygons"
        )
    Xa = np.vstack(X).astype(np.float64)
    model = KeypartClassifier(k=config.knn_k, meta={"config": config.to_dict()})
    model.fit(Xa, y)
    return model, Xa, y


def extend_model(base, X, y, config: Optional[GraspDetectorConfig] = None):
    """A model holding ``base``'s training regions and the new ones ``X``, ``y``.

    The k-NN model is its training descriptors, so adding a robot's own
    labelled frames to the bundled synthetic model is a concatenation.

    Parameters
    ----------
    base : KeypartClassifier
        A fitted model (e.g. the bundled one).
    X : (N, D) float ndarray
        New descriptors, of ``base``'s length D.
    y : sequence of N str
    config : GraspDetectorConfig, optional
        Written to the new model's ``meta``; default ``base``'s.

    Returns
    -------
    (KeypartClassifier, X (N_base + N, D) float64, y list of str)

    Raises
    ------
    ValueError
        ``base`` is not fitted, or ``X`` has another descriptor length.
    """
    if not base.is_fitted:
        raise ValueError("base model is not fitted")
    X = np.asarray(X, np.float64)
    if X.size and (X.ndim != 2 or X.shape[1] != base.n_features):
        raise ValueError(
            f"X must have {base.n_features} columns like the base model, got shape {X.shape}"
        )
    base_X, base_y = base.training_set()
    Xa = np.vstack([base_X, X.reshape(-1, base.n_features)])
    ya = base_y + [str(v) for v in y]
    meta = dict(base.meta)
    if config is not None:
        meta["config"] = config.to_dict()
    meta["extended"] = {"base_regions": len(base_y), "added_regions": len(y)}
    model = KeypartClassifier(k=base.k, meta=meta)
    model.fit(Xa, ya)
    return model, Xa, ya
