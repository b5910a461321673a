#!/usr/bin/env bash
# The paper's data protocol (profiles/reproduction.yaml: 100 demos, 5 random 70/30 splits, every
# test episode; the default's budgets) beside the default run, one task at a time so that each
# piece is a few tens of minutes and stands on its own:
#
#   bash scripts/reproduce.sh [task ...]      (no task: all five, one after another)
#   bash scripts/reproduce.sh --only curves [task ...]
#       one stage per task and what it needs (here: the baselines' learning curves at the
#       reproduction protocol), copied to reproduction/<task>/<stage>/
#   bash scripts/reproduce.sh --only ladder --set 'ladder.rungs=[goal_paper]' --tag goal peg_insertion
#       a param of the generated params.yaml overridden (repeatable; the key must exist), the piece
#       copied to reproduction/<task>/<stage>-<tag>/ (here: rungs added after the task's ladder ran)
#
# Each task runs `dvc repro` in its own copy of this checkout, .reproduction/<task>/ (ignored by
# git; the default run's artifacts, metrics and reports here are not touched), with base.tasks set
# to that task. Its reports, metrics and wall time are copied to reproduction/<task>/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH" MLFLOW_DISABLE_TELEMETRY=true
root=$PWD
only=""
tag=""
sets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --only) only=${2:?--only needs a stage name, e.g. --only curves}; shift 2 ;;
    --set) sets+=("${2:?--set needs KEY=VALUE, e.g. ladder.rungs=[goal_paper]}"); shift 2 ;;
    --tag) tag=${2:?--tag needs a name}; shift 2 ;;
    *) break ;;
  esac
done
if [ -n "$tag" ] && [ -z "$only" ]; then
  echo "error: --tag names a piece of --only STAGE; give --only too" >&2
  exit 2
fi
tasks=("$@")
if [ ${#tasks[@]} -eq 0 ]; then
  tasks=(peg_insertion kits_assembling beaker_filling excavating hanging)
fi
for task in "${tasks[@]}"; do
  python -c "import sys; from nodeil.tasks import task_names; t = sys.argv[1]; \
assert t in task_names(), f'unknown task {t!r}; allowed: {\", \".join(task_names())}'" "$task"
  work="$root/.reproduction/$task"
  # what the copy below is made of: this checkout's commit, and whether its code had edits
  commit=$(git rev-parse --short HEAD)
  dirty=$(git status --porcelain --untracked-files=no -- nodeil stages dvc.yaml profiles | grep -q . && echo " + edits" || true)
  mkdir -p "$work"
  # this checkout's tracked files (and untracked ones git does not ignore); the copy keeps its
  # own dvc.lock, cache, artifacts and metrics from an earlier run of the same task
  # (not reproduction/: the pieces are the copies' outputs, and another task's run may be rewriting them;
  # a tracked file deleted in the work tree is left out rather than failing tar)
  git ls-files -co --exclude-standard | grep -v -e '^dvc.lock$' -e '^metrics/' -e '^reports/' -e '^reproduction/' \
    | while IFS= read -r f; do if [ -e "$f" ]; then printf '%s\n' "$f"; fi; done | tar -cf - -T - | tar -xf - -C "$work"
  (
    cd "$work"
    [ -d .git ] || git init -q
    # one DVC cache with this checkout (DVC's shared cache): a stage whose command, deps and params
    # are the default run's (expert, demos: same seeds, same code) is restored from its run cache
    dvc cache dir --local "$root/.dvc/cache"
    python - "$task" "${sets[@]}" <<'EOF'
import os
import sys

import yaml

from nodeil.pipeline.profile import profile_data  # YAML 1.2, as DVC reads it (PyYAML would read 3e-4 as a string)

params = profile_data("reproduction")  # profiles/default.yaml with profiles/reproduction.yaml over it
params["base"]["tasks"] = [sys.argv[1]]
# every other section's task list (ablate, ladder) must be a subset of base.tasks
for name, section in params.items():
    if name != "base" and isinstance(section, dict) and "tasks" in section:
        section["tasks"] = [t for t in section["tasks"] if t == sys.argv[1]]
header = ["# written by scripts/reproduce.sh: profiles/default.yaml with profiles/reproduction.yaml over it"]
for item in sys.argv[2:]:  # --set KEY=VALUE: an existing key, a YAML value
    key, _, value = item.partition("=")
    *path, leaf = key.split(".")
    section = params
    for name in path:
        section = section.get(name) if isinstance(section, dict) else None
    if not isinstance(section, dict) or leaf not in section:
        raise SystemExit(f"--set {item}: no key {key!r} in the reproduction profile")
    section[leaf] = yaml.safe_load(value)
    header.append(f"# --set {item}")
# written whole, then renamed: a refused --set leaves the copy's last params.yaml as it was
with open("params.yaml.tmp", "w") as f:
    f.write("\n".join(header) + "\n")
    yaml.safe_dump(params, f, sort_keys=False)
os.replace("params.yaml.tmp", "params.yaml")
EOF
    python -c "from nodeil.registries import load_checked; load_checked('params.yaml')"
    start=$(date +%s)
    if [ -n "$only" ]; then
      dvc repro "$only@$task"
    else
      dvc repro
    fi
    end=$(date +%s)
    if [ -n "$only" ]; then
      # the stage's own piece: its metrics and its upstream stages', a table and a figure
      out="$root/reproduction/$task/$only${tag:+-$tag}"
      rm -rf "$out.tmp" && mkdir -p "$out.tmp/metrics"
      cp metrics/"$task"/*.json metrics/"$task"/*.csv "$out.tmp/metrics/"
      python -m nodeil.report.piece "$task" "$only" "$out.tmp"
      printf 'task %s, profile reproduction%s: dvc repro %s@%s %d s wall (%s -> %s, %s cores, code of commit %s%s)\n' \
        "$task" "${sets[*]:+ --set ${sets[*]}}" "$only" "$task" $((end - start)) "$(date -u -d @"$start" +%H:%M)" \
        "$(date -u -d @"$end" +%H:%M)" "$(nproc)" "$commit" "$dirty" | tee "$out.tmp/wall_time.txt"
      rm -rf "$out" && mv "$out.tmp" "$out"
      exit 0
    fi
    out="$root/reproduction/$task"
    rm -rf "$out.tmp" && mkdir -p "$out.tmp"
    cp -r reports/. "$out.tmp/"
    mkdir -p "$out.tmp/metrics" && cp metrics/"$task"/*.json metrics/"$task"/*.csv "$out.tmp/metrics/"
    printf 'task %s, profile reproduction%s: dvc repro %d s wall (%s -> %s, %s cores, code of commit %s%s)\n' "$task" "${sets[*]:+ --set ${sets[*]}}" \
      $((end - start)) "$(date -u -d @"$start" +%H:%M)" "$(date -u -d @"$end" +%H:%M)" "$(nproc)" "$commit" "$dirty" \
      | tee "$out.tmp/wall_time.txt"
    # the task's pieces (reproduction/<task>/<stage>[-<tag>]/, each from its own --only run) and
    # hand-written notes (*.md the report does not write) outlive a rerun of the whole task
    if [ -d "$out" ]; then
      for kept in "$out"/*/ "$out"/*.md; do
        name=$(basename "$kept")
        [ -e "$kept" ] && [ "$name" != metrics ] && [ ! -e "$out.tmp/$name" ] && cp -r "$kept" "$out.tmp/$name"
      done
    fi
    rm -rf "$out" && mv "$out.tmp" "$out"
  )
done
