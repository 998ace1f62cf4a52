"""``clothgrasp evaluate --dataset DIR``: the paper's Tables 1-3 on a labelled dataset.

Protocol (Martínez & Ruiz-del-Solar, arXiv 1706.06694, Tables 1-3):

* without ``--model``: a stratified split of the dataset by garment class,
  ``--train-split`` (default 0.6) for training the key-part detector's model (the paper's: its k-NN), the rest
  for testing, seeded by ``--seed``;
* with ``--model MODEL.npz`` or ``--model bundled`` (the package's model): no
  training, every sample of the dataset is a test sample (a labelled real set);
* every test sample goes through the full pipeline (``GraspDetector``),
  ``--jobs`` worker processes at a time; Table 1 is the key-part confusion
  matrix, Tables 2-3 score the grasp points (51 x 51 px box IoU, optimal
  matching) of the samples whose key part was recognised.

Writes the three tables to stdout (``ours / paper``), and on request the
evaluate JSON (``--json``), Markdown tables (``--markdown``) and the
confusion-matrix and worst-failure figures (``--figures DIR``).
"""

from __future__ import annotations

import functools
import glob
import importlib
import json
import os
import sys
import tempfile

from ..evaluation import figures, tables
from ..evaluation.protocol import PipelineDetectFn, evaluate, sample_truth, stratified_split
from ._common import add_config_arguments, config_from_args

HELP = "the paper's Tables 1-3 on a labelled dataset"


def register(p):
    p.add_argument(
        "--dataset",
        required=True,
        metavar="DIR",
        help="labelled dataset folder (NAME.pcd + NAME.json)",
    )
    p.add_argument(
        "--labels",
        dest="labels",
        default=None,
        metavar="DIR",
        help="folder of the NAME.json / NAME_mask.png labels (default: beside the frames)",
    )
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--model",
        metavar="MODEL.npz|bundled",
        help="evaluate this key-part model, or the bundled one, on every sample (no training)",
    )
    group.add_argument(
        "--train-split",
        type=float,
        default=None,
        metavar="F",
        help="train on a stratified fraction F of the dataset, test on the rest (default 0.6)",
    )
    p.add_argument(
        "--seed", type=int, default=0, metavar="S", help="seed of the train/test split (default 0)"
    )
    add_config_arguments(p, model=False)  # --model is exclusive with --train-split here
    p.add_argument(
        "--mask",
        choices=("auto", "dataset"),
        default="auto",
        help="garment foreground at test time: segment it (auto, default) or use NAME_mask.png",
    )
    p.add_argument(
        "--json",
        metavar="OUT.json",
        help="write the evaluate JSON (tables, counts, per-sample records)",
    )
    p.add_argument("--markdown", metavar="OUT.md", help="write the three tables as Markdown")
    p.add_argument(
        "--figures", metavar="DIR", help="write confusion.png and worst_failures.png into DIR"
    )
    p.add_argument(
        "--save-model", metavar="MODEL.npz", help="keep the model trained on the training part"
    )
    p.add_argument("--jobs", type=int, default=1, metavar="J", help="worker processes (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def _list_dataset(folder, labels=None):
    """(pcd paths, metas) of the samples in ``folder`` (labels in ``labels`` when given), by name."""
    if not os.path.isdir(folder):
        raise ValueError(f"{folder}: not a directory")
    if labels is not None and not os.path.isdir(labels):
        raise ValueError(f"{labels}: not a labels folder")

    paths, metas = [], []
    for pcd in sorted(glob.glob(os.path.join(folder, "*.pcd"))):
        jpath = os.path.splitext(pcd)[0] + ".json"
        if labels is not None:
            jpath = os.path.join(labels, os.path.basename(jpath))
        if not os.path.isfile(jpath):
            continue
        try:
            with open(jpath, "r", encoding="utf-8") as fh:
                meta = json.load(fh)
            sample_truth(meta)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{jpath}: {exc}") from None
        paths.append(pcd)
        metas.append(meta)
    if not paths:
        raise ValueError(f"{folder}: no samples (NAME.pcd + NAME.json) found")
    return paths, metas


class _LazySample:
    """A dataset sample that reads its PCD only when ``cloud`` / ``mask`` is used.

    Keeps at most one loaded sample alive (a training run over hundreds of
    frames must not hold them all in memory).
    """

    _cache: dict = {}

    def __init__(self, pcd_path, meta, loader):
        self.pcd_path = pcd_path
        self.name = os.path.splitext(os.path.basename(pcd_path))[0]
        self.meta = meta
        self._loader = loader

    def _sample(self):
        if self._cache.get("path") != self.pcd_path:
            self._cache.clear()
            self._cache["sample"] = self._loader(self.pcd_path)
            self._cache["path"] = self.pcd_path
        return self._cache["sample"]

    @property
    def cloud(self):
        return self._sample().cloud

    @property
    def mask(self):
        return getattr(self._sample(), "mask", None)

    @property
    def paths(self):
        """The sample's files (what the net trainer's cache is keyed by)."""
        return getattr(self._sample(), "paths", None)


def _write(path, text):
    parent = os.path.dirname(os.path.abspath(path))
    os.makedirs(parent, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)


def run(args) -> int:
    # imported here, not at the top: `clothgrasp --help` stays quick (the pipeline loads numba, OpenCV);
    # through sys.modules at call time, so test/test_evaluation_report.py can stand in for the stages

    dataset = importlib.import_module("clothgrasp_ros.io.dataset")
    keypart = importlib.import_module("clothgrasp_ros.perception.keypart.detector")

    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    fraction = 0.6 if args.train_split is None else args.train_split
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"--train-split must be in (0, 1), got {fraction}")
    bundled = args.model == "bundled"
    if args.model is not None and not bundled and not os.path.isfile(args.model):
        raise ValueError(f"{args.model}: model file not found")
    config = config_from_args(args)
    paths, metas = _list_dataset(args.dataset, args.labels)
    loader = dataset.load_sample
    if args.labels is not None:
        loader = functools.partial(dataset.load_sample, labels=args.labels)
    names = [os.path.splitext(os.path.basename(p))[0] for p in paths]
    by_name = dict(zip(names, zip(paths, metas)))
    progress = not args.quiet

    tmpdir = None
    try:
        if args.model:
            train_names, test_names = [], sorted(names)
            model_path = None if bundled else args.model  # None: the config's / bundled model
        else:
            classes = [sample_truth(m)["class"] for m in metas]
            train_names, test_names = stratified_split(names, classes, fraction, args.seed)
            if not train_names or not test_names:
                raise ValueError(
                    f"{args.dataset}: {len(names)} samples are too few to split at {fraction}"
                )
            train_samples = [
                _LazySample(by_name[n][0], by_name[n][1], loader) for n in train_names
            ]
            trainer = keypart.detector_trainer(config.keypart_detector)
            trained = trainer(
                train_samples, config, loader=loader, jobs=args.jobs, progress=progress
            )
            if args.save_model:
                model_path = args.save_model
                parent = os.path.dirname(os.path.abspath(model_path))
                os.makedirs(parent, exist_ok=True)
            else:
                tmpdir = tempfile.mkdtemp(prefix="clothgrasp-eval-")
                model_path = os.path.join(tmpdir, "model")  # the detector adds its suffix
            trained.save(model_path)
            if not os.path.isfile(model_path) and os.path.isfile(model_path + ".npz"):
                model_path += ".npz"

        detect_fn = PipelineDetectFn(model_path, config, use_dataset_mask=args.mask == "dataset")
        result = evaluate(
            [by_name[n][0] for n in test_names],
            detect_fn,
            jobs=args.jobs,
            progress=progress,
            loader=loader,
        )
        result["protocol"] = {
            "dataset": os.path.abspath(args.dataset),
            "model": "bundled"
            if bundled
            else (os.path.abspath(args.model) if args.model else None),
            "labels": os.path.abspath(args.labels) if args.labels else None,
            "train_split": None if args.model else fraction,
            "seed": None if args.model else args.seed,
            "mask": args.mask,
            "train_samples": len(train_names),
            "test_samples": len(test_names),
            "train_names": train_names,
        }

        if args.figures:
            os.makedirs(args.figures, exist_ok=True)
            figures.confusion_figure(result, os.path.join(args.figures, "confusion.png"))

            def arrays(rec):
                sample = loader(rec["path"])
                return figures.detection_arrays(sample.cloud, detect_fn.detect(sample))

            figures.worst_failures_figure(
                result["records"], arrays, os.path.join(args.figures, "worst_failures.png")
            )
    finally:
        if tmpdir is not None:
            for f in os.listdir(tmpdir):
                os.remove(os.path.join(tmpdir, f))
            os.rmdir(tmpdir)

    if args.json:
        _write(args.json, json.dumps(result, indent=1, allow_nan=False) + "\n")
    if args.markdown:
        _write(args.markdown, tables.render_markdown(result))
    sys.stdout.write(tables.render_text(result))
    for what, path in (
        ("JSON", args.json),
        ("Markdown", args.markdown),
        ("figures", args.figures),
    ):
        if path:
            print(f"wrote {what}: {path}", file=sys.stderr)
    return 0
