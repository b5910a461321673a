#!/usr/bin/env bash
# Set everything up (system packages, venv) and reproduce the whole pipeline on params.yaml.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH" MLFLOW_DISABLE_TELEMETRY=true
[ -d .git ] || git init -q
dvc repro "$@"
