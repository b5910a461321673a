#!/usr/bin/env bash
# One-shot set-up of a fresh Debian bookworm machine (or re-run: every step is idempotent).
#  1. system packages: Vulkan loader + Mesa 25 lavapipe from bookworm-backports
#     (SAPIEN 3 needs a Vulkan device even with rendering off; bookworm's Mesa 22 is too old)
#  2. a virtual environment in .venv with the pinned Python stack (torch first, alone:
#     any looser order pulls a multi-GB CUDA build)
set -euo pipefail
cd "$(dirname "$0")/.."
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"

if ! ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || ! dpkg -s libvulkan1 >/dev/null 2>&1 \
   || ! dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null | grep -q '^25'; then
  echo "[setup] installing Vulkan loader + Mesa lavapipe from bookworm-backports"
  if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
    echo "deb http://deb.debian.org/debian bookworm-backports main" | $SUDO tee /etc/apt/sources.list.d/backports.list >/dev/null
  fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq git >/dev/null
fi

PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv"
  "$PY" -m venv .venv
fi
STAMP=.venv/.nodeil-installed
if [ ! -f "$STAMP" ] || ! cmp -s requirements.lock "$STAMP"; then
  echo "[setup] installing Python packages (torch first, pinned; ~2 min)"
  # (pip warns about optional local index folders that this machine may lack: filtered out)
  # a failing pip fails the set-up (pipefail; only grep's "nothing left to print" is tolerated)
  pip_install() { .venv/bin/python -m pip install -q "$@" 2>&1 | { grep -v "is ignored: it is neither" || true; }; }
  pip_install "torch==2.13.0"
  pip_install -r requirements.lock
  .venv/bin/python -c "import torch, mani_skill, sapien, torchdiffeq, stable_baselines3, mlflow, dvc" 
  cp requirements.lock "$STAMP"
fi
.venv/bin/python -m pip install -q --no-deps -e . >/dev/null
# DVC analytics off for this project (also in .dvc/config); MLflow telemetry off via env in scripts.
echo "[setup] done"
