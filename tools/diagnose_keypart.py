#!/usr/bin/env python3
"""Per-stage diagnostics of key-part recognition and grasp selection (the paper's Tables 1-3 stage by stage).

On a labelled dataset (use a development seed, not the benchmark's; --labels for labels kept
apart from the frames, e.g. data/realdata_labels), reports:

(a) candidate recall: the fraction of samples with at least one key-part
    candidate inside the ground-truth key-part polygon, and the best IoU of a
    candidate's region with the annotation;
(b) recognition with the contour seeded at the annotated key part's centre
    ("GT-seeded") versus the detected key part (needs ``--model``);
(c) grasp-point IoU (51 x 51 px boxes, optimal matching) with the ground-truth
    key-part mask handed to ``select_grasps`` versus the detected mask.

Usage::

    python tools/diagnose_keypart.py --dataset DIR [--model M.npz] [-p name:=value ...] [--limit N]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from clothgrasp_ros.commands._common import _parse_overrides  # noqa: E402
from clothgrasp_ros.evaluation import metrics  # noqa: E402
from clothgrasp_ros.io.dataset import iter_dataset  # noqa: E402
from clothgrasp_ros.perception import labels as L  # noqa: E402
from clothgrasp_ros.perception.config import config_from_dict  # noqa: E402
from clothgrasp_ros.perception.grasp.select import select_grasps  # noqa: E402
from clothgrasp_ros.perception.keypart.paper.detector import PaperDetector  # noqa: E402
from clothgrasp_ros.perception.keypart.paper.training import polygon_mask  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402


def _iou(a, b):
    u = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / u if u else 0.0


def diagnose(samples, detector, with_model):
    rows = []
    for s in samples:
        meta = s.meta
        kp = meta["keypart"]
        if not kp.get("visible", True):
            continue
        prep = detector.prepare(s.cloud)
        poly = polygon_mask(kp["polygon_uv"], s.cloud.shape)
        truth = poly & prep.garment
        if not truth.any():
            continue
        gt_uv = [g["uv"] for g in meta["grasp_points"] if g.get("visible", True)]
        paper = PaperDetector(detector.config)
        cands = paper.candidates(prep).rc
        hit = bool(len(cands) and poly[cands[:, 0], cands[:, 1]].any())
        described = paper.describe(prep, cands)
        best_iou = max([_iou(r, truth) for _, r, _ in described], default=0.0)
        rr, cc = np.nonzero(truth)
        centre = np.array([[int(round(rr.mean())), int(round(cc.mean()))]])
        gt_seed = paper.describe(prep, centre)
        seed_iou = _iou(gt_seed[0][1], truth) if gt_seed else 0.0
        row = {
            "name": s.name,
            "label": kp["label"],
            "n_cands": int(len(cands)),
            "cand_hit": hit,
            "best_cand_iou": best_iou,
            "seed_iou": seed_iou,
        }
        wr = detector.analyse_wrinkles(prep)
        code = L.LABEL_CODES[kp["label"]]
        g_truth = select_grasps(
            truth.astype(np.uint8) * code,
            wr.rc,
            wr.scores,
            wr.xyz,
            wr.normals,
            ring_px=detector.config.ring_px,
            method=detector.config.grasp_method,
        )
        if gt_uv:
            sc = metrics.grasp_point_scores(g_truth.rc[:, ::-1].tolist(), gt_uv)
            row["gtmask_best_iou"] = sc["best_iou"]
            row["gtmask_mean_iou"] = sc["mean_iou"]
        if with_model:
            d = gt_seed[0][2] if gt_seed else None
            if d is not None:
                labs, _, _ = detector.model.predict_with_scores(d[None])
                row["seed_pred"] = labs[0]
            else:
                row["seed_pred"] = None
            res = detector.detect_keypart(prep)
            row["det_pred"] = res.label
            row["det_iou"] = _iou(res.mask, truth) if res.label else 0.0
            if res.label and gt_uv:
                g = select_grasps(
                    res.label_mask,
                    wr.rc,
                    wr.scores,
                    wr.xyz,
                    wr.normals,
                    ring_px=detector.config.ring_px,
                    method=detector.config.grasp_method,
                )
                sc = metrics.grasp_point_scores(g.rc[:, ::-1].tolist(), gt_uv)
                row["det_best_iou"] = sc["best_iou"]
        rows.append(row)
    return rows


def report(rows):
    by = defaultdict(list)
    for r in rows:
        by[r["label"]].append(r)
    out = {}
    for lab, rs in sorted(by.items()):
        o = {
            "n": len(rs),
            "cand_recall": float(np.mean([r["cand_hit"] for r in rs])),
            "best_cand_iou": float(np.mean([r["best_cand_iou"] for r in rs])),
            "seed_iou": float(np.mean([r["seed_iou"] for r in rs])),
            "mean_n_cands": float(np.mean([r["n_cands"] for r in rs])),
        }
        g = [r["gtmask_best_iou"] for r in rs if "gtmask_best_iou" in r]
        if g:
            o["gtmask_best_iou"] = float(np.mean(g))
            o["gtmask_recall1"] = float(np.mean(np.array(g) > 0.5))
        if "det_pred" in rs[0]:
            o["seed_acc"] = float(np.mean([r["seed_pred"] == lab for r in rs]))
            o["det_acc"] = float(np.mean([r["det_pred"] == lab for r in rs]))
            o["det_nd"] = float(np.mean([r["det_pred"] is None for r in rs]))
            d = [r["det_best_iou"] for r in rs if "det_best_iou" in r and r["det_pred"] == lab]
            if d:
                o["det_best_iou"] = float(np.mean(d))
                o["det_recall1"] = float(np.mean(np.array(d) > 0.5))
        out[lab] = o
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--model")
    ap.add_argument("--labels", help="labels folder when not beside the frames")
    ap.add_argument("-p", "--param", action="append", default=[])
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    config = config_from_dict(_parse_overrides(args.param), source="-p")
    detector = GraspDetector(config, model=args.model)
    samples = list(iter_dataset(args.dataset, args.labels))
    if args.limit:
        samples = samples[: args.limit]
    rows = diagnose(samples, detector, with_model=args.model is not None)
    rep = report(rows)
    print(json.dumps(rep, indent=1))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"summary": rep, "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
