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
from typing import Callable, Optional, Sequence

import numpy as np
from tqdm import tqdm

from ..io.dataset import load_sample
from ..perception.keypart.paper.training import polygon_mask
from ..perception.pipeline import GraspDetector
from . import metrics
from .scoring import detection_dict, sample_truth, score_sample, summarize, worst_records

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


# --------------------------------------------------------------------------- running
_WORKER: dict = {}


def _default_loader(path):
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
        """The detect JSON of ``sample``, with ``garment_iou`` where it has a garment mask.

        ``garment_iou``: :func:`metrics.mask_iou` of the detection's garment
        (``Detection.garment``) with the sample's ``NAME_mask.png``.
        ``keypart_distance_m``: :func:`metrics.keypart_distance` of the detected key part
        from the labelled one, where both exist.
        """
        det = self.detect(sample)
        out = det.to_json_dict()
        mask = getattr(sample, "mask", None)
        if mask is not None:
            out["garment_iou"] = metrics.mask_iou(det.garment, mask)
        keypart = (getattr(sample, "meta", None) or {}).get("keypart") or {}
        polygon = keypart.get("polygon_uv") or []
        region = getattr(getattr(det, "keypart", None), "mask", None)
        if (
            out.get("label") is not None
            and region is not None
            and keypart.get("visible", True)
            and len(polygon) >= 3
        ):
            xyz = sample.cloud.xyz
            out["keypart_distance_m"] = metrics.keypart_distance(
                xyz, region, polygon_mask(polygon, xyz.shape[:2])
            )
        return out
