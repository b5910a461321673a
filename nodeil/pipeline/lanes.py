"""Reproduce the pipeline with several ``dvc repro`` processes side by side, one stage per lane.

``dvc repro`` runs one stage at a time, and on two cores many of our stages leave one core idle
(every baseline fit, the Dynamic-/Control-NODE fits at one thread, the sweep's long NODE-IL job).
Stages that share no outputs can run at once: DVC's documented way is ``dvc repro`` on disjoint
targets at the same time ("Parallel stage execution", https://dvc.org/doc/command-reference/repro).
DVC releases its repo lock while a stage's command runs and holds read/write locks on the stage's
deps and outs; ``--wait-for-lock`` makes each lane wait for the repo lock instead of failing when
the other lane is saving its stage.

    python -m nodeil.pipeline.lanes [--lanes 2]          # then nothing is left but the report

The unit of work is one stage (``dvc repro --single-item <stage@task>``), handed to a free lane
once every stage it depends on has finished, longest remaining chain first (a stage's duration is
its last ``wall_seconds`` in ``timings/<task>/<stage>.json``, or on a fresh clone the committed
``nodeil/pipeline/stage_seconds.json``: nodeil.pipeline.timings). With whole tasks per lane the last
task ran alone on one lane for 13 minutes; with stages, a task's sweep runs beside its own
Control-NODE fit. Each stage's output is appended to ``logs/repro_<task>.log``. When every task
stage is done, one plain ``dvc repro`` runs what is left (the report). The outputs are the same as
one ``dvc repro``'s: every stage is deterministic given its inputs; only wall times differ.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import os
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from nodeil.pipeline.timings import split_stage_name, stage_seconds

LOG_DIR = Path("logs")
#: seconds assumed for a stage that has no recorded wall time yet
DEFAULT_STAGE_SECONDS = 60.0


def task_targets(stage_names: list[str], tasks: list[str]) -> dict[str, list[str]]:
    """``{task: [stage@task, ...]}`` for the tasks in ``tasks`` order (a matrix instance
    ``baseline@task-method`` is its task's); stages without an ``@task`` suffix (the report) are
    left for the final ``dvc repro``."""
    by_task: dict[str, list[str]] = defaultdict(list)
    for name in stage_names:
        task = split_stage_name(name)[1]
        if task in tasks:
            by_task[task].append(name)
    return {t: by_task[t] for t in tasks if by_task[t]}


def critical_path(upstream: dict[str, set[str]], seconds: dict[str, float]) -> dict[str, float]:
    """Each stage's priority: its own seconds plus the longest chain of stages that wait for it."""
    downstream: dict[str, set[str]] = defaultdict(set)
    for stage, ups in upstream.items():
        for u in ups:
            downstream[u].add(stage)
    memo: dict[str, float] = {}

    def chain(stage: str) -> float:
        if stage not in memo:
            memo[stage] = seconds.get(stage, DEFAULT_STAGE_SECONDS) + max(
                (chain(d) for d in downstream[stage]), default=0.0)
        return memo[stage]

    return {s: chain(s) for s in upstream}


class StageQueue:
    """Hands out stages whose upstream stages have all finished, highest priority first.

    After a failure nothing new is handed out (the stages already running finish)."""

    def __init__(self, upstream: dict[str, set[str]], priority: dict[str, float]):
        self.upstream = {s: set(u) & set(upstream) for s, u in upstream.items()}
        self.priority = priority
        self.pending = set(upstream)
        self.running: set[str] = set()
        self.done: set[str] = set()
        self.failed: set[str] = set()
        self.cond = threading.Condition()

    def ready(self) -> list[str]:
        return sorted((s for s in self.pending if self.upstream[s] <= self.done),
                      key=lambda s: (-self.priority.get(s, 0.0), s))

    def take(self) -> str | None:
        """The next stage to run, waiting while only running stages can unblock one; None when done."""
        with self.cond:
            while True:
                if self.failed or not self.pending:
                    return None
                ready = self.ready()
                if ready:
                    self.pending.discard(ready[0])
                    self.running.add(ready[0])
                    return ready[0]
                if not self.running:  # nothing runs and nothing is ready: a cycle or a missing stage
                    raise RuntimeError(f"stages {sorted(self.pending)} wait for stages that never run")
                self.cond.wait()

    def finish(self, stage: str, ok: bool) -> None:
        with self.cond:
            self.running.discard(stage)
            (self.done if ok else self.failed).add(stage)
            self.cond.notify_all()

    def stop(self) -> None:
        with self.cond:
            self.pending.clear()
            self.cond.notify_all()


def dvc_stage_graph(tasks: list[str]) -> dict[str, set[str]]:
    """``{stage@task: {the stage@task stages it depends on}}`` for the tasks in ``tasks``."""
    from dvc.repo import Repo

    with Repo() as repo:
        graph = repo.index.graph  # edges point from a stage to the stages it depends on
        names = {s: s.addressing for s in graph}
        wanted = {n for ts in task_targets(list(names.values()), tasks).values() for n in ts}
        return {names[s]: {names[u] for u in graph.successors(s)} & wanted for s in graph if names[s] in wanted}


#: argv: the runner's pid, then the command; a runner that died before the death signal was set
#: (the child was still starting) is caught by the parent pid check
_DIE_WITH_PARENT_THEN_EXEC = ("import os, sys; from nodeil.pipeline.signals import die_with_parent; die_with_parent(); "
                              "os.getppid() == int(sys.argv[1]) or sys.exit('[lanes] the runner died: not started'); "
                              "os.execvp(sys.argv[2], sys.argv[2:])")


def start_child(cmd: list[str], log: Any) -> subprocess.Popen:
    """A lane's process: in a session of its own (a Ctrl-C in the terminal reaches the runner, which
    stops the lanes in order), and killed with SIGTERM when the runner dies, even by SIGKILL (the
    stage dies with its dvc, nodeil.pipeline.signals): a stage must never outlive the runner that started it."""
    # the death signal is set by the child itself, then it execs the command (the setting survives
    # exec): a preexec_fn would run between fork and exec in a process with the lanes' threads, which
    # Python documents as unsafe (the child can deadlock)
    return subprocess.Popen([sys.executable, "-c", _DIE_WITH_PARENT_THEN_EXEC, str(os.getpid()), *cmd], stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)


#: one runner per checkout: two would walk the DAG side by side and fail at the first stage both want
LOCK = LOG_DIR / ".lanes.lock"


@contextlib.contextmanager
def run_lock(path: Path = LOCK) -> Iterator[None]:
    """Hold the checkout's run lock (flock: the kernel releases it when the holder dies, SIGKILL
    included); refuse at once, naming the holder, if another runner has it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            raise SystemExit(f"[lanes] another run holds {path} ({holder}): wait for it to finish, or stop it "
                             f"(Ctrl-C there; finished stages are kept)") from None
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()}, started {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
        f.flush()
        try:
            yield
        finally:
            f.seek(0)
            f.truncate()


def _run_lane(queue: StageQueue, results: dict[str, tuple[int, float]], procs: dict[str, subprocess.Popen]) -> None:
    while (stage := queue.take()) is not None:
        task = split_stage_name(stage)[1]
        t0 = time.monotonic()
        print(f"[lanes] {stage} ...", flush=True)
        with queue.cond:
            log = open(LOG_DIR / f"repro_{task}.log", "a")
        with log:
            proc = start_child(["dvc", "--wait-for-lock", "repro", "--single-item", stage], log)
            with queue.cond:
                procs[stage] = proc
            rc = proc.wait()
        results[stage] = (rc, time.monotonic() - t0)
        print(f"[lanes] {stage}: {'done' if rc == 0 else f'FAILED (exit {rc})'} in {results[stage][1] / 60:.1f} min",
              flush=True)
        queue.finish(stage, rc == 0)


def run_lanes(lanes: int, tasks: list[str]) -> int:
    """Run every task's stages on ``lanes`` side-by-side ``dvc repro`` processes, then the rest."""
    LOG_DIR.mkdir(exist_ok=True)
    # params.yaml checked before any lane starts (every stage depends on params_check, which the
    # lanes' --single-item runs would skip): a bad key stops here, before DVC deletes any output
    if subprocess.run(["dvc", "--wait-for-lock", "repro", "--single-item", "params_check"]).returncode != 0:
        print("[lanes] params_check failed: nothing ran", file=sys.stderr)
        return 2
    upstream = dvc_stage_graph(tasks)
    for task in task_targets(list(upstream), tasks):
        (LOG_DIR / f"repro_{task}.log").write_text("")
    queue = StageQueue(upstream, critical_path(upstream, stage_seconds(list(upstream))))
    results: dict[str, tuple[int, float]] = {}
    procs: dict[str, subprocess.Popen] = {}
    threads = [threading.Thread(target=_run_lane, args=(queue, results, procs), daemon=True)
               for _ in range(max(1, min(lanes, len(upstream))))]
    t0 = time.monotonic()
    try:
        for th in threads:
            th.start()
        for th in threads:
            while th.is_alive():
                th.join(timeout=1.0)
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (nodeil.pipeline.signals)
        # one stop is enough: a second signal must not cut the clean-up short
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        queue.stop()
        with queue.cond:
            for proc in procs.values():
                if proc.poll() is None:
                    # SIGTERM, not SIGINT: dvc ignores SIGINT while its stage runs; on SIGTERM it exits
                    # and its stage, which dies with its parent (nodeil.pipeline.signals), unwinds cleanly
                    proc.terminate()
        for proc in list(procs.values()):
            proc.wait()
        print("[lanes] interrupted; rerun to resume (finished stages are kept)", file=sys.stderr)
        return 130
    failed = sorted(s for s, (rc, _) in results.items() if rc != 0)
    if failed:
        for s in failed:
            tail = (LOG_DIR / f"repro_{split_stage_name(s)[1]}.log").read_text().splitlines()[-15:]
            print(f"[lanes] {s} failed; the end of its log:\n  " + "\n  ".join(tail), file=sys.stderr)
        print(f"[lanes] {len(failed)} stage(s) failed: {', '.join(failed)}; fix and rerun (finished stages are kept)",
              file=sys.stderr)
        return 1
    print(f"[lanes] all {len(results)} task stages in {(time.monotonic() - t0) / 60:.1f} min; now the rest (dvc repro)",
          flush=True)
    return subprocess.run(["dvc", "--wait-for-lock", "repro"]).returncode


def main(argv: list[str] | None = None) -> int:
    from nodeil.config import ParamsError
    from nodeil.pipeline.signals import install_stop_handlers
    from nodeil.registries import load_checked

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
    try:
        p = load_checked(args.params)
    except ParamsError as e:  # before any dvc process starts: nothing ran, nothing was deleted
        print(f"[lanes] params error: {e}", file=sys.stderr)
        return 2
    with run_lock():
        return run_lanes(args.lanes, list(p.base.tasks))


if __name__ == "__main__":
    sys.exit(main())
