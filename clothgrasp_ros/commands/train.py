"""``clothgrasp train --dataset DIR [--labels LABELS] --out MODEL.npz``: fit the key-part k-NN model."""

from __future__ import annotations

import os
import sys

from ._common import add_config_arguments, check_at_least, config_from_args

HELP = "fit the key-part model from a labelled dataset"


def register(p):
    p.add_argument(
        "--dataset",
        required=True,
        metavar="DIR",
        help="labelled dataset folder (clothgrasp synth)",
    )
    p.add_argument(
        "--labels",
        metavar="LABELS",
        help="folder of the NAME.json (+ NAME_mask.png) labels, when not beside the frames "
        "(clothgrasp annotate --labels)",
    )
    p.add_argument("--out", required=True, metavar="MODEL.npz", help="model file to write")
    p.add_argument(
        "--base",
        metavar="MODEL.npz|bundled",
        help="add the dataset's regions to this model's (e.g. your own labelled frames to the "
        "bundled synthetic model) instead of starting empty",
    )
    p.add_argument(
        "--max-negatives",
        default=None,
        metavar="N|all",
        help="negative (no key part) regions kept per sample: a number or all "
        "(default 1, the bundled model's)",
    )
    add_config_arguments(p, model=False)
    p.add_argument("--jobs", type=int, default=1, metavar="J", help="worker processes (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def confusion_text(y_true, y_pred, labels) -> str:
    """A small text confusion matrix (rows: truth, columns: prediction), counts."""
    width = max(len(s) for s in labels) + 2
    lines = ["truth \\ predicted".ljust(width) + "".join(s.rjust(width) for s in labels)]
    for t in labels:
        row = [sum(1 for a, b in zip(y_true, y_pred) if a == t and b == p) for p in labels]
        lines.append(t.ljust(width) + "".join(str(v).rjust(width) for v in row))
    return "\n".join(lines)


def run(args) -> int:
    from ..io.dataset import list_samples
    from ..perception import labels as L
    from ..perception.keypart.paper.training import train_model

    check_at_least(args, jobs=1)
    config = config_from_args(args)
    names = list_samples(args.dataset, args.labels)
    samples = [os.path.join(args.dataset, name + ".pcd") for name in names]
    if not samples:
        where = args.labels or args.dataset
        raise ValueError(f"{where}: no samples (NAME.pcd + NAME.json) found")
    from ..perception.keypart.paper.model import bundled_model_path, check_model, load_model
    from ..perception.keypart.paper.training import MAX_NEGATIVES, extend_model

    max_neg = MAX_NEGATIVES
    if args.max_negatives is not None:
        if args.max_negatives == "all":
            max_neg = None
        else:
            try:
                max_neg = int(args.max_negatives)
            except ValueError:
                max_neg = -1
            if max_neg < 0:
                raise ValueError(
                    f"--max-negatives must be a number >= 0 or all, got {args.max_negatives!r}"
                )
    base = None
    if args.base is not None:
        path = bundled_model_path() if args.base == "bundled" else args.base
        if not os.path.isfile(path):
            raise ValueError(f"{path}: model file not found")
        base = load_model(path)
        check_model(base, config)
    model, X, y = train_model(
        samples,
        config,
        jobs=args.jobs,
        progress=not args.quiet,
        labels=args.labels,
        max_negatives=max_neg,
        require_keypart=base is None,
    )
    if base is not None:
        model, X, y = extend_model(base, X, y, config)
    out_dir = os.path.dirname(os.path.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    model.save(args.out)
    pred = model.leave_one_out()
    labels = [lab for lab in (*L.KEYPART_LABELS, L.NONE) if lab in set(y) | set(pred)]
    correct = sum(a == b for a, b in zip(y, pred))
    print(
        f"trained on {len(samples)} samples: {len(y)} regions "
        + ", ".join(f"{lab} {y.count(lab)}" for lab in labels)
    )
    print("training-set confusion matrix (leave-one-out k-NN, counts):")
    print(confusion_text(y, pred, labels))
    print(f"leave-one-out accuracy: {100.0 * correct / len(y):.1f}%")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0
