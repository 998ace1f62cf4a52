#!/usr/bin/env python3
"""Real frames against synthetic datasets, side by side: how real do the scenes look?

For every frame of each set, measured the same way:

* the sensor statistics of :func:`clothgrasp_ros.synth.sensor.frame_statistics`
  (the figures ``test/test_synth_realism.py`` checks): disparity step, NaN
  share, table noise at 1 m;
* the garment's height above the table (median and 90th percentile over the
  garment, mm; table plane by :func:`~clothgrasp_ros.perception.scene.segmentation.fit_table_plane`);
* the wrinkles: the detector's vesselness on the garment (median and 90th
  percentile) and its roughness (``GraspDetector.analyse_wrinkles``: entropy
  and mean of the vesselness);
* the entropy of the normals on the garment (the key-part stage's
  :func:`~clothgrasp_ros.perception.keypart.paper.entropy.orientation_entropy`, its radius and
  bins, median over the garment, nats);
* for a shirt with its key part outlined, the collar basin (:func:`collar_basin`):
  whether the largest closed basin of the garment's height map lies on the
  collar, as it does where a real collar stands around the neck opening.

The garment is each frame's labelled mask (the real frames' labels folder,
a synthetic sample's ``NAME_mask.png``), eroded by 7 px on every set alike:
on most real frames the depth lies 5-25 px beside the colour image the
masks were drawn on (``data/realdata_labels/README.md``), so the border
pixels would measure the table.

Usage::

    python tools/realism_compare.py --set real=../shared/realdata:data/realdata_labels \\
        --set procedural=PROC_DIR --set physics=PHYS_DIR \\
        --json realism.json --markdown realism.md

Each ``--set NAME=FRAMES[:LABELS]``; the first set is the reference the others
are compared with (a synthetic set is "closer" on a measure when its median
lies nearer the reference's median). Frames are read, never written.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from clothgrasp_ros.io.dataset import iter_dataset  # noqa: E402

#: (key, label, unit scale) of the measures, in table order.
MEASURES = [
    ("inv_depth_step", "disparity step (1/m)", 1.0),
    ("nan_fraction", "pixels without depth (%)", 100.0),
    ("table_noise_1m", "table noise at 1 m (mm)", 1000.0),
    ("height_median", "garment height above table, median (mm)", 1000.0),
    ("height_p90", "garment height above table, 90th pct (mm)", 1000.0),
    ("vesselness_median", "vesselness on garment, median", 1.0),
    ("vesselness_p90", "vesselness on garment, 90th pct", 1.0),
    ("roughness_entropy", "roughness (vesselness entropy)", 1.0),
    ("roughness_mean", "roughness (vesselness mean)", 1.0),
    ("normal_entropy", "entropy of normals on garment, median (nats)", 1.0),
]
ERODE_PX = 7
ONLY = ("all", "garments", "textiles")
#: Collar basin: least depth (m) and area (px) of a basin, and how far around the key
#: part's outline (px) a basin still counts as on the collar (the real frames' depth lies up
#: to 25 px beside the colour image their outlines were drawn on).
BASIN_DEPTH = 0.003
BASIN_MIN_PX = 50
BASIN_REACH_PX = 30


def collar_basin(cloud, mask, polygon, plane) -> dict:
    """Whether the largest closed basin of the garment's height map lies on the collar.

    The height above the table over the garment mask (missing depth inpainted,
    a 5 px median against the sensor's noise; 0 off the garment), its
    grey-level hole filling (morphological reconstruction by erosion from the
    image border): a basin is a connected region at least ``BASIN_DEPTH``
    below its filling, ``BASIN_MIN_PX`` pixels or more, so closed all round
    by higher cloth. The largest is on the collar when most of it lies within
    ``BASIN_REACH_PX`` of the key part's outline (the neck opening ringed by a
    standing collar).

    Parameters
    ----------
    cloud : OrganizedCloud
    mask : (H, W) bool
        Garment.
    polygon : list of [u, v]
        The key part's outline (pixels).
    plane : (4,) array
        Table plane ``n . p + d = 0`` in the camera frame, ``n`` toward the camera.

    Returns
    -------
    dict
        ``on_collar`` (bool), ``basin_px`` (largest basin's area, 0 when none),
        ``basin_depth_mm`` (its deepest point below the filling).
    """
    from skimage.morphology import reconstruction

    h = (cloud.xyz.astype(np.float64) @ plane[:3] + plane[3]).astype(np.float32)
    h = np.where(mask, h, 0.0).astype(np.float32)
    hole = (mask & ~np.isfinite(h)).astype(np.uint8)
    h = np.nan_to_num(h, nan=0.0)
    if hole.any():
        h = cv2.inpaint(h, hole, 3, cv2.INPAINT_TELEA)
    h = cv2.medianBlur(np.clip(h, 0.0, 0.5).astype(np.float32), 5)
    seed = h.copy()
    seed[1:-1, 1:-1] = h.max()
    filled = reconstruction(seed, h, method="erosion")
    deep = (filled - h) > BASIN_DEPTH
    n, lab, st, _ = cv2.connectedComponentsWithStats(deep.astype(np.uint8), connectivity=8)
    out = {"on_collar": False, "basin_px": 0, "basin_depth_mm": 0.0}
    if n <= 1:
        return out
    k = 1 + int(np.argmax(st[1:, cv2.CC_STAT_AREA]))
    area = int(st[k, cv2.CC_STAT_AREA])
    if area < BASIN_MIN_PX:
        return out
    basin = lab == k
    key = np.zeros(mask.shape, np.uint8)
    if len(polygon) >= 3:
        poly = np.round(np.asarray(polygon, np.float64)).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(key, [poly], 1)
        size = 2 * BASIN_REACH_PX + 1
        key = cv2.dilate(key, np.ones((size, size), np.uint8))
    out["basin_px"] = area
    out["basin_depth_mm"] = round(float((filled - h)[basin].max()) * 1000.0, 2)
    out["on_collar"] = bool((key[basin] > 0).mean() > 0.5)
    return out


def frame_measures(detector, cloud, mask) -> dict:
    """The measures of one frame (``mask``: (H, W) bool garment, or None to segment)."""
    from clothgrasp_ros.perception.keypart.paper.entropy import orientation_entropy
    from clothgrasp_ros.perception.scene.segmentation import fit_table_plane
    from clothgrasp_ros.synth.sensor import frame_statistics

    out = dict(frame_statistics(cloud))
    if mask is None:
        mask = detector.prepare(cloud).garment
    garment = cv2.erode(mask.astype(np.uint8), np.ones((2 * ERODE_PX + 1,) * 2, np.uint8)) > 0
    garment &= cloud.valid
    plane, _ = fit_table_plane(cloud, distance=0.006)
    h = cloud.xyz[garment].astype(np.float64) @ plane[:3] + plane[3]
    out["height_median"] = float(np.median(h)) if h.size else float("nan")
    out["height_p90"] = float(np.percentile(h, 90)) if h.size else float("nan")
    prep = detector.prepare(cloud, garment_mask=garment)
    wr = detector.analyse_wrinkles(prep)
    ves = wr.vesselness[prep.garment]
    out["vesselness_median"] = float(np.median(ves)) if ves.size else float("nan")
    out["vesselness_p90"] = float(np.percentile(ves, 90)) if ves.size else float("nan")
    out["roughness_entropy"] = float(wr.roughness.get("entropy", np.nan))
    out["roughness_mean"] = float(wr.roughness.get("mean", np.nan))
    c = detector.config
    ent = orientation_entropy(
        prep.normals,
        c.entropy_radius_px,
        bins=c.entropy_bins,
        mask=prep.garment,
        stride=2,
        only=prep.garment,
    )
    e = ent[prep.garment]
    e = e[np.isfinite(e)]
    out["normal_entropy"] = float(np.median(e)) if e.size else float("nan")
    out["garment_px"] = int(garment.sum())
    return out


def _basin_of(sample, plane_cloud) -> dict:
    """The collar basin of a sample, or None when it is not a shirt with its key part outlined."""
    from clothgrasp_ros.perception.scene.segmentation import fit_table_plane

    kp = sample.meta.get("keypart") or {}
    if sample.meta.get("class") != "shirt" or len(kp.get("polygon_uv") or []) < 3:
        return None
    if not kp.get("visible", False) or sample.mask is None:
        return None
    plane, _ = fit_table_plane(plane_cloud, distance=0.006)
    return collar_basin(sample.cloud, sample.mask.astype(bool), kp["polygon_uv"], plane)


def measure_set(folder, labels=None, limit=None, only="all") -> list:
    """Measures of the frames of a dataset folder (labels apart or beside the frames).

    ``only``: ``"all"``, ``"garments"`` (class shirt, t-shirt, pants) or
    ``"textiles"`` (class none); ``limit``: at most this many of them.
    """
    from clothgrasp_ros.perception.pipeline import GraspDetector

    if only not in ONLY:
        raise ValueError(f"only must be one of {ONLY}, got {only!r}")
    det = GraspDetector()
    rows = []
    for s in iter_dataset(folder, labels):
        if limit is not None and len(rows) >= limit:
            break
        textile = s.meta.get("class") == "none"
        if (only == "garments" and textile) or (only == "textiles" and not textile):
            continue
        m = frame_measures(det, s.cloud, s.mask)
        m["name"] = s.name
        m["class"] = s.meta.get("class")
        m["collar_basin"] = _basin_of(s, s.cloud)
        rows.append(m)
    if not rows:
        raise ValueError(f"{folder}: no frames")
    return rows


def summarise(rows) -> dict:
    """Per measure: median, 25th and 75th percentiles over the frames."""
    out = {}
    for key, _, _ in MEASURES:
        v = np.array([r[key] for r in rows], float)
        v = v[np.isfinite(v)]
        out[key] = {
            "median": float(np.median(v)) if v.size else None,
            "p25": float(np.percentile(v, 25)) if v.size else None,
            "p75": float(np.percentile(v, 75)) if v.size else None,
            "frames": int(v.size),
        }
    return out


def markdown(summary: dict, names: list) -> str:
    """A table: one row per measure, ``median [p25, p75]`` per set, and which set is closer."""
    ref = names[0]
    head = ["measure"] + [f"{n} ({summary[n]['_frames']} frames)" for n in names]
    if len(names) > 2:
        head.append(f"closest to {ref}")
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for key, label, scale in MEASURES:
        cells = [label]
        for n in names:
            s = summary[n][key]
            if s["median"] is None:
                cells.append("-")
                continue
            fmt = "{:.3g}"
            cells.append(
                f"{fmt.format(s['median'] * scale)} "
                f"[{fmt.format(s['p25'] * scale)}, {fmt.format(s['p75'] * scale)}]"
            )
        if len(names) > 2:
            r = summary[ref][key]["median"]
            gaps = {
                n: abs(summary[n][key]["median"] - r)
                for n in names[1:]
                if summary[n][key]["median"] is not None and r is not None
            }
            cells.append(min(gaps, key=gaps.get) if gaps else "-")
        lines.append("| " + " | ".join(cells) + " |")
    basin = [summary[n].get("_basin") for n in names]
    if any(b and b["frames"] for b in basin):
        cells = ["largest closed basin on the collar (shirts with the key part in view)"]
        cells += [f"{b['on_collar']} of {b['frames']}" if b else "-" for b in basin]
        if len(names) > 2:
            cells.append("")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _tile(sample, size=(200, 150)) -> np.ndarray:
    """A frame's colour image over its height above the table (0-5 cm, jet), BGR uint8."""
    from clothgrasp_ros.perception.scene.segmentation import fit_table_plane

    rgb = sample.cloud.rgb if sample.cloud.rgb is not None else np.zeros((*sample.cloud.shape, 3))
    plane, _ = fit_table_plane(sample.cloud, distance=0.006)
    h = sample.cloud.xyz.astype(np.float64) @ plane[:3] + plane[3]
    h8 = (np.nan_to_num(np.clip(h / 0.05, 0.0, 1.0)) * 255).astype(np.uint8)
    hv = cv2.applyColorMap(h8, cv2.COLORMAP_JET)
    hv[~np.isfinite(h)] = 0
    top = cv2.resize(np.ascontiguousarray(rgb[..., ::-1]).astype(np.uint8), size)
    bottom = cv2.resize(hv, size, interpolation=cv2.INTER_NEAREST)
    tile = np.concatenate([top, bottom], 0)
    cv2.putText(tile, sample.name[:24], (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 2)
    cv2.putText(tile, sample.name[:24], (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
    return tile


def contact_sheet(sets, path, count: int = 12, per_row: int = 6, only: str = "all") -> None:
    """Write ``count`` frames of each set (evenly spread over it) side by side as a PNG.

    ``sets``: ``[(name, folder, labels), ...]``; each set is a block of rows of
    ``per_row`` frames, each frame its colour image over its height map; ``only``
    as :func:`measure_set`.
    """
    blocks = []
    for name, folder, labels in sets:
        samples = [
            x
            for x in iter_dataset(folder, labels)
            if only == "all" or (only == "textiles") == (x.meta.get("class") == "none")
        ]
        if not samples:
            raise ValueError(f"{folder}: no frames")
        pick = np.unique(np.linspace(0, len(samples) - 1, min(count, len(samples))).round())
        tiles = [_tile(samples[int(i)]) for i in pick]
        while len(tiles) % per_row:
            tiles.append(np.zeros_like(tiles[0]))
        rows = [np.concatenate(tiles[i : i + per_row], 1) for i in range(0, len(tiles), per_row)]
        head = np.full((28, rows[0].shape[1], 3), 255, np.uint8)
        cv2.putText(
            head,
            f"{name} ({len(pick)} of {len(samples)})",
            (6, 20),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.6,
            (0, 0, 0),
            1,
        )
        blocks.append(np.concatenate([head] + rows, 0))
    width = max(b.shape[1] for b in blocks)
    blocks = [
        np.pad(b, ((0, 0), (0, width - b.shape[1]), (0, 0)), constant_values=255) for b in blocks
    ]
    if not cv2.imwrite(os.fspath(path), np.concatenate(blocks, 0)):
        raise ValueError(f"{path}: could not write the image")


def _parse_set(text):
    if "=" not in text:
        raise ValueError(f"--set must be NAME=FRAMES[:LABELS], got {text!r}")
    name, rest = text.split("=", 1)
    frames, _, labels = rest.partition(":")
    if not os.path.isdir(frames):
        raise ValueError(f"{frames}: not a folder")
    if labels and not os.path.isdir(labels):
        raise ValueError(f"{labels}: not a folder")
    return name, frames, labels or None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--set",
        action="append",
        required=True,
        metavar="NAME=FRAMES[:LABELS]",
        help="a set of frames; the first is the reference (repeatable)",
    )
    p.add_argument("--limit", type=int, help="at most this many frames per set")
    p.add_argument(
        "--only",
        choices=ONLY,
        default="all",
        help="the frames of class shirt / tshirt / pants (garments) or none (textiles) only: "
        "the sets mix them in different shares (the real one is half textiles)",
    )
    p.add_argument("--json", help="write the per-frame measures and the summary here")
    p.add_argument("--markdown", help="write the table here (default: print it)")
    p.add_argument(
        "--sheet",
        metavar="PNG",
        help="also write a contact sheet: 12 frames of each set (of --only), colour over "
        "height (0-5 cm)",
    )
    args = p.parse_args(argv)
    try:
        sets = [_parse_set(s) for s in args.set]
        if args.limit is not None and args.limit < 1:
            raise ValueError(f"--limit must be >= 1, got {args.limit}")
        if args.sheet:
            contact_sheet(sets, args.sheet, only=args.only)
        frames, summary = {}, {}
        for name, folder, labels in sets:
            rows = measure_set(folder, labels, args.limit, args.only)
            frames[name] = rows
            summary[name] = summarise(rows)
            summary[name]["_frames"] = len(rows)
            basins = [r["collar_basin"] for r in rows if r.get("collar_basin") is not None]
            summary[name]["_basin"] = {
                "frames": len(basins),
                "on_collar": sum(b["on_collar"] for b in basins),
            }
    except ValueError as exc:
        print(f"realism_compare: error: {exc}", file=sys.stderr)
        return 2
    names = [s[0] for s in sets]
    table = markdown(summary, names)
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as f:
            f.write(table)
    else:
        print(table)
    if args.json:
        doc = {
            "sets": {n: {"frames": f, "labels": lab} for n, f, lab in sets},
            "summary": summary,
            "frames": frames,
            "erode_px": ERODE_PX,
            "only": args.only,
        }
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=1, sort_keys=True)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
