"""Real frames, held out by capture session: what labelling your own frames adds.

For each capture session of ``../shared/realdata`` (the name prefix ``s1_``,
``s2_``, ``s3_``, or none), a model is trained as a robot owner would
(``clothgrasp train --dataset FRAMES --labels LABELS --base MODEL
--max-negatives all``) on the labelled frames of the *other* sessions, and
the held-out session's frames are detected with it.  Every frame is thus
scored by a model that never saw its session.  The same frames are also
scored with the base model alone.

    python tools/realdata_crossval.py [--base MODEL.npz|bundled] [--json OUT.json]

Prints the rejection of textiles and of garments whose key part is hidden,
the recognition of the visible key parts, and how far (metres, 3D) the
detected region's centroid lies from the labelled key part
(``evaluation.metrics.keypart_distance``, as ``clothgrasp evaluate``).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clothgrasp_ros.evaluation.metrics import LOCATE_DISTANCE_M, keypart_distance  # noqa: E402
from clothgrasp_ros.io.dataset import iter_dataset  # noqa: E402
from clothgrasp_ros.perception.keypart.detector import load_detector  # noqa: E402
from clothgrasp_ros.perception.keypart.paper.training import (  # noqa: E402
    extend_model,
    polygon_mask,
    sample_examples,
)
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402

FRAMES = ROOT.parent / "shared" / "realdata"
LABELS = ROOT / "data" / "realdata_labels"


def session(name: str) -> str:
    """The capture session of a frame: its ``sN_`` prefix, or ``s0`` for none."""
    head = name.split("_")[0]
    return head if head in ("s1", "s2", "s3") else "s0"


def score(sample, detection) -> dict:
    meta = sample.meta
    kp = meta["keypart"]
    rec = {
        "name": sample.name,
        "session": session(sample.name),
        "class": meta["class"],
        "visible": bool(kp["visible"]),
        "truth": kp["label"] if kp["visible"] else "none",
        "pred": detection.label,
        "distance_m": None,
    }
    if kp["visible"] and detection.label is not None:
        # the same measure as clothgrasp evaluate's localisation
        rec["distance_m"] = keypart_distance(
            sample.cloud.xyz,
            detection.keypart.mask,
            polygon_mask(kp["polygon_uv"], sample.cloud.shape),
        )
    return rec


def summary(recs) -> dict:
    tex = [r for r in recs if r["class"] == "none"]
    hid = [r for r in recs if r["class"] != "none" and not r["visible"]]
    vis = [r for r in recs if r["visible"]]
    near = [r for r in vis if r["distance_m"] is not None and r["distance_m"] <= LOCATE_DISTANCE_M]
    return {
        "textiles_rejected": [sum(r["pred"] is None for r in tex), len(tex)],
        "hidden_rejected": [sum(r["pred"] is None for r in hid), len(hid)],
        "visible_recognised": [sum(r["pred"] == r["truth"] for r in vis), len(vis)],
        "visible_within_5cm": [sum(r["pred"] == r["truth"] for r in near), len(vis)],
        "visible_within_5cm_any_label": [len(near), len(vis)],
    }


def session_crossval(samples, base_detector, detector_for, json_path=None) -> dict:
    """Score every frame with ``base_detector`` and, session by session, with the detector
    ``detector_for(train_samples)`` makes of the other sessions' frames; print the two
    summaries and write them (with the records) to ``json_path`` when given."""
    recs_base = [score(s, base_detector.detect(s.cloud)) for s in samples]
    recs_cv = []
    for held in sorted({session(s.name) for s in samples}):
        det = detector_for([s for s in samples if session(s.name) != held])
        recs_cv += [score(s, det.detect(s.cloud)) for s in samples if session(s.name) == held]
    out = {
        "base": summary(recs_base),
        "session_cv": summary(recs_cv),
        "records_base": recs_base,
        "records_session_cv": recs_cv,
    }
    for key in ("base", "session_cv"):
        print(key, json.dumps(out[key]))
    if json_path:
        os.makedirs(os.path.dirname(os.path.abspath(json_path)), exist_ok=True)
        with open(json_path, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1)
            f.write("\n")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="bundled", help="base model (default: bundled)")
    ap.add_argument("--json", help="write the per-frame records and the summary here")
    args = ap.parse_args(argv)
    if not FRAMES.is_dir():
        print(f"{FRAMES}: the real frames are not here (shared/ folder)", file=sys.stderr)
        return 2
    base = load_detector(model=None if args.base == "bundled" else args.base).model
    samples = list(iter_dataset(FRAMES, LABELS))
    det0 = GraspDetector(model=base)
    # the regions of every frame, once (the base model does not change them)
    regions = {s.name: sample_examples(det0, s, max_negatives=None) for s in samples}

    def detector_for(train):
        X = [d for s in train for d in regions[s.name][0]]
        y = [lab for s in train for lab in regions[s.name][1]]
        model, _, _ = extend_model(base, np.array(X), y)
        return GraspDetector(model=model)

    session_crossval(samples, det0, detector_for, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
