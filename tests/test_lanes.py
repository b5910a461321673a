"""nodeil.pipeline.lanes: which stages each side-by-side dvc repro lane gets."""

import os

from nodeil.pipeline.lanes import task_targets


def test_each_task_gets_its_own_stages_and_the_report_is_left_for_the_end():
    names = ["expert@peg", "expert@kits", "demos@peg", "ablate@peg", "demos@kits", "report", "sweep@kits"]
    got = task_targets(names, ["kits", "peg"])
    assert list(got) == ["kits", "peg"]  # lanes take tasks in base.tasks order
    assert got == {"kits": ["expert@kits", "demos@kits", "sweep@kits"],
                   "peg": ["expert@peg", "demos@peg", "ablate@peg"]}
    assert not any("report" in t for ts in got.values() for t in ts)


def test_a_matrix_instance_belongs_to_its_task():
    got = task_targets(["baseline@peg-bc", "baseline@kits-gail", "evaluate@peg", "report"], ["peg", "kits"])
    assert got == {"peg": ["baseline@peg-bc", "evaluate@peg"], "kits": ["baseline@kits-gail"]}


def test_tasks_outside_base_tasks_are_not_run():
    assert task_targets(["expert@peg", "expert@old_task"], ["peg"]) == {"peg": ["expert@peg"]}


def test_a_stage_list_without_task_stages_gives_no_lanes():
    assert task_targets(["report"], ["peg"]) == {}


# --- the stage scheduler --------------------------------------------------------------------
import heapq  # noqa: E402

import pytest  # noqa: E402

from nodeil.pipeline.lanes import StageQueue, critical_path  # noqa: E402

#: two tasks: a long chain a (prep -> fit -> eval) and a short one b, plus a's independent sweep
UPSTREAM = {"prep@a": set(), "fit@a": {"prep@a"}, "sweep@a": {"prep@a"}, "eval@a": {"fit@a"},
            "prep@b": set(), "eval@b": {"prep@b"}}
SECONDS = {"prep@a": 10, "fit@a": 50, "sweep@a": 30, "eval@a": 20, "prep@b": 5, "eval@b": 5}


def _simulate(upstream, seconds, lanes):
    """Run a StageQueue against a clock: ``[(start, end, stage)]``."""
    q = StageQueue(upstream, critical_path(upstream, seconds))
    clock, events, log, free = 0.0, [], [], lanes
    while True:
        while free and q.pending and q.ready():
            s = q.take()
            heapq.heappush(events, (clock + seconds[s], s))
            log.append([clock, None, s])
            free -= 1
        if not events:
            return log
        clock, s = heapq.heappop(events)
        next(e for e in log if e[2] == s)[1] = clock
        q.finish(s, True)
        free += 1


def test_critical_path_adds_the_longest_chain_that_waits_for_a_stage():
    cp = critical_path(UPSTREAM, SECONDS)
    assert cp["eval@a"] == 20 and cp["fit@a"] == 70 and cp["prep@a"] == 80 and cp["prep@b"] == 10


def test_no_stage_starts_before_its_upstream_ends_and_the_long_chain_goes_first():
    log = _simulate(UPSTREAM, SECONDS, lanes=2)
    ends = {s: e for _, e, s in log}
    for start, _, s in log:
        assert all(ends[u] <= start for u in UPSTREAM[s]), s
    assert log[0][2] == "prep@a"  # the head of the longest chain
    # a's sweep runs beside its own fit: 10 + 50 + 20 = 80, not a's 110 in a lane of its own
    assert max(ends.values()) == 80
    assert len(log) == len(UPSTREAM)


def test_after_a_failure_nothing_new_is_handed_out():
    q = StageQueue(UPSTREAM, critical_path(UPSTREAM, SECONDS))
    first, second = q.take(), q.take()
    assert {first, second} == {"prep@a", "prep@b"}
    q.finish("prep@a", False)
    q.finish("prep@b", True)
    assert q.take() is None and q.failed == {"prep@a"}


def test_a_stage_waiting_for_a_stage_that_never_runs_is_an_error():
    q = StageQueue({"x@a": {"y@a"}, "y@a": {"x@a"}}, {})
    with pytest.raises(RuntimeError, match="never run"):
        q.take()


def test_a_second_runner_is_refused_naming_the_first(tmp_path):
    """Two runners in one checkout walked the DAG side by side; the second must stop at once."""
    import pytest

    from nodeil.pipeline.lanes import run_lock

    lock = tmp_path / "logs" / ".lanes.lock"
    with run_lock(lock):
        with pytest.raises(SystemExit, match=rf"another run holds .*\(pid {os.getpid()}, started "):
            with run_lock(lock):
                pass
    with run_lock(lock):  # released on exit: the next run starts
        pass


_RUNNER = """
import sys, time
from nodeil.pipeline.lanes import start_child
child = start_child([sys.executable, "-c", "import time; time.sleep(120)"], None)
print(child.pid, flush=True)
time.sleep(120)
"""


def test_a_killed_runner_leaves_no_lane_process_behind():
    """SIGKILL of the runner (what a dying terminal or an OOM kill does) takes its lanes' processes
    with it: each lane's process gets SIGTERM from the kernel (PR_SET_PDEATHSIG)."""
    import signal
    import subprocess
    import sys
    import time

    runner = subprocess.Popen([sys.executable, "-c", _RUNNER], stdout=subprocess.PIPE, text=True)
    child = int(runner.stdout.readline())
    os.kill(runner.pid, signal.SIGKILL)
    runner.wait()
    for _ in range(100):
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        # a zombie (dead, not yet reaped by init) counts as gone
        if open(f"/proc/{child}/stat").read().split(")")[1].split()[0] == "Z":
            break
        time.sleep(0.1)
    else:
        raise AssertionError(f"lane process {child} outlived its killed runner")
