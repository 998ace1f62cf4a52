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
"$bin/clothgrasp" synth --engine physics --out "$out/physics" --count 4 --seed 7 --quiet \
  --preview "$out/physics_preview.png" --preview-count 4
echo "== clothgrasp detect: the learned detector (the default) on them (seed 7: not trained on;"
echo "   it finds 80 % of such key parts, the paper's chain 9 %: docs/accuracy.md)"
"$bin/clothgrasp" detect "$out"/physics/*.pcd --json > "$out/physics_detections.jsonl"
"$bin/python" - "$out/physics_detections.jsonl" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    d = json.loads(line)
    truth = json.load(open(d["file"][:-4] + ".json"))
    kp = truth.get("keypart") or {}
    want = kp.get("label") if kp.get("visible", True) and kp.get("label") != "none" else None
    print(f"{d['file'].split('/')[-1]:<20} {truth['class']:<7} labelled {str(want):<12} net {d['label']}")
PY
echo "== clothgrasp synth: 12 labelled scenes (shirts, t-shirts, pants; 15 % textiles, 10 % hidden key parts)"
"$bin/clothgrasp" synth --out "$out/data" --count 12 --seed 2026 --wrinkle medium --preview "$out/preview.png"
echo "== clothgrasp detect (the default detector, the learned net, bundled)"
"$bin/clothgrasp" detect "$out"/data/*.pcd --json --figure "$out/figures/detect.png" > "$out/detections.jsonl"
"$bin/python" - "$out/detections.jsonl" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    d = json.loads(line)
    pts = ", ".join(f"({p['uv'][0]}, {p['uv'][1]})" for p in d["grasp_points"]) or "-"
    print(f"{d['file'].split('/')[-1]:<28} {str(d['label']):<12} grasp uv {pts:<24} {d['timings_ms']['total']:.0f} ms")
PY
echo "== clothgrasp evaluate (the bundled net, all 12 scenes; -p keypart_detector:=paper: the paper's chain)"
"$bin/clothgrasp" evaluate --dataset "$out/data" --model bundled --json "$out/evaluation.json" \
  --markdown "$out/evaluation.md" --figures "$out/figures" --quiet
echo "demo written to $out/: physics_preview.png, physics_detections.jsonl, preview.png, detections.jsonl,"
echo "   figures/, evaluation.md"
