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

from ... import labels as L
from ..._threads import one_blas_thread
from ...config import GraspDetectorConfig
from ...scene.prepare import prepare_cloud
from .classifier import KeypartClassifier
from .detector import PaperDetector
from .model import bundled_model_path, check_model, load_model

__all__ = [
    "polygon_mask",
    "seed_centre",
    "sample_examples",
    "train_model",
    "extend_model",
    "train_detector_model",
    "TrainedModel",
    "confusion_text",
    "POSITIVE_IOU",
    "MAX_NEGATIVES",
]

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
    paper: Optional[PaperDetector] = None,
) -> Tuple[List[np.ndarray], List[str]]:
    """Descriptors and labels of one labelled sample (see the module docstring).

    ``detector``: a :class:`~clothgrasp_ros.perception.pipeline.GraspDetector`
    or :class:`SceneStages`, whose ``prepare`` makes the frame (no key-part model is used);
    ``sample``: an object with ``cloud``, ``meta`` (the sample JSON) and
    ``mask`` (``clothgrasp_ros.io.dataset.Sample``).  ``max_negatives`` None
    keeps every negative; ``jitter_px`` 0 adds no jittered positive seed.
    ``paper``: whose :meth:`~.detector.PaperDetector.candidates` and
    :meth:`~.detector.PaperDetector.describe` make the regions (default: a
    :class:`~.detector.PaperDetector` of ``detector.config``).
    """
    meta = sample.meta
    cloud = sample.cloud
    # The garment as detection sees it (segmented, openings left open), not the
    # dataset's NAME_mask.png (openings filled): the regions and their shape
    # features must be made the same way at training and at detection.
    prep = detector.prepare(cloud, sample.mask if use_dataset_mask else None)
    paper = paper if paper is not None else PaperDetector(detector.config)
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
    openings = paper.opening_map(prep) if paper.needs_openings() else None
    cands = paper.candidates(prep, openings).rc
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
    for i, (_, region, desc) in enumerate(paper.describe(prep, starts, openings)):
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


class SceneStages:
    """What training needs of a :class:`~clothgrasp_ros.perception.pipeline.GraspDetector`: its
    config and its scene stages (:meth:`prepare`, serially; the same frame as the pipeline's)."""

    def __init__(self, config: GraspDetectorConfig):
        self.config = config

    @one_blas_thread
    def prepare(self, cloud, garment_mask=None):
        """:func:`~clothgrasp_ros.perception.scene.prepare.prepare_cloud` of ``cloud``."""
        return prepare_cloud(self.config, cloud, garment_mask)


_WORKER = {}


def _worker_init(config_dict, options, loader):
    gc.freeze()  # a forked worker leaves the parent's objects (rclpy handles among them) to the parent
    _WORKER["detector"] = SceneStages(GraspDetectorConfig(**config_dict))
    _WORKER["options"] = options
    _WORKER["loader"] = loader


def _worker_run(pcd_path):
    return sample_examples(_WORKER["detector"], _WORKER["loader"](pcd_path), **_WORKER["options"])


def train_model(
    samples: Iterable,
    config: Optional[GraspDetectorConfig] = None,
    jobs: int = 1,
    progress: bool = False,
    max_negatives: Optional[int] = MAX_NEGATIVES,
    jitter_px: int = JITTER_PX,
    loader=None,
    require_keypart: bool = True,
):
    """Fit a :class:`~clothgrasp_ros.perception.keypart.paper.classifier.KeypartClassifier`.

    Parameters
    ----------
    samples : iterable of Sample or of str
        Labelled samples (``clothgrasp_ros.io.dataset.Sample``) or the paths of
        their PCD files, read one at a time by ``loader`` (with ``jobs > 1``
        each worker reads its own).
    config : GraspDetectorConfig, optional
    jobs : int
        Worker processes.
    progress : bool
        Show a progress bar on stderr.
    max_negatives, jitter_px
        See :func:`sample_examples`.
    loader : callable, optional
        ``loader(path) -> Sample`` for the samples given as paths (picklable
        with ``jobs > 1``: e.g. ``functools.partial(clothgrasp_ros.io.dataset.load_sample,
        labels=LABELS)``).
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
    if loader is None and any(isinstance(s, str) for s in samples):
        raise ValueError("train_model: samples given as paths need a loader (path -> Sample)")
    X: List[np.ndarray] = []
    y: List[str] = []
    bar = None
    if progress:
        bar = tqdm(total=len(samples), desc="train", unit="sample")
    if jobs > 1:
        paths = [s if isinstance(s, str) else s.pcd_path for s in samples]
        if any(p is None for p in paths) or loader is None:
            raise ValueError("train_model with jobs > 1 needs samples read from files by a loader")
        with ProcessPoolExecutor(
            jobs, initializer=_worker_init, initargs=(config.to_dict(), options, loader)
        ) as pool:
            for d, lab in pool.map(_worker_run, paths, chunksize=2):
                X.extend(d)
                y.extend(lab)
                if bar:
                    bar.update()
    else:
        detector = SceneStages(config)
        for s in samples:
            d, lab = sample_examples(detector, loader(s) if isinstance(s, str) else s, **options)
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


def confusion_text(y_true, y_pred, labels) -> str:
    """A small text confusion matrix (rows: truth, columns: prediction), counts."""
    width = max(len(s) for s in labels) + 2
    lines = ["truth \\ predicted".ljust(width) + "".join(s.rjust(width) for s in labels)]
    for t in labels:
        row = [sum(1 for a, b in zip(y_true, y_pred) if a == t and b == p) for p in labels]
        lines.append(t.ljust(width) + "".join(str(v).rjust(width) for v in row))
    return "\n".join(lines)


class TrainedModel:
    """A k-NN model fitted by :func:`train_detector_model`: what ``clothgrasp train`` saves.

    Attributes
    ----------
    model : KeypartClassifier
    X : (N, D) float64
        Its training descriptors.
    y : list of N str
        Their labels.
    n_samples : int
        How many samples the new regions came from.
    """

    def __init__(self, model: KeypartClassifier, X, y, n_samples: int):
        self.model, self.X, self.y, self.n_samples = model, X, y, int(n_samples)

    def save(self, path) -> None:
        """Write the model file (``.npz``)."""
        self.model.save(path)

    def summary(self) -> str:
        """Regions per label, the training set's leave-one-out confusion matrix and accuracy."""
        y = self.y
        pred = self.model.leave_one_out()
        labels = [lab for lab in (*L.KEYPART_LABELS, L.NONE) if lab in set(y) | set(pred)]
        correct = sum(a == b for a, b in zip(y, pred))
        return "\n".join(
            [
                f"trained on {self.n_samples} samples: {len(y)} regions "
                + ", ".join(f"{lab} {y.count(lab)}" for lab in labels),
                "training-set confusion matrix (leave-one-out k-NN, counts):",
                confusion_text(y, pred, labels),
                f"leave-one-out accuracy: {100.0 * correct / len(y):.1f}%",
            ]
        )


def train_detector_model(
    samples,
    config: Optional[GraspDetectorConfig] = None,
    *,
    loader=None,
    base=None,
    jobs: int = 1,
    progress: bool = False,
    max_negatives: Optional[int] = MAX_NEGATIVES,
) -> TrainedModel:
    """:func:`train_model`, its regions added to ``base``'s when given (:func:`extend_model`).

    Parameters
    ----------
    samples, config, loader, jobs, progress, max_negatives
        See :func:`train_model`.
    base : KeypartClassifier or str or path or None
        A model, a model file, or ``"bundled"`` (the bundled model).

    Raises
    ------
    ValueError
        ``base`` is not a model trained with ``config``'s descriptor (naming the file).
    """
    config = config or GraspDetectorConfig()
    samples = list(samples)
    if base is not None and not isinstance(base, KeypartClassifier):
        base = load_model(bundled_model_path() if base == "bundled" else base)
    if base is not None:
        check_model(base, config)
    model, X, y = train_model(
        samples,
        config,
        jobs=jobs,
        progress=progress,
        loader=loader,
        max_negatives=max_negatives,
        require_keypart=base is None,
    )
    if base is not None:
        model, X, y = extend_model(base, X, y, config)
    return TrainedModel(model, X, y, len(samples))
