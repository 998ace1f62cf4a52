"""Real frames held out by capture session, for the learned detector (``keypart_detector: net``).

The net's version of ``tools/realdata_crossval.py`` (whose sessions, scores
and summary it uses): for each capture session, the base net is fine-tuned
as a robot owner would (``clothgrasp train --detector net --dataset FRAMES
--labels LABELS --base bundled``) on the labelled frames of the *other*
sessions, and the held-out session's frames are detected with it.  The same
frames are also scored with the base net alone.  Needs torch (the ``learn``
extra).

    python tools/realdata_crossval_net.py [--base NET.onnx|bundled] [--epochs N] [--lr LR] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from realdata_crossval import FRAMES, LABELS, score, session, summary  # noqa: E402

from clothgrasp_ros.io.dataset import iter_dataset, load_sample  # noqa: E402
from clothgrasp_ros.perception.config import GraspDetectorConfig  # noqa: E402
from clothgrasp_ros.perception.keypart.net.training import train_net  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="bundled", help="base net (default: bundled)")
    ap.add_argument("--epochs", type=int, default=15, help="fine-tuning epochs (default 15)")
    ap.add_argument("--lr", type=float, default=1e-3, help="fine-tuning learning rate")
    ap.add_argument("--json", help="write the per-frame records and the summary here")
    args = ap.parse_args(argv)
    if not FRAMES.is_dir():
        print(f"{FRAMES}: the real frames are not here (shared/ folder)", file=sys.stderr)
        return 2
    config = GraspDetectorConfig(keypart_detector="net")
    base = None if args.base == "bundled" else args.base
    samples = list(iter_dataset(FRAMES, LABELS))
    det0 = GraspDetector(config, model=base)
    recs_base = [score(s, det0.detect(s.cloud)) for s in samples]
    loader = functools.partial(load_sample, labels=str(LABELS))
    recs_cv = []
    for held in sorted({session(s.name) for s in samples}):
        train = [s.pcd_path for s in samples if session(s.name) != held]
        tuned = train_net(
            train, config, loader=loader, base=args.base, epochs=args.epochs, lr=args.lr
        )
        det = GraspDetector(config, model=tuned.model)
        recs_cv += [score(s, det.detect(s.cloud)) for s in samples if session(s.name) == held]
        print(held, tuned.summary().splitlines()[0], file=sys.stderr)
    out = {
        "base": summary(recs_base),
        "session_cv": summary(recs_cv),
        "records_base": recs_base,
        "records_session_cv": recs_cv,
    }
    for key in ("base", "session_cv"):
        print(key, json.dumps(out[key]))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
