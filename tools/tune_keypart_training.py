"""How to train the key-part model: negatives per sample, k, and the procedural mix.

Every candidate of every sample is described once (the detector's own candidates,
contours and descriptors, as ``clothgrasp train`` and ``detect`` make them) and kept in
a cache file; training and detection are then replayed for each setting without the
pipeline:

* training: each sample's contour seeded on the labelled key part, its candidates that
  overlap the key part (IoU >= ``training.POSITIVE_IOU``) and its first ``negatives``
  candidates off it, as :func:`clothgrasp_ros.perception.keypart.paper.training.sample_examples`;
  ``mix base`` adds the regions of the ``--base`` model (the procedural one);
* detection: the openings first, then the entropy maxima when no opening is recognised,
  and the vote of :func:`clothgrasp_ros.perception.keypart.paper.vote.choose_candidate`.

A key part counts as found when the winning candidate has the right label and its region
touches the labelled key part (the replay has no 3-D centroid; ``clothgrasp evaluate``
measures the 5 cm localisation). Scores come from ``--folds``-fold cross-validation over
the tuning dataset (the folds by sample index), and, for information, from the model
trained on all of it and tested on ``--report`` datasets. The tool prints and writes the
scores; the choice is the reader's (docs/accuracy.md, "Physics scenes", says how the
bundled model's was made).

    python tools/tune_keypart_training.py --dataset PHYS_TRAIN --cache tune_cache.json \\
        --base PROCEDURAL.npz --report ../shared/realdata:data/realdata_labels --json tune.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clothgrasp_ros.io.dataset import list_samples, load_sample  # noqa: E402
from clothgrasp_ros.perception import labels as L  # noqa: E402
from clothgrasp_ros.perception.keypart.detector import load_detector  # noqa: E402
from clothgrasp_ros.perception.keypart.paper.classifier import KeypartClassifier  # noqa: E402
from clothgrasp_ros.perception.keypart.paper.detector import PaperDetector  # noqa: E402
from clothgrasp_ros.perception.keypart.paper.training import (  # noqa: E402
    POSITIVE_IOU,
    polygon_mask,
    seed_centre,
)
from clothgrasp_ros.perception.keypart.paper.vote import choose_candidate  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402

POS, NEG, AMBIGUOUS = 1, 0, 2


def describe_sample(detector, sample):
    """The sample's seeded positive descriptors and its candidates' descriptors and relation."""
    cloud, meta = sample.cloud, sample.meta
    prep = detector.prepare(cloud)
    keypart = meta.get("keypart") or {}
    label = keypart.get("label")
    visible = bool(keypart.get("visible", True)) and label in L.KEYPART_LABELS
    out = {"label": label if visible else L.NONE, "seeds": [], "cands": [], "rel": [], "iou": []}
    out["n_open"] = 0
    if not prep.garment.any():
        return out
    poly = polygon_mask(keypart.get("polygon_uv", []), cloud.shape) if visible else None
    truth = poly & prep.garment if visible else None
    if truth is not None and not truth.any():
        truth = None
    paper = PaperDetector(detector.config)
    openings = paper.opening_map(prep) if paper.needs_openings() else None
    cands, out["n_open"] = paper.candidates(prep, openings)[1:]
    starts = cands
    if truth is not None:
        starts = np.vstack([seed_centre(poly)[None], cands])
    described = paper.describe(prep, starts, openings)
    if truth is not None:
        if described[0][2] is not None:
            out["seeds"].append(described[0][2])
        described = described[1:]
    for _, region, desc in described:
        if desc is None:
            out["cands"].append(None)
            out["rel"].append(-1)
            out["iou"].append(0.0)
            continue
        out["cands"].append(desc)
        if truth is None or not (region & truth).any():
            out["rel"].append(NEG)
            out["iou"].append(0.0)
        else:
            inter = np.count_nonzero(region & truth)
            iou = inter / max(np.count_nonzero(region | truth), 1)
            out["rel"].append(POS if iou >= POSITIVE_IOU else AMBIGUOUS)
            out["iou"].append(float(iou))
    return out


def build_cache(folder, labels, path):
    if path and os.path.isfile(path):
        with open(path) as f:
            return json.load(f, object_hook=_arrays)
    detector = GraspDetector()
    samples = []
    names = [
        n
        for n in list_samples(folder, labels)
        if os.path.isfile(os.path.join(labels or folder, n + ".json"))
        and os.path.isfile(os.path.join(folder, n + ".pcd"))
    ]
    for i, name in enumerate(names):
        s = describe_sample(detector, load_sample(os.path.join(folder, name + ".pcd"), labels))
        s["name"] = name
        samples.append(s)
        print(f"\r{folder}: {i + 1}/{len(names)}", end="", file=sys.stderr)
    print(file=sys.stderr)
    if path:
        with open(path, "w") as f:
            json.dump(samples, f, default=lambda a: {"__a": np.asarray(a).tolist()})
    return samples


def _arrays(d):
    return np.asarray(d["__a"]) if set(d) == {"__a"} else d


def train_set(samples, negatives, min_iou=POSITIVE_IOU):
    """The training regions of ``samples``: ``negatives`` (None: all) off the key part per
    sample, and the candidates overlapping it by ``min_iou`` or more as positives (the
    pipeline's ``POSITIVE_IOU``; 0: every candidate touching it)."""
    X, y = [], []
    for s in samples:
        for d in s["seeds"]:
            X.append(d)
            y.append(s["label"])
        n = 0
        for d, rel, iou in zip(s["cands"], s["rel"], s["iou"]):
            if rel in (POS, AMBIGUOUS) and iou >= min_iou:
                X.append(d)
                y.append(s["label"])
            elif rel == NEG and (negatives is None or n < negatives):
                n += 1
                X.append(d)
                y.append(L.NONE)
    return X, y


def detect(model, s, min_votes):
    """(label or None, whether the winner touches the key part) of one cached sample."""
    keep = [i for i, d in enumerate(s["cands"]) if d is not None]
    if not keep:
        return None, False
    n_open = s["n_open"]
    n = len(s["cands"])
    batches = [(0, n_open), (n_open, n)] if 0 < n_open < n else [(0, n)]
    labs, votes, dsums, idx = [], [], [], []
    for start, stop in batches:
        if any(lab != L.NONE for lab in labs):
            break
        rows = [i for i in keep if start <= i < stop]
        if not rows:
            continue
        b_labs, b_d, b_v = model.predict_with_scores(np.stack([s["cands"][i] for i in rows]))
        if min_votes:
            for j, lab in enumerate(b_labs):
                if lab != L.NONE and b_v[j, model.labels.index(lab)] < min_votes:
                    b_labs[j] = L.NONE
        labs.extend(b_labs)
        votes.append(b_v)
        dsums.append(b_d)
        idx.extend(rows)
    if not labs:
        return None, False
    won = choose_candidate(labs, np.concatenate(votes), np.concatenate(dsums), model.labels)
    if won is None:
        return None, False
    row, label, _ = won
    return label, s["rel"][idx[row]] in (POS, AMBIGUOUS)


def score(model, samples, min_votes):
    found = visible = rejected = nothing = recognised = 0
    per = {}
    for s in samples:
        label, touches = detect(model, s, min_votes)
        if s["label"] == L.NONE:
            nothing += 1
            rejected += label is None
        else:
            visible += 1
            ok = label == s["label"] and touches
            found += ok
            recognised += label == s["label"]
            f, v = per.get(s["label"], (0, 0))
            per[s["label"]] = (f + ok, v + 1)
    return {
        "found": found,
        "recognised": recognised,
        "visible": visible,
        "rejected": rejected,
        "nothing": nothing,
        "per_label": {k: list(v) for k, v in sorted(per.items())},
    }


def _fit(X, y, k, base):
    if base is not None:
        bx, by = base
        X = list(bx) + list(X)
        y = list(by) + list(y)
    return KeypartClassifier(k=k).fit(np.stack(X), y)


def _add(a, b):
    out = {
        key: a[key] + b[key] for key in ("found", "recognised", "visible", "rejected", "nothing")
    }
    per = {k: list(v) for k, v in a["per_label"].items()}
    for k, (f, v) in b["per_label"].items():
        pf, pv = per.get(k, (0, 0))
        per[k] = [pf + f, pv + v]
    out["per_label"] = per
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", required=True, help="tuning dataset (e.g. physics, seed 2026)")
    ap.add_argument("--cache", help="cache file of the tuning dataset's descriptors (JSON)")
    ap.add_argument(
        "--report",
        action="append",
        default=[],
        help="FRAMES[:LABELS] scored with the model of all the tuning data (repeatable)",
    )
    ap.add_argument(
        "--base",
        default="bundled",
        help="model whose regions the 'mix' settings add the tuning regions to (default: the "
        "bundled model; to reproduce its choice, the procedural step of data/README.md)",
    )
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--negatives", default="1,2,3,4,6,all")
    ap.add_argument("--k", default="10")
    ap.add_argument("--min-votes", default="0")
    ap.add_argument("--min-iou", default="0.3", help="least IoU of a positive candidate")
    ap.add_argument("--json", help="write every setting's scores here")
    args = ap.parse_args(argv)
    tune = build_cache(args.dataset, None, args.cache)
    reports = {}
    for spec in args.report:
        frames, _, labels = spec.partition(":")
        cache = None
        if args.cache:
            cache = args.cache + "." + pathlib.Path(frames).name + ".json"
        reports[frames] = build_cache(frames, labels or None, cache)
    base_model = load_detector(model=None if args.base == "bundled" else args.base).model
    bx, by = base_model.training_set()
    negatives = [None if n == "all" else int(n) for n in args.negatives.split(",")]
    ks = [int(k) for k in args.k.split(",")]
    mins = [int(m) for m in args.min_votes.split(",")]
    ious = [float(m) for m in args.min_iou.split(",")]
    folds = np.arange(len(tune)) % args.folds
    results = []
    for neg, k, mv, iou, mix in itertools.product(negatives, ks, mins, ious, (False, True)):
        base = (bx, by) if mix else None
        cv = None
        for f in range(args.folds):
            X, y = train_set([s for s, g in zip(tune, folds) if g != f], neg, iou)
            model = _fit(X, y, k, base)
            part = score(model, [s for s, g in zip(tune, folds) if g == f], mv)
            cv = part if cv is None else _add(cv, part)
        X, y = train_set(tune, neg, iou)
        model = _fit(X, y, k, base)
        row = {
            "negatives": "all" if neg is None else neg,
            "k": k,
            "min_votes": mv,
            "min_iou": iou,
            "mix": "base" if mix else "alone",
            "cv": cv,
            "report": {name: score(model, r, mv) for name, r in reports.items()},
        }
        results.append(row)
        rep = "  ".join(
            f"{pathlib.Path(n).name}: found {v['found']}/{v['visible']} "
            f"rejected {v['rejected']}/{v['nothing']}"
            for n, v in row["report"].items()
        )
        print(
            f"neg {row['negatives']:>3} k {k:>2} min {mv} iou {iou:.2f} {row['mix']:>7}: "
            f"cv found {cv['found']}/{cv['visible']} ({100 * cv['found'] / max(cv['visible'], 1):.1f} %) "
            f"rejected {cv['rejected']}/{cv['nothing']} "
            f"({100 * cv['rejected'] / max(cv['nothing'], 1):.1f} %)  {rep}",
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
