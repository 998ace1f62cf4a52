"""The paper's evaluation protocol: split, run a detector, score, aggregate.

Martínez & Ruiz-del-Solar (arXiv 1706.06694) train the key-part k-NN on 60 %
of the labelled images and test on the other 40 % (Table 1); Tables 2 and 3
score the grasp points of the test images whose key part was recognised.

The detector is any callable ``detect_fn(sample) -> dict`` returning the
fields of ``clothgrasp detect --json`` (``docs/design.md``): ``label`` (str or None),
``contour_uv`` and ``grasp_points`` (``[{"uv": [u, v], "xyz": .., "normal":
..}, ..]``); an object with ``to_json_dict()`` (the pipeline's
``Detection``) is accepted too. With ``jobs > 1`` the callable is pickled
once into each worker process, so build heavy state lazily inside it (see
:class:`PipelineDetectFn`, which builds one ``GraspDetector`` per process).
"""

from __future__ import annotations

import gc
import numbers
import os
import pickle
from concurrent.futures import ProcessPoolExecutor
from typing import Callable, Iterable, Optional, Sequence

import numpy as np

from ..perception.labels import GARMENT_OF_LABEL, KEYPART_LABELS, LABEL_OF_GARMENT
from . import metrics
from .paper import paper_values

__all__ = [
    "stratified_split",
    "sample_truth",
    "detection_dict",
    "score_sample",
    "summarize",
    "evaluate",
    "worst_records",
    "PipelineDetectFn",
]


# --------------------------------------------------------------------------- split
def stratified_split(
    names: Sequence[str], classes: Sequence[str], train_fraction: float = 0.6, seed: int = 0
):
    """Deterministic stratified train / test split.

    Parameters
    ----------
    names : sequence of str
        Unique sample names.
    classes : sequence of str
        Class of each sample (any hashable label, e.g. the garment class).
    train_fraction : float, optional
        Share of each class that goes to the training part, in [0, 1]
        (paper: 0.6). Each class contributes ``floor(f * n + 0.5)`` samples.
    seed : int, optional
        Seed of the permutation.

    Returns
    -------
    train, test : list of str
        Sorted names. The result depends only on the set of (name, class)
        pairs, the fraction and the seed -- not on the input order.
    """
    names = list(names)
    classes = list(classes)
    if len(names) != len(classes):
        raise ValueError(
            f"names and classes must have the same length, got {len(names)} and {len(classes)}"
        )
    if len(set(names)) != len(names):
        raise ValueError("names must be unique")
    if isinstance(train_fraction, bool) or not isinstance(train_fraction, numbers.Real):
        raise TypeError(f"train_fraction must be a number, got {type(train_fraction).__name__}")
    if not 0.0 <= float(train_fraction) <= 1.0:
        raise ValueError(f"train_fraction must be in [0, 1], got {train_fraction}")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    by_class: dict = {}
    for name, cls in zip(names, classes):
        by_class.setdefault(cls, []).append(name)
    rng = np.random.default_rng(int(seed))
    train, test = [], []
    for cls in sorted(by_class, key=str):
        members = sorted(by_class[cls])
        order = rng.permutation(len(members))
        n_train = int(np.floor(float(train_fraction) * len(members) + 0.5))
        train.extend(members[i] for i in order[:n_train])
        test.extend(members[i] for i in order[n_train:])
    return sorted(train), sorted(test)


# --------------------------------------------------------------------------- truth / detection
def sample_truth(meta: dict) -> dict:
    """Ground truth of one sample from its JSON meta (INTERFACES.md, "Synthetic data").

    Parameters
    ----------
    meta : dict
        ``{"class": .., "keypart": {"label": .., "visible": ..},
        "grasp_points": [{"uv": [u, v], "visible": bool}, ..], ..}``.

    Returns
    -------
    dict
        ``class`` (garment), ``label`` (key part), ``keypart_visible`` (bool,
        default True), ``gt_uv`` (list of the visible ground-truth (u, v)),
        ``gt_visible`` (list of bool, one per ground-truth point),
        ``polygon_uv`` (the true key-part polygon, may be empty).
    """
    if not isinstance(meta, dict):
        raise TypeError(f"meta must be a dict, got {type(meta).__name__}")
    garment = meta.get("class")
    keypart = meta.get("keypart") or {}
    label = keypart.get("label", LABEL_OF_GARMENT.get(garment))
    if label not in KEYPART_LABELS:
        raise ValueError(f"meta keypart label must be one of {KEYPART_LABELS}, got {label!r}")
    if garment is None:
        garment = GARMENT_OF_LABEL[label]
    if garment not in metrics.GARMENTS:
        raise ValueError(f"meta class must be one of {metrics.GARMENTS}, got {garment!r}")
    points = meta.get("grasp_points") or []
    gt_uv, gt_visible = [], []
    for i, gp in enumerate(points):
        uv = gp.get("uv")
        if uv is None or len(uv) != 2:
            raise ValueError(f"meta grasp_points[{i}].uv must be [u, v], got {uv!r}")
        visible = bool(gp.get("visible", True))
        gt_visible.append(visible)
        if visible:
            gt_uv.append([float(uv[0]), float(uv[1])])
    return {
        "class": garment,
        "label": label,
        "keypart_visible": bool(keypart.get("visible", True)),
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
        ``contour_uv`` (list of (u, v)), ``grasp_points`` (as given).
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
    return {
        "label": label,
        "grasp_uv": grasp_uv,
        "contour_uv": [[float(p[0]), float(p[1])] for p in contour],
        "grasp_points": grasp_points,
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
        The keys of :func:`sample_truth` plus ``pred_label``, ``correct``,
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
    rec["correct"] = det["label"] == truth["label"]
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
        ``table1`` (percent), ``table2`` (IoU 0-1), ``table3`` (percent),
        ``counts``, ``paper`` (the published values, ``None`` where unknown),
        ``parameters`` and optionally ``records``.
    """
    records = list(records)
    t1_records = [r for r in records if r["keypart_visible"]]
    t1_counts, table1 = metrics.confusion_matrix(
        [r["label"] for r in t1_records], [r["pred_label"] for r in t1_records]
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
        "keypart_hidden": sum(1 for r in records if not r["keypart_visible"]),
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
        "paper": paper_values(),
        "parameters": {"box_size": int(size), "iou_threshold": float(threshold)},
    }
    if keep_records:
        out["records"] = records
    return out


def worst_records(records: Iterable[dict], n: int = 5) -> list:
    """The ``n`` samples with the lowest mean grasp-point IoU.

    Only samples with a visible key part and a visible ground-truth point
    are ranked (whether or not their key part was recognised: a wrong label
    usually explains a low IoU); ties go by name.
    """
    scored = [r for r in records if "mean_iou" in r and r.get("keypart_visible", True)]
    scored.sort(key=lambda r: (r["mean_iou"], r["best_iou"], str(r.get("name", ""))))
    return scored[: max(0, int(n))]


# --------------------------------------------------------------------------- running
_WORKER: dict = {}


def _default_loader(path):
    try:
        from ..io.dataset import load_sample
    except ImportError as exc:  # pragma: no cover - until io.dataset lands
        raise ImportError(
            f"clothgrasp_ros.io.dataset.load_sample is needed to load {path}: {exc}"
        ) from exc
    return load_sample(path)


def _init_worker(detect_fn, loader):
    gc.freeze()  # a forked worker leaves the parent's objects (rclpy handles among them) to the parent
    _WORKER["detect_fn"] = detect_fn
    _WORKER["loader"] = loader


def _run_one(item, detect_fn=None, loader=None, on_error="raise"):
    """Load (if a path) and detect one sample -> (name, path, meta, detection dict or error)."""
    detect_fn = detect_fn if detect_fn is not None else _WORKER["detect_fn"]
    loader = loader if loader is not None else _WORKER.get("loader") or _default_loader
    path = None
    if isinstance(item, (str, os.PathLike)):
        path = os.fspath(item)
        sample = loader(path)
    else:
        sample = item
    name = getattr(sample, "name", None) or (
        os.path.splitext(os.path.basename(path))[0] if path else None
    )
    meta = sample.meta
    try:
        return name, path, meta, detection_dict(detect_fn(sample)), None
    except Exception as exc:  # noqa: BLE001 - recorded or re-raised below
        if on_error == "raise":
            raise
        return name, path, meta, None, f"{type(exc).__name__}: {exc}"


def _run_one_worker(args):
    item, on_error = args
    return _run_one(item, on_error=on_error)


def evaluate(
    samples,
    detect_fn: Callable,
    *,
    jobs: int = 1,
    size: int = metrics.BOX_SIZE,
    threshold: float = metrics.IOU_THRESHOLD,
    progress: bool = False,
    keep_records: bool = True,
    loader: Optional[Callable] = None,
    on_error: str = "raise",
) -> dict:
    """Run a detector over labelled samples and compute Tables 1-3.

    Parameters
    ----------
    samples : iterable
        Test samples: objects with ``.name``, ``.meta`` (dict) and whatever
        ``detect_fn`` reads (``.cloud``), or paths of ``NAME.pcd`` files that
        ``loader`` turns into such objects (cheaper to send to workers).
    detect_fn : callable
        ``detect_fn(sample) -> dict`` with the detect-JSON fields, or a
        ``Detection`` with ``to_json_dict()``. Must be picklable when
        ``jobs > 1`` (it is sent once to each worker process).
    jobs : int, optional
        Worker processes (1: run in this process).
    size, threshold
        Box side in pixels and IoU threshold (paper: 51, 0.5).
    progress : bool, optional
        Show a tqdm progress bar on stderr.
    keep_records : bool, optional
        Keep the per-sample records under ``"records"``.
    loader : callable, optional
        ``loader(path) -> sample``; default ``clothgrasp_ros.io.dataset.load_sample``.
        Must be picklable when ``jobs > 1``.
    on_error : {"raise", "record"}, optional
        What a detector exception does: propagate, or be recorded under the
        sample's ``error`` key and count as no detection.

    Returns
    -------
    dict
        See :func:`summarize`; records keep the input order and carry
        ``name`` and ``path``.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, numbers.Integral) or jobs < 1:
        raise ValueError(f"jobs must be a positive int, got {jobs!r}")
    if on_error not in ("raise", "record"):
        raise ValueError(f"on_error must be 'raise' or 'record', got {on_error!r}")
    if not callable(detect_fn):
        raise TypeError(f"detect_fn must be callable, got {type(detect_fn).__name__}")
    items = list(samples)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(items), desc="evaluate", unit="sample", dynamic_ncols=True)
    results = []
    try:
        if jobs == 1 or len(items) <= 1:
            for item in items:
                results.append(_run_one(item, detect_fn, loader or _default_loader, on_error))
                if bar is not None:
                    bar.update(1)
        else:
            for name, obj in (("detect_fn", detect_fn), ("loader", loader)):
                try:
                    pickle.dumps(obj)
                except Exception as exc:  # noqa: BLE001
                    raise TypeError(f"{name} must be picklable for jobs > 1: {exc}") from exc
            with ProcessPoolExecutor(
                max_workers=int(jobs), initializer=_init_worker, initargs=(detect_fn, loader)
            ) as pool:
                for res in pool.map(
                    _run_one_worker, [(item, on_error) for item in items], chunksize=1
                ):
                    results.append(res)
                    if bar is not None:
                        bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    records = []
    for name, path, meta, det, error in results:
        if error is not None:
            rec = score_sample(meta, {"label": None, "grasp_points": []}, size, threshold)
            rec["error"] = error
        else:
            rec = score_sample(meta, det, size, threshold)
        rec["name"] = name
        rec["path"] = path
        records.append(rec)
    return summarize(records, size, threshold, keep_records)


class PipelineDetectFn:
    """Picklable ``detect_fn`` around the pipeline's ``GraspDetector``.

    Holds only a model path and a config; the detector is built on the first
    call in each process (so ``--jobs`` workers build it once each) and is
    never pickled.

    Parameters
    ----------
    model_path : str or os.PathLike or None
        Key-part model file (``KeypartClassifier.save``), handed to
        ``GraspDetector(config, model=model_path)``; ``None`` uses the
        config's / bundled model.
    config : GraspDetectorConfig, optional
        Passed to ``GraspDetector`` as is (must be picklable for jobs > 1).
    use_dataset_mask : bool, optional
        Hand the sample's ``mask`` (``NAME_mask.png``) to ``detect`` instead
        of letting the pipeline segment the garment.
    """

    def __init__(self, model_path=None, config=None, use_dataset_mask: bool = False):
        self.model_path = None if model_path is None else os.fspath(model_path)
        self.config = config
        self.use_dataset_mask = bool(use_dataset_mask)
        self._detector = None

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_detector"] = None
        return state

    def detector(self):
        """The process's ``GraspDetector`` (built on first use)."""
        if self._detector is None:
            from ..perception.pipeline import GraspDetector

            if self.model_path is None:
                self._detector = GraspDetector(self.config)
            else:
                self._detector = GraspDetector(self.config, model=self.model_path)
        return self._detector

    def detect(self, sample):
        """The pipeline's ``Detection`` of ``sample.cloud``."""
        mask = getattr(sample, "mask", None) if self.use_dataset_mask else None
        if self.use_dataset_mask and mask is None:
            raise ValueError(
                f"{getattr(sample, 'name', '?')}: no garment mask (needed by --mask dataset)"
            )
        if mask is None:
            return self.detector().detect(sample.cloud)
        return self.detector().detect(sample.cloud, garment_mask=mask)

    def __call__(self, sample) -> dict:
        return self.detect(sample).to_json_dict()
