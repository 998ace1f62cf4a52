#!/usr/bin/env bash
# Install everything clothgrasp_ros needs on a fresh Debian 12 / Ubuntu 24.04:
# system libraries (open3d needs libusb-1.0-0; pcl-tools is the VFH reference
# used by the parity tests; chromium and chromium-driver run the annotation
# page's browser test) and a virtual environment .venv with
# `pip install -e '.[ros,test,physics,learn]'` (physics: MuJoCo, for `synth --engine physics`
# and its tests; learn: torch, onnx and onnxruntime, for `train --detector net` and the
# net's export tests).  torch is pinned to the CPU build 2.13.0+cpu first: from a local
# wheel folder (pip's find-links) or PyTorch's CPU index, about 2 minutes with onnx and
# onnxruntime on two cores; a plain `pip install torch` from PyPI pulls a CUDA build with
# about 3 GB of nvidia packages.  Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
need=()
for pkg in libusb-1.0-0 libgl1 libgomp1 pcl-tools chromium chromium-driver; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ "${#need[@]}" -gt 0 ]; then
  $SUDO apt-get update -qq
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}"
fi
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# torch's CPU build: the local wheel folder's, else PyTorch's CPU index; only then PyPI's
# default build (CUDA, about 3 GB)
if ! .venv/bin/python -m pip install -q 'torch==2.13.0+cpu' 2>/dev/null; then
  .venv/bin/python -m pip install -q torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu \
    || .venv/bin/python -m pip install -q torch==2.13.0
fi
.venv/bin/python -m pip install -q -e '.[ros,test,physics,learn]'
