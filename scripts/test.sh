#!/usr/bin/env bash
# Set everything up and run the test suite (lint, types, pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH" MLFLOW_DISABLE_TELEMETRY=true
ruff check nodeil stages tests benchmarks
mypy
pytest "$@"
