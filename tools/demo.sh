#!/usr/bin/env bash
# The README's first command: install everything (tools/setup.sh), make a small
# handful of physically simulated scenes (the task as it looks), a small labelled
# procedural dataset, find the key part and the grasp points in the latter with
# the bundled model, and score the detections against the ground truth.
# Output: demo/ (datasets, previews, detections.jsonl, figures, evaluation tables).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
bin=.venv/bin
out=${1:-demo}
mkdir -p "$out"
echo "== clothgrasp synth --engine physics: 4 simulated scenes (MuJoCo cloth: a standing collar, folds; a few s each)"
"$bin/clothgrasp" synth --engine physics --out "$out/physics" --count 4 --seed 2026 --quiet \
  --preview "$out/physics_preview.png" --preview-count 4
echo "   $out/physics_preview.png: what the learned detector trains on; the bundled model (trained on"
echo "   the procedural scenes) does not find their key parts yet, so it is scored on those below"
echo "== clothgrasp synth: 12 labelled scenes (shirts, t-shirts, pants; 15 % textiles, 10 % hidden key parts)"
"$bin/clothgrasp" synth --out "$out/data" --count 12 --seed 2026 --wrinkle medium --preview "$out/preview.png"
echo "== clothgrasp detect (bundled model)"
"$bin/clothgrasp" detect "$out"/data/*.pcd --json --figure "$out/figures/detect.png" > "$out/detections.jsonl"
"$bin/python" - "$out/detections.jsonl" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    d = json.loads(line)
    pts = ", ".join(f"({p['uv'][0]}, {p['uv'][1]})" for p in d["grasp_points"]) or "-"
    print(f"{d['file'].split('/')[-1]:<28} {str(d['label']):<12} grasp uv {pts:<24} {d['timings_ms']['total']:.0f} ms")
PY
echo "== clothgrasp evaluate (bundled model, all 12 scenes)"
"$bin/clothgrasp" evaluate --dataset "$out/data" --model bundled --json "$out/evaluation.json" \
  --markdown "$out/evaluation.md" --figures "$out/figures" --quiet
echo "demo written to $out/: physics_preview.png, preview.png, detections.jsonl, figures/, evaluation.md"
