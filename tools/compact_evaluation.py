"""Shrink an evaluate JSON for docs/results/: the tables, counts, rejection, segmentation,
paper and protocol, and one short record per sample (no contours), plus the commit.

    python tools/compact_evaluation.py FULL.json OUT.json
"""

from __future__ import annotations

import json
import subprocess
import sys

KEEP = (
    "name",
    "class",
    "label",
    "pred_label",
    "keypart_visible",
    "garment_iou",
    "best_iou",
    "keypart_distance_m",
    "located",
)


def compact(full: dict) -> dict:
    out = {k: v for k, v in full.items() if k != "records"}
    out["records_compact"] = [
        {k: (round(r[k], 3) if isinstance(r.get(k), float) else r.get(k)) for k in KEEP if k in r}
        for r in full.get("records", [])
    ]
    try:
        out["commit"] = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        out["commit"] = None
    return out


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    with open(args[0], encoding="utf-8") as f:
        full = json.load(f)
    with open(args[1], "w", encoding="utf-8") as f:
        json.dump(compact(full), f, indent=1)
        f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
