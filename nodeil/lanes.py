"""Reproduce the pipeline with several ``dvc repro`` processes side by side, one task per lane.

``dvc repro`` runs one stage at a time, and on two cores many of our stages leave one core idle
(every baseline fit, the Dynamic-/Control-NODE fits at one thread, the sweep's long NODE-IL job).
The tasks' stage chains share no outputs until the report, so DVC's documented way to parallelise
applies: run ``dvc repro`` on disjoint targets at the same time ("Parallel stage execution",
https://dvc.org/doc/command-reference/repro). DVC releases its repo lock while a stage's command
runs and holds read/write locks on the stage's deps and outs; ``--wait-for-lock`` makes each lane
wait for the repo lock instead of failing when the other lane is saving its stage.

    python -m nodeil.lanes [--lanes 2]          # then nothing is left but the report

Each lane takes the next task from a queue (base.tasks order), runs every stage of that task, and
logs to ``logs/repro_<task>.log``. When every task is done, one plain ``dvc repro`` runs what is
left (the report). The outputs are the same as one ``dvc repro``'s: every stage is deterministic
given its inputs and none reads another task's outputs; only wall times differ.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict, deque
from pathlib import Path

LOG_DIR = Path("logs")


def task_targets(stage_names: list[str], tasks: list[str]) -> dict[str, list[str]]:
    """``{task: [stage@task, ...]}`` for the tasks in ``tasks`` order; stages without an ``@task``
    suffix (the report) are left for the final ``dvc repro``."""
    by_task: dict[str, list[str]] = defaultdict(list)
    for name in stage_names:
        stage, sep, item = name.partition("@")
        if sep and item in tasks:
            by_task[item].append(name)
    return {t: by_task[t] for t in tasks if by_task[t]}


def dvc_stage_names() -> list[str]:
    out = subprocess.run(["dvc", "stage", "list", "--all", "--name-only"], check=True, capture_output=True, text=True)
    return [line.strip() for line in out.stdout.splitlines() if line.strip()]


def _run_lane(queue: deque, lock: threading.Lock, results: dict[str, tuple[int, float]],
              procs: dict[str, subprocess.Popen]) -> None:
    while True:
        with lock:
            if not queue:
                return
            task, targets = queue.popleft()
        log = LOG_DIR / f"repro_{task}.log"
        t0 = time.monotonic()
        print(f"[lanes] {task}: {len(targets)} stages -> {log}", flush=True)
        with open(log, "w") as fh:
            proc = subprocess.Popen(["dvc", "--wait-for-lock", "repro", *targets], stdout=fh, stderr=subprocess.STDOUT,
                                    start_new_session=True)
            with lock:
                procs[task] = proc
            rc = proc.wait()
        results[task] = (rc, time.monotonic() - t0)
        print(f"[lanes] {task}: {'done' if rc == 0 else f'FAILED (exit {rc})'} in {results[task][1] / 60:.1f} min",
              flush=True)


def run_lanes(lanes: int, tasks: list[str]) -> int:
    """Run every task's stages in ``lanes`` side-by-side ``dvc repro`` processes, then the rest."""
    LOG_DIR.mkdir(exist_ok=True)
    targets = task_targets(dvc_stage_names(), tasks)
    queue: deque = deque(targets.items())
    lock = threading.Lock()
    results: dict[str, tuple[int, float]] = {}
    procs: dict[str, subprocess.Popen] = {}
    threads = [threading.Thread(target=_run_lane, args=(queue, lock, results, procs), daemon=True)
               for _ in range(max(1, min(lanes, len(queue))))]
    t0 = time.monotonic()
    try:
        for th in threads:
            th.start()
        for th in threads:
            while th.is_alive():
                th.join(timeout=1.0)
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (nodeil.signals)
        # one stop is enough: a second signal must not cut the clean-up short
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        with lock:
            queue.clear()
            for proc in procs.values():
                if proc.poll() is None:
                    # SIGTERM, not SIGINT: dvc ignores SIGINT while its stage runs; on SIGTERM it exits
                    # and its stage, which dies with its parent (nodeil.signals), unwinds cleanly
                    proc.terminate()
        for proc in procs.values():
            proc.wait()
        print("[lanes] interrupted; rerun to resume (finished stages are kept)", file=sys.stderr)
        return 130
    failed = [t for t, (rc, _) in results.items() if rc != 0]
    if failed:
        for t in failed:
            tail = (LOG_DIR / f"repro_{t}.log").read_text().splitlines()[-15:]
            print(f"[lanes] {t} failed; the end of logs/repro_{t}.log:\n  " + "\n  ".join(tail), file=sys.stderr)
        print(f"[lanes] {len(failed)} task(s) failed: {', '.join(failed)}; fix and rerun (finished stages are kept)",
              file=sys.stderr)
        return 1
    print(f"[lanes] all {len(results)} tasks in {(time.monotonic() - t0) / 60:.1f} min; now the rest (dvc repro)",
          flush=True)
    return subprocess.run(["dvc", "--wait-for-lock", "repro"]).returncode


def main(argv: list[str] | None = None) -> int:
    from nodeil.registries import load_checked
    from nodeil.signals import install_stop_handlers

    # SIGTERM (or run.sh dying) stops the lanes like Ctrl-C: each lane's dvc gets SIGINT, its stage
    # unwinds (atomic writes discarded, MLflow run KILLED), finished stages are kept
    install_stop_handlers()

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lanes", type=int, default=2, help="dvc repro processes side by side (default 2: one per core "
                                                         "pair of worker processes is enough on 2 cores)")
    ap.add_argument("--params", default="params.yaml")
    args = ap.parse_args(argv)
    if args.lanes < 1:
        ap.error(f"--lanes must be at least 1, got {args.lanes}")
    p = load_checked(args.params)
    return run_lanes(args.lanes, list(p.base.tasks))


if __name__ == "__main__":
    sys.exit(main())
