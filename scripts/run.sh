#!/usr/bin/env bash
# Set everything up (system packages, venv) and reproduce the whole pipeline on params.yaml.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH" MLFLOW_DISABLE_TELEMETRY=true
[ -d .git ] || git init -q
# one run per checkout, refused at once (before it opens an MLflow run); the kernel drops the lock
# when this shell dies, SIGKILL included (nodeil.pipeline.lanes takes its own lock too)
mkdir -p logs
exec 9>>logs/.run.lock
if ! flock -n 9; then
  echo "[run.sh] another run holds logs/.run.lock ($(cat logs/.run.owner 2>/dev/null || echo 'pid unknown')):" \
       "wait for it to finish, or stop it (Ctrl-C there; finished stages are kept)" >&2
  exit 3
fi
echo "pid $$, started $(date -u +%Y-%m-%dT%H:%MZ)" > logs/.run.owner
# one MLflow parent run groups this repro's stage runs (nodeil.pipeline.tracking)
NODEIL_PARENT_RUN=$(python -m nodeil.pipeline.tracking open-parent "dvc repro $(date -u +%Y-%m-%dT%H:%MZ)")
export NODEIL_PARENT_RUN
rc=0
if [ "$#" -gt 0 ]; then
  dvc repro "$@" || rc=$?          # explicit targets / options: plain dvc repro
else
  # every task's stages in side-by-side dvc repro lanes (DVC's documented parallel execution), then
  # the report; the outputs are those of one plain `dvc repro` (nodeil/pipeline/lanes.py)
  python -m nodeil.pipeline.lanes --lanes "${NODEIL_LANES:-2}" || rc=$?
fi
python -m nodeil.pipeline.tracking close-parent "$NODEIL_PARENT_RUN" "$rc"
# the stages' wall times, Table IV's train / step times: untracked, they differ on every run (nodeil/pipeline/timings.py)
[ "$rc" -ne 0 ] || python -m nodeil.pipeline.timings
exit "$rc"
