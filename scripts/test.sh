#!/usr/bin/env bash
# Set everything up and run the test suite (lint, types, pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH" MLFLOW_DISABLE_TELEMETRY=true
ruff check nodeil stages tests benchmarks
mypy
# Two pytest workers, a test module each at a time (--dist loadfile: a module's tests share its
# fixtures and run in file order on one worker). tests/conftest.py puts the two pipeline modules
# (each builds and reruns the smoke DAG; ~3/4 of the time between them) first and
# --no-loadscope-reorder keeps them there, so they start at once, one on each worker, and the other
# modules follow. NODEIL_TEST_WORKERS=0 runs everything in one process; --durations prints the
# slowest tests, where to look when CI gets slow.
pytest -n "${NODEIL_TEST_WORKERS:-2}" --dist loadfile --no-loadscope-reorder --durations=15 "$@"
