"""Rules on the net's candidate regions, measured without running the net again.

    python tools/net_region_rules.py dump DATASET [--labels LABELS] --json OUT.json [-p NAME:=VALUE ...]
        [--frame ROWSxCOLS]
    python tools/net_region_rules.py score OUT.json [OUT2.json ...]
    python tools/net_region_rules.py grid OUT.json [OUT2.json ...]

``dump``: every connected key-part region of the net on each frame
(``net_region: keypart``, the detector's grouping; regions of at least 500
px at 1 m, :func:`min_region_px`), after the scene stages the detector runs
(the garment segmented, as ``clothgrasp evaluate`` does), with what a rule may
read: its key-part label and mean confidence, its area (pixels of a 640 x 480
frame at 1 m, as ``net_min_area_px`` counts it), its share of each key-part
class, ``edge`` (the share of its pixels, at the net's resolution, off the
garment outline eroded by one pixel: 0 for a region wholly inside the
garment), the garment outline's solidity (area over its convex hull's), and
its 3-D distance from the labelled key part (``evaluate``'s
``keypart_distance_m``, of the region as the detector keeps it: ``NetDetector.frame_region``;
also as a neck and as a waist, which a garment head may make it).  A net with
a garment head: each frame's garment probabilities too (``garment``).

``--frame 480x854``: each frame first centred in a larger one of no depth
(its colour the nearest edge's), as a camera of the same focal length and
another sensor shape sees it (docs/accuracy.md, "Frames of other aspect
ratios").

``score``: key parts located (right label, within 5 cm) plus samples rejected
(textiles and hidden key parts given no detection) for each rule below, each
dump and in all: the figure the net's thresholds were chosen by
(``tools/net_experiments.py --tune``); the samples rejected are also told
apart, textiles from garments whose key part is hidden.  Choose on the
training seeds' held-out tenths, then read the reporting sets.

``grid``: the garment head's fallback (``net_fallback_*``) over
:data:`FALLBACK_GRID`, with ``net_garment_head: reject``, best first.
"""

import argparse
import itertools
import json
import pathlib
import sys

import cv2
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clothgrasp_ros.commands._common import _parse_overrides  # noqa: E402
from clothgrasp_ros.evaluation import metrics  # noqa: E402
from clothgrasp_ros.io.dataset import iter_dataset  # noqa: E402
from clothgrasp_ros.perception import labels as L  # noqa: E402
from clothgrasp_ros.perception.config import config_from_dict  # noqa: E402
from clothgrasp_ros.perception.keypart.net.channels import KEYPART_CLASSES  # noqa: E402
from clothgrasp_ros.perception.keypart.net.detector import (  # noqa: E402
    garment_answer,
    min_region_px,
    sure_keypart,
)
from clothgrasp_ros.perception.keypart.paper.training import polygon_mask  # noqa: E402
from clothgrasp_ros.perception.pipeline import GraspDetector  # noqa: E402
from clothgrasp_ros.types import OrganizedCloud  # noqa: E402

#: Least region area dumped (pixels of a 640 x 480 frame at 1 m).
DUMP_MIN_AREA = 500


def _solidity(outline):
    cs, _ = cv2.findContours(outline.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not cs:
        return None
    c = max(cs, key=cv2.contourArea)
    return float(cv2.contourArea(c) / max(cv2.contourArea(cv2.convexHull(c)), 1.0))


def widened(cloud, rows, cols):
    """(cloud centred in a rows x cols frame of no depth, (top, left) of it)."""
    H, W = cloud.shape
    if rows < H or cols < W:
        raise ValueError(f"--frame {rows}x{cols} is smaller than the frames ({H}x{W})")
    top, left = (rows - H) // 2, (cols - W) // 2
    xyz = np.full((rows, cols, 3), np.nan, np.float32)
    xyz[top : top + H, left : left + W] = cloud.xyz
    rgb = None
    if cloud.rgb is not None:
        pad = ((top, rows - H - top), (left, cols - W - left), (0, 0))
        rgb = np.pad(cloud.rgb, pad, mode="edge")
    return OrganizedCloud(xyz=xyz, rgb=rgb, intrinsics=cloud.intrinsics), (top, left)


def dump(dataset, labels, params, frame_size=None):
    det = GraspDetector(config_from_dict({"keypart_detector": "net", **params}))
    kd = det.keypart_detector
    out = []
    for s in iter_dataset(dataset, labels):
        kp = (s.meta or {}).get("keypart") or {}
        visible = bool(kp.get("visible", True)) and kp.get("label") in KEYPART_CLASSES
        rec = dict(name=s.name, truth=kp.get("label") if visible else "none", regions=[])
        rec["textile"] = (s.meta or {}).get("class") == "none"  # towels, blankets, dishcloths
        out.append(rec)
        cloud, (top, left) = (
            (s.cloud, (0, 0)) if frame_size is None else widened(s.cloud, *frame_size)
        )
        frame = det.prepare(cloud)
        if not frame.garment.any():
            continue
        rec["solidity"] = _solidity(np.asarray(frame.garment_outline, bool))
        prob, garment = kd.outputs(frame)
        rec["garment"] = None if garment is None else [float(v) for v in garment]
        h, w = prob.shape[1:]
        res_w, res_h = kd.model.resolution  # the detector's threshold at any aspect ratio
        unit = min_region_px(1.0, (res_h, res_w), frame.plane)
        kpp = prob[2:].sum(axis=0)
        n, comp = cv2.connectedComponents((kpp > prob[:2].max(axis=0)).astype(np.uint8), 8)
        small = cv2.resize(
            np.asarray(frame.garment_outline, np.float32), (w, h), interpolation=cv2.INTER_AREA
        )
        inner = cv2.erode((small > 0.5).astype(np.uint8), np.ones((3, 3), np.uint8)).view(bool)
        poly = [(u + left, v + top) for u, v in kp.get("polygon_uv") or []]
        truth = polygon_mask(poly, frame.shape) if visible and len(poly) >= 3 else None
        for c in range(1, n):
            region = comp == c
            area = float(np.count_nonzero(region)) / unit
            if area < DUMP_MIN_AREA:
                continue
            sums = prob[2:, region].sum(axis=1)
            label = KEYPART_CLASSES[int(np.argmax(sums))]
            as_kind = {}  # the region kept as a neck and as a waist: (empty, distance)
            for kind, as_label in (("neck", L.NECK_SHIRT), ("waist", L.WAIST)):
                m = kd.frame_region(frame, as_label, region)
                dist = None
                if truth is not None and m.any():
                    dist = metrics.keypart_distance(cloud.xyz, m, truth)
                as_kind[kind] = (not m.any(), dist)
            empty, dist = as_kind["waist" if label == L.WAIST else "neck"]
            rec["regions"].append(
                dict(
                    label=label,
                    conf=float(kpp[region].mean()),
                    area=area,
                    shares=(sums / sums.sum()).tolist(),
                    edge=float(np.count_nonzero(region & ~inner)) / np.count_nonzero(region),
                    empty=empty,
                    dist=dist,
                    empty_neck=as_kind["neck"][0],
                    dist_neck=as_kind["neck"][1],
                    empty_waist=as_kind["waist"][0],
                    dist_waist=as_kind["waist"][1],
                )
            )
    return out


def _as_garment(rec, best, use):
    """``best`` read with the frame's garment head (the detector's :func:`garment_answer`
    for ``net_garment_head``'s ``use``), or None; relabelled, its emptiness and distance
    those of the region kept as the new label's kind."""
    if best is None:
        return None
    found = garment_answer((best["label"], best, best["conf"]), rec.get("garment"), use)
    if found is None:
        return None
    label = found[0]
    if label == best["label"]:
        return best
    kind = "waist" if label == L.WAIST else "neck"
    if "empty_" + kind in best:
        return dict(best, label=label, empty=best["empty_" + kind], dist=best["dist_" + kind])
    return dict(best, label=label)


def answer(rec, keep, conf=0.6, area=3000.0, veto=None, head="regions", fallback=None):
    """(kind, right): 'loc' for a visible key part (located?), 'rej' otherwise (rejected?).

    ``head``: how the frame's garment head is read (``net_garment_head``; none dumped: off).
    ``fallback``: ``(net_fallback_garment, net_fallback_min_confidence,
    net_fallback_min_area_px)``, the detector's :func:`head_fallback` where no region is kept.
    """
    cands = [r for r in rec["regions"] if r["conf"] >= conf and r["area"] >= area and keep(r)]
    best = max(cands, key=lambda r: r["conf"]) if cands else None
    best = _as_garment(rec, best, head)
    if best is not None and (best["empty"] or (veto is not None and veto(rec, best))):
        best = None
    if best is None and fallback is not None and head != "regions" and rec.get("garment"):
        best = _fallback(rec, *fallback)
    if rec["truth"] == "none":
        return "rej", best is None
    ok = best is not None and best["label"] == rec["truth"]
    return "loc", bool(
        ok and best["dist"] is not None and best["dist"] <= metrics.LOCATE_DISTANCE_M
    )


def _fallback(rec, min_garment, min_conf, min_area):
    """The dumped region :func:`head_fallback` takes (the garment's key part, the most
    confident from the lower thresholds), or None; None too when it lies off the garment."""
    want = sure_keypart(rec["garment"], min_garment)
    if want is None:
        return None
    cands = [
        r
        for r in rec["regions"]
        if r["conf"] >= min_conf and r["area"] >= min_area and r["label"] == want
    ]
    best = max(cands, key=lambda r: r["conf"]) if cands else None
    return None if best is None or best["empty"] else best


def _conflict(rec, best):
    """Another region of another key-part kind (neck against waist) at 0.8 and 1000 px."""
    kind = best["label"].startswith("neck")
    return any(
        r is not best and r["conf"] >= 0.8 and r["area"] >= 1000
        and r["label"].startswith("neck") != kind
        for r in rec["regions"]
    )  # fmt: skip


RULES = {
    "the detector (0.6, 3000 px)": dict(keep=lambda r: True),
    "a region touches the outline or an opening (edge >= 0.03)": dict(
        keep=lambda r: r["edge"] >= 0.03
    ),
    "neck_tshirt from 1500 px (others 3000)": dict(
        keep=lambda r: r["label"] == L.NECK_TSHIRT or r["area"] >= 3000, area=1500
    ),
    "no detection on a convex outline (solidity >= 0.97)": dict(
        keep=lambda r: True, veto=lambda rec, b: (rec.get("solidity") or 0) >= 0.97
    ),
    "no detection when a neck and a waist both stand (0.8, 1000 px)": dict(
        keep=lambda r: True, veto=_conflict
    ),
    # a net with a garment head (net_garment_head); the same as the detector's without one
    "garment head: the key part of the most probable garment (label)": dict(
        keep=lambda r: True, head="label"
    ),
    "garment head: no detection for a textile (reject)": dict(keep=lambda r: True, head="reject"),
    "garment head: both": dict(keep=lambda r: True, head="both"),
    "garment head: reject, and its fallback (0.7, 0.4, 1500 px; the detector's default)": dict(
        keep=lambda r: True, head="reject", fallback=(0.7, 0.4, 1500.0)
    ),
}

#: The grid the fallback's thresholds were chosen on (the tuning tenths, ``grid``).
FALLBACK_GRID = dict(
    garment=(0.5, 0.6, 0.7, 0.8, 0.9),
    conf=(0.3, 0.4, 0.5, 0.6),
    area=(500.0, 1000.0, 1500.0, 2000.0, 3000.0),
)


def rejected_split(recs, got) -> str:
    """`` (textiles a/b, hidden c/d)``: the samples rejected, textiles apart from garments
    whose key part is hidden; '' for a dump made before ``textile`` was recorded."""
    if not recs or any("textile" not in r for r in recs):
        return ""
    rej = [(rec["textile"], ok) for rec, (kind, ok) in zip(recs, got) if kind == "rej"]
    tex = [ok for textile, ok in rej if textile]
    hid = [ok for textile, ok in rej if not textile]
    return f" (textiles {sum(tex)}/{len(tex)}, hidden {sum(hid)}/{len(hid)})"


def score(dumps):
    for name, rule in RULES.items():
        parts, total = [], 0
        for path, recs in dumps.items():
            got = [answer(r, **rule) for r in recs]
            loc = [ok for k, ok in got if k == "loc"]
            rej = [ok for k, ok in got if k == "rej"]
            parts.append(
                f"{pathlib.Path(path).stem} {sum(loc)}/{len(loc)} + {sum(rej)}/{len(rej)}"
                + rejected_split(recs, got)
            )
            total += sum(loc) + sum(rej)
        print(f"{name}: {total}  ({'; '.join(parts)})")


def grid(dumps, most=12):
    """The fallback's grid (:data:`FALLBACK_GRID`) with ``net_garment_head: reject``, best first."""
    rows = []
    for fb in itertools.product(*FALLBACK_GRID.values()):
        total, parts = 0, []
        for path, recs in dumps.items():
            got = [answer(r, keep=lambda r: True, head="reject", fallback=fb) for r in recs]
            loc = sum(ok for k, ok in got if k == "loc")
            rej = sum(ok for k, ok in got if k == "rej")
            total += loc + rej
            parts.append(f"{pathlib.Path(path).stem} {loc} + {rej}")
        rows.append((total, fb, parts))
    rows.sort(key=lambda t: -t[0])
    for total, fb, parts in rows[:most]:
        print(
            f"garment {fb[0]}, confidence {fb[1]}, area {fb[2]:g}: {total}  ({'; '.join(parts)})"
        )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump")
    d.add_argument("dataset")
    d.add_argument("--labels")
    d.add_argument("--json", required=True)
    d.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE")
    d.add_argument("--frame", metavar="ROWSxCOLS", help="widen each frame to this size first")
    s = sub.add_parser("score")
    s.add_argument("dumps", nargs="+")
    g = sub.add_parser("grid")
    g.add_argument("dumps", nargs="+")
    args = ap.parse_args(argv)
    if args.cmd == "dump":
        size = None
        if args.frame:
            try:
                size = tuple(int(v) for v in args.frame.lower().split("x"))
            except ValueError:
                size = ()
            if len(size) != 2:
                ap.error(f"--frame takes ROWSxCOLS (e.g. 480x854), got {args.frame!r}")
        recs = dump(args.dataset, args.labels, _parse_overrides(args.param), size)
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(recs, fh)
        print(f"{args.json}: {len(recs)} samples")
    else:
        dumps = {}
        for p in args.dumps:
            with open(p, encoding="utf-8") as fh:
                dumps[p] = json.load(fh)
        (score if args.cmd == "score" else grid)(dumps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
