"""Real frames held out by capture session, for the learned detector (``keypart_detector: net``).

The net's version of ``tools/realdata_crossval.py`` (whose sessions, scores
and summary it uses): for each capture session, the base net is fine-tuned
as a robot owner would (``clothgrasp train --detector net --dataset FRAMES
--labels LABELS --base bundled``) on the labelled frames of the *other*
sessions, and the held-out session's frames are detected with it.  The same
frames are also scored with the base net alone.  Needs torch (the ``learn``
extra).

    python tools/realdata_crossval_net.py [--base NET.onnx|bundled] [--epochs N] [--lr LR]
        [--mix DIR:N ...] [--own-share S] [--train-layers all|decoder|head] [--seed S]
        [--json OUT.json] [-p NAME:=VALUE ...]

``--mix DIR:N``: the first N labelled samples of the synthetic dataset DIR
join every fine-tuning (as ``clothgrasp train --dataset FRAMES --labels
LABELS --dataset DIR`` does), so that the net keeps what its base learnt
from them (without them, a session's held-out towels and blankets, which
no other session has, were lost: 5 of 15 textiles rejected).  ``--own-share
S``: the real frames are repeated to make that share of each epoch's
examples (``clothgrasp train --own-share``), so that 20 of them still weigh
against the 200 synthetic scenes.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from realdata_crossval import FRAMES, LABELS, session_crossval  # noqa: E402

from clothgrasp_ros.commands._common import _parse_overrides  # noqa: E402
from clothgrasp_ros.io.dataset import iter_dataset, list_samples, load_sample  # noqa: E402
from clothgrasp_ros.perception.config import config_from_dict  # noqa: E402
from clothgrasp_ros.perception.keypart.net.training import (  # noqa: E402
    LR_FINE_TUNE,
    TRAIN_LAYERS,
    train_net,
)
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="bundled", help="base net (default: bundled)")
    ap.add_argument("--epochs", type=int, default=15, help="fine-tuning epochs (default 15)")
    ap.add_argument(
        "--lr",
        type=float,
        default=LR_FINE_TUNE,
        help=f"fine-tuning learning rate (default {LR_FINE_TUNE:g}, clothgrasp train --base's)",
    )
    ap.add_argument(
        "--mix",
        action="append",
        default=[],
        metavar="DIR:N",
        help="add the first N samples of this synthetic dataset to each fine-tuning",
    )
    ap.add_argument(
        "--own-share",
        type=float,
        default=None,
        metavar="S",
        help="with --mix: share of each epoch's examples that are the real frames "
        "(clothgrasp train --own-share)",
    )
    ap.add_argument(
        "--train-layers",
        choices=tuple(TRAIN_LAYERS),
        default="all",
        help="what each fine-tuning learns (clothgrasp train --train-layers; default all)",
    )
    ap.add_argument(
        "--seed", type=int, default=0,
        help="fine-tuning seed (clothgrasp train --seed; default 0): the order of the "
        "frames and their augmentation",
    )  # fmt: skip
    ap.add_argument("--json", help="write the per-frame records and the summary here")
    ap.add_argument(
        "-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
        help="a detector parameter for the base's and the fine-tuned nets' detections "
        "(e.g. net_garment_head:=off)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    if args.own_share is not None and not args.mix:
        ap.error("--own-share needs --mix")
    if not FRAMES.is_dir():
        print(f"{FRAMES}: the real frames are not here (shared/ folder)", file=sys.stderr)
        return 2
    config = config_from_dict({**_parse_overrides(args.param), "keypart_detector": "net"})
    base = None if args.base == "bundled" else args.base
    samples = list(iter_dataset(FRAMES, LABELS))
    det0 = GraspDetector(config, model=base)
    mixed = []
    for item in args.mix:
        folder, _, n = item.rpartition(":")
        if not folder or not n.isdigit():
            ap.error(f"--mix takes DIR:N, got {item!r}")
        mixed += [os.path.join(folder, m + ".pcd") for m in list_samples(folder)[: int(n)]]
    real = {s.pcd_path for s in samples}

    def loader(path):
        return load_sample(path, labels=str(LABELS) if path in real else None)

    def detector_for(train):
        paths = [s.pcd_path for s in train] + mixed
        share = {}
        if args.own_share is not None:
            share = {"own": [p in real for p in paths], "own_share": args.own_share}
        kw = dict(
            base=args.base, epochs=args.epochs, lr=args.lr, train_layers=args.train_layers,
            seed=args.seed,
        )  # fmt: skip
        tuned = train_net(paths, config, loader=loader, **kw, **share)
        print(tuned.summary().splitlines()[0], file=sys.stderr)
        return GraspDetector(config, model=tuned.model)

    session_crossval(samples, det0, detector_for, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
