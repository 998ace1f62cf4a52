"""``clothgrasp train --dataset DIR [--labels LABELS] --out MODEL``: fit the key-part detector's model.

The detector is the config's ``keypart_detector`` (``--detector`` overrides
it); its trainer (:func:`~clothgrasp_ros.perception.keypart.detector.detector_trainer`)
fits the model (``paper``: the k-NN regions of
:mod:`clothgrasp_ros.perception.keypart.paper.training`).
"""

from __future__ import annotations

import dataclasses
import functools
import os
import sys

from ..io.dataset import list_samples, load_sample
from ..perception.keypart.detector import detector_trainer
from ._common import add_config_arguments, check_at_least, config_from_args

HELP = "fit the key-part model from a labelled dataset"


def register(p):
    p.add_argument(
        "--dataset",
        required=True,
        action="append",
        metavar="DIR",
        help="labelled dataset folder (clothgrasp synth); repeat it to train on several "
        "(e.g. procedural and physics scenes)",
    )
    p.add_argument(
        "--labels",
        metavar="LABELS",
        help="folder of the NAME.json (+ NAME_mask.png) labels of the first --dataset, when "
        "not beside its frames (clothgrasp annotate --labels); e.g. your labelled frames "
        "first, then a synthetic dataset to keep what the base learnt from it",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="MODEL",
        help="model file to write (paper: .npz, net: .onnx)",
    )
    p.add_argument(
        "--detector",
        metavar="NAME",
        help="key-part detector whose model is trained (default: the config's "
        "keypart_detector, paper)",
    )
    p.add_argument(
        "--base",
        metavar="MODEL|bundled",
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
    p.add_argument(
        "--epochs",
        type=int,
        default=None,
        metavar="N",
        help="training epochs (net; default 30, more for a net from scratch on fewer than "
        "534 samples: at least 16,000 examples)",
    )
    p.add_argument(
        "--lr",
        type=float,
        default=None,
        metavar="LR",
        help="net: Adam's learning rate, cosine-decayed over the epochs (default 3e-3 from "
        "scratch, 1e-3 with --base: a fine-tuning keeps what the base learnt)",
    )
    p.add_argument(
        "--channels",
        default=None,
        metavar="NAMES",
        help="net: comma-separated input channels (default all: height,nx,ny,nz,dr,dg,db,outline)",
    )
    p.add_argument(
        "--widths",
        default=None,
        metavar="W0,W1,W2,W3",
        help="net from scratch: the U-Net's channels at full, 1/2, 1/4 and 1/8 resolution "
        "(default 8,16,32,64, the bundled net's; W0 0: no full-resolution level, the input's "
        "2 x 2 blocks as channels at 1/2; a fine-tuning keeps its base's)",
    )
    p.add_argument(
        "--garment-head",
        action="store_true",
        help="net from scratch: a second output, the whole garment's class (textile, shirt, "
        "t-shirt, pants), learnt from the samples' class; read as net_garment_head says "
        "(a fine-tuning keeps its base's)",
    )
    p.add_argument(
        "--own-share",
        type=float,
        default=None,
        metavar="S",
        help="net: share of each epoch's examples taken from the first --dataset (your "
        "labelled frames, repeated) when other datasets follow it (e.g. 0.5: your 20 frames "
        "weigh as much as 200 synthetic scenes; default: every sample once an epoch)",
    )
    p.add_argument(
        "--weight-power",
        type=float,
        default=None,
        metavar="P",
        help="net: the loss's class weights, each class's pixel share to the power -P "
        "(default 0.5, the bundled net's; 0: unweighted)",
    )
    p.add_argument(
        "--train-layers",
        choices=("all", "decoder", "head"),
        default=None,
        help="net with --base: what the fine-tuning learns (default all; decoder: the "
        "levels up and the outputs, the base's encoder kept; head: the outputs alone)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        metavar="S",
        help="training seed (net; default 0): same seed, same samples, same net",
    )
    p.add_argument(
        "--seeds",
        default=None,
        metavar="S0,S1,...",
        help="net: one net trained per seed, combined into one file whose answer is the mean "
        "of their probabilities (the bundled net: 0,1; one forward pass per seed)",
    )
    p.add_argument(
        "--teacher",
        default=None,
        metavar="NET|bundled",
        help="net from scratch: also learn this net's per-pixel answers (distillation: e.g. "
        "one net of the bundled two-net mean's accuracy at half its cost); its channels, "
        "resolution, normalisation and garment head are kept",
    )
    p.add_argument(
        "--distill-weight",
        type=float,
        default=None,
        metavar="A",
        help="net with --teacher: the teacher's share of the loss, the labels' 1 - A "
        "(default 0.5)",
    )
    add_config_arguments(p, model=False)
    p.add_argument("--jobs", type=int, default=1, metavar="J", help="worker processes (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _load(labels_of: dict, path):
    """The sample at ``path``, its labels from ``labels_of[path]`` when there (picklable)."""
    return load_sample(path, labels=labels_of.get(path))


def _widths(text: str, base) -> tuple:
    """``--widths``: four integers (W0 0: no full-resolution level, the others positive),
    refused with ``--base`` (its architecture is kept)."""
    try:
        widths = tuple(int(v) for v in text.split(","))
    except ValueError:
        widths = ()
    if len(widths) != 4 or widths[0] < 0 or min(widths[1:]) < 1:
        raise ValueError(
            f"--widths must be four integers W0,W1,W2,W3 (W0 >= 0, the others >= 1), got {text!r}"
        )
    if base is not None:
        raise ValueError("--widths: a fine-tuning keeps its --base net's widths")
    return widths


def _existing(path: str, what: str) -> str:
    """``--base`` or ``--teacher``: ``bundled`` or a file that exists."""
    if path != "bundled" and not os.path.isfile(path):
        raise ValueError(f"{path}: {what} file not found")
    return path


#: Fewer samples than this, trained from scratch into a net, get a note that fine-tuning
#: (``--base bundled``) is what a few labelled frames are for.
FEW_SAMPLES = 200


def _seeds(args, detector: str):
    """``--seeds``: two or more distinct integers, for the net only and not beside ``--seed``."""
    if args.seeds is None:
        return None
    try:
        seeds = [int(v) for v in args.seeds.split(",")]
    except ValueError:
        seeds = []
    if len(seeds) < 2 or len(set(seeds)) != len(seeds):
        raise ValueError(
            f"--seeds must be two or more distinct integers S0,S1,..., got {args.seeds!r}"
        )
    if args.seed is not None:
        raise ValueError("--seeds and --seed: give one of them")
    if detector != "net":
        raise ValueError(f"--seeds: keypart_detector {detector!r} trains one model (net only)")
    return seeds


def run(args) -> int:
    check_at_least(args, jobs=1)
    config = config_from_args(args)
    if args.detector is not None:
        config = dataclasses.replace(config, keypart_detector=args.detector)
    trainer = detector_trainer(config.keypart_detector)
    samples, labels_of, first = [], {}, 0
    for i, folder in enumerate(args.dataset):
        labels = args.labels if i == 0 else None  # --labels labels the first --dataset
        names = list_samples(folder, labels)
        if not names:
            where = labels or folder
            raise ValueError(f"{where}: no samples (NAME.pcd + NAME.json) found")
        for name in names:
            samples.append(os.path.join(folder, name + ".pcd"))
            if labels is not None:
                labels_of[samples[-1]] = labels
        if i == 0:
            first = len(samples)
    options = {}
    if args.max_negatives is not None:
        if args.max_negatives == "all":
            options["max_negatives"] = None
        else:
            try:
                max_neg = int(args.max_negatives)
            except ValueError:
                max_neg = -1
            if max_neg < 0:
                raise ValueError(
                    f"--max-negatives must be a number >= 0 or all, got {args.max_negatives!r}"
                )
            options["max_negatives"] = max_neg
    for opt in ("epochs", "seed", "lr"):
        if getattr(args, opt) is not None:
            options[opt] = getattr(args, opt)
    if args.own_share is not None:
        if len(args.dataset) < 2:
            raise ValueError("--own-share needs a second --dataset (e.g. synthetic scenes)")
        options["own_share"] = args.own_share
        options["own"] = [i < first for i in range(len(samples))]
    if args.weight_power is not None:
        if not (args.weight_power >= 0 and args.weight_power <= 4):
            raise ValueError(
                f"--weight-power must be a number in [0, 4], got {args.weight_power!r}"
            )
        options["weight_power"] = args.weight_power
    if args.train_layers is not None and args.train_layers != "all":
        if args.base is None:
            raise ValueError(
                f"--train-layers {args.train_layers}: keeps a --base net's other layers "
                "(a net from scratch learns all of them)"
            )
        options["train_layers"] = args.train_layers
    if args.widths is not None:
        options["widths"] = _widths(args.widths, args.base)
    if args.garment_head:
        if args.base is not None:
            raise ValueError("--garment-head: a fine-tuning keeps its --base net's outputs")
        options["garment_head"] = True
    if args.teacher is not None:
        for flag, given in (("--base", args.base), ("--channels", args.channels),
                            ("--garment-head", args.garment_head or None)):  # fmt: skip
            if given is not None:
                raise ValueError(f"--teacher and {flag}: the student reads the teacher's "
                                 "input and outputs, from scratch")  # fmt: skip
        options["teacher"] = _existing(args.teacher, "teacher net")
    if args.distill_weight is not None:
        if args.teacher is None:
            raise ValueError("--distill-weight needs --teacher")
        if not 0.0 <= args.distill_weight <= 1.0:
            raise ValueError(f"--distill-weight must be in [0, 1], got {args.distill_weight!r}")
        options["distill_weight"] = args.distill_weight
    if args.channels is not None:
        options["channels"] = tuple(c.strip() for c in args.channels.split(",") if c.strip())
    base = None if args.base is None else _existing(args.base, "model")
    seeds = _seeds(args, config.keypart_detector)
    if config.keypart_detector == "net" and base is None and len(samples) < FEW_SAMPLES:
        # a net from scratch on a robot's few frames: a long run (at least 16,000 examples)
        # for a net that knows only them; the fine-tuning is what few frames are for
        print(
            f"note: a net trained from scratch on {len(samples)} samples (fewer than "
            f"{FEW_SAMPLES}); to adapt the bundled net to your frames, add --base bundled",
            file=sys.stderr,
        )
    try:
        kw = dict(
            loader=functools.partial(_load, labels_of),
            base=base,
            jobs=args.jobs,
            progress=not args.quiet,
            **options,
        )
        if seeds is None:
            trained = trainer(samples, config, **kw)
        else:
            # torch: the learn extra (a net's trainer only)
            from ..perception.keypart.net.ensemble import combine

            nets = []
            for seed in seeds:
                nets.append(trainer(samples, config, seed=seed, **kw))
                print(f"seed {seed}: {nets[-1].summary()}")
            trained = combine(nets)
    except TypeError as exc:
        bad = [k for k in options if f"'{k}'" in str(exc)]
        if bad and "unexpected keyword" in str(exc):
            flag = "--" + bad[0].replace("_", "-")
            raise ValueError(
                f"keypart_detector {config.keypart_detector!r} takes no {flag}"
            ) from None
        raise
    out_dir = os.path.dirname(os.path.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    trained.save(args.out)
    print(trained.summary())
    print(f"wrote {args.out}", file=sys.stderr)
    return 0
