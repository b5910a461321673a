"""The demos as ManiSkill trajectories, written by ManiSkill's own recorder, and its replay tool.

Our demo files (``nodeil.data.demos``) keep ManiSkill's layout but not its content: their
``actions`` are our 8-D TCP-pose targets (what the methods learn), not the env's 7-D pd_ee_pose
actions, and with ``demos.action_noise`` > 0 the executed targets differ from those labels (DART).
ManiSkill's ``replay_trajectory`` needs the executed env actions and, for exact replays, the env
states. So this module runs every demo's episode again, from its seed on a fresh env as the demos
stage did, inside ManiSkill's ``RecordEpisode`` wrapper, checks that the states are bit-for-bit
the demo's (a demo that does not reproduce is an error, never exported), and merges the episodes
into one ``trajectory.h5`` / ``trajectory.json`` with ManiSkill's ``merge_trajectories``. Each
episode group also keeps our 8-D labels as ``nodeil_tcp_pose_actions``.

``python -m nodeil.experiments.maniskill replay --task peg_insertion --count 3`` registers our envs and hands
the file to ``mani_skill.trajectory.replay_trajectory`` (any of its options after ``--``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np

#: where the export stage writes a task's trajectory file
TRAJECTORY = "trajectory.h5"
#: the extra per-episode dataset with our TCP-pose action labels
TCP_ACTIONS_KEY = "nodeil_tcp_pose_actions"


class ExportMismatchError(RuntimeError):
    pass


def _record_chunk(task_name: str, items: list[tuple[int, int, np.ndarray, np.ndarray]], out_dir: str,
                  max_episode_steps: int, action_noise: float, tail_steps: int) -> list[str]:
    """One job: re-run each ``(index, seed, states, actions)`` demo under ``RecordEpisode`` on a fresh
    env; returns the per-episode .h5 paths. Raises ExportMismatchError if a demo does not reproduce."""
    from mani_skill.utils.wrappers.record import RecordEpisode

    from nodeil.experts.feedback import make_feedback_env, run_feedback_episode
    from nodeil.tasks import get_task

    task = get_task(task_name)
    paths = []
    for index, seed, states, actions in items:
        name = f"demo_{index:05d}"
        env = RecordEpisode(make_feedback_env(task, max_episode_steps + tail_steps + 1), out_dir, trajectory_name=name,
                            save_video=False, save_on_reset=False, record_reward=False, record_env_state=True,
                            source_type="nodeil feedback expert",
                            source_desc=f"nodeil demos of {task_name}, re-run from their seeds by "
                                        "nodeil.experiments.maniskill")
        try:
            ep = run_feedback_episode(task, env, seed, max_episode_steps, action_noise, tail_steps)
            same = (ep.states.shape == states.shape and ep.actions.shape == actions.shape
                    and np.array_equal(ep.states.astype(np.float32), states)
                    and np.array_equal(ep.actions.astype(np.float32), actions))
            if not same:
                raise ExportMismatchError(
                    f"{task_name} demo traj_{index} (seed {seed}) did not reproduce from its seed on a fresh env "
                    f"({len(ep.actions)} steps against the demo's {len(actions)}); the demos were collected by "
                    "another code version or other demos.* params: rerun the demos stage "
                    f"(dvc repro demos@{task_name})")
            env.flush_trajectory()
        finally:
            env.close()
        paths.append(str(Path(out_dir) / f"{name}.h5"))
    return paths


@contextlib.contextmanager
def _h5_safe_folder(out_dir: Path) -> Iterator[Path]:
    """A scratch folder beside ``out_dir`` (removed afterwards) whose path holds no ".h5": ManiSkill's
    RecordEpisode and merge_trajectories name each .json sidecar by replacing ".h5" anywhere in the .h5
    file's path, so a temporary folder named ".maniskill.h5…tmp" (atomic_path's random part starting
    "h5", about one run in 1400) sent the sidecar to a folder that does not exist."""
    work = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-export-", suffix=".tmp", dir=out_dir.parent))
    try:
        if ".h5" in str(work):
            raise ValueError(f"{work}: its path holds '.h5', which ManiSkill's trajectory tools rewrite to '.json'; "
                             "put the output in a folder whose path has no '.h5'")
        yield work
    finally:
        shutil.rmtree(work, ignore_errors=True)


def export_demos(task, demo_dir: Path, out_dir: Path, max_episode_steps: int, action_noise: float, tail_steps: int,
                 workers: int = 1, chunk: int = 10, max_demos: int | None = None) -> dict[str, float]:
    """Write ``out_dir/trajectory.{h5,json}`` (atomically) from the (first ``max_demos``) demos in ``demo_dir``."""
    from mani_skill.trajectory.merge_trajectory import merge_trajectories

    from nodeil.data.demos import load_demos
    from nodeil.pipeline.io import atomic_path
    from nodeil.pipeline.pool import JobPool
    from nodeil.pipeline.progress import bar

    demos = load_demos(demo_dir, task)
    items = [(i, d.seed, d.states.astype(np.float32), d.actions.astype(np.float32))
             for i, d in enumerate(demos[:max_demos])]
    out_dir = Path(out_dir)
    with atomic_path(out_dir) as tmp, _h5_safe_folder(out_dir) as work:  # atomic_path makes the parent first
        parts = work / "episodes"
        parts.mkdir()
        pbar = bar(total=len(items), desc=f"maniskill {task.name}")
        paths: list[str] = []
        with JobPool(workers) as pool:
            jobs = [pool.submit(_record_chunk, task.name, items[k:k + chunk], str(parts), max_episode_steps,
                                action_noise, tail_steps) for k in range(0, len(items), chunk)]
            for job in jobs:  # in demo order, whatever order the workers finish in
                paths += job.result()
                pbar.update(len(paths) - pbar.n)
        pbar.close()
        with contextlib.redirect_stdout(io.StringIO()):
            merge_trajectories(str(work / TRAJECTORY), paths)
        tmp.mkdir()
        for name in (TRAJECTORY, Path(TRAJECTORY).with_suffix(".json").name):
            os.replace(work / name, tmp / name)
        with h5py.File(tmp / TRAJECTORY, "a") as f:
            for i, (_, _, _, actions) in enumerate(items):
                f[f"traj_{i}"].create_dataset(TCP_ACTIONS_KEY, data=actions)
    return {"exported": float(len(items)), "reproduced_bit_for_bit": 1.0}


REPLAY_LINE = re.compile(r"Replayed (\d+) episodes, (\d+)/(\d+)")


def replay(traj_path: Path, count: int | None = None, extra: list[str] | None = None) -> tuple[int, int]:
    """ManiSkill's replay tool on ``traj_path`` with our envs registered: ``(replayed, successful)``."""
    import mani_skill.envs  # noqa: F401  (ManiSkill's envs)
    from mani_skill.trajectory import replay_trajectory

    import nodeil.envs  # noqa: F401  (ours: the tool only knows registered env ids)

    argv = ["--traj-path", str(traj_path), *(["--count", str(count)] if count else []), *(extra or [])]
    out = io.StringIO()

    class _Tee(io.TextIOBase):  # show the tool's output and keep it for its result line
        def write(self, s):
            sys.__stdout__.write(s)
            return out.write(s)

    with contextlib.redirect_stdout(_Tee()):
        replay_trajectory.main(replay_trajectory.parse_args(argv))
    m = REPLAY_LINE.search(out.getvalue())
    if not m:
        raise RuntimeError(f"ManiSkill's replay tool printed no result line for {traj_path}")
    return int(m.group(1)), int(m.group(2))


def episode_count(traj_path: Path) -> int:
    """The episodes of a ManiSkill trajectory file, from its .json sidecar."""
    import json

    return len(json.loads(traj_path.with_suffix(".json").read_text())["episodes"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m nodeil.experiments.maniskill",
                                 description="Replay a task's exported demos with ManiSkill's replay tool.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    rp = sub.add_parser("replay", help="mani_skill.trajectory.replay_trajectory on artifacts/<task>/maniskill")
    rp.add_argument("--task", help="a task in base.tasks (reads artifacts/<task>/maniskill/trajectory.h5)")
    rp.add_argument("--traj-path", type=Path, help="or any trajectory .h5 file")
    rp.add_argument("--count", type=int, default=None, help="replay the first N episodes (default: all)")
    rp.add_argument("extra", nargs=argparse.REMAINDER, help="after --: options passed to ManiSkill's tool, "
                                                            "e.g. -- --use-env-states --save-video")
    args = ap.parse_args(argv)
    if (args.task is None) == (args.traj_path is None):
        ap.error("give exactly one of --task or --traj-path")
    if args.task is not None:
        from nodeil.tasks import task_names

        if args.task not in task_names():
            ap.error(f"--task {args.task!r} is not a task; choose one of {', '.join(task_names())}")
    path = args.traj_path or Path("artifacts") / args.task / "maniskill" / TRAJECTORY
    if not path.exists():
        ap.error(f"{path} does not exist: run the export stage first (dvc repro maniskill@{args.task or '<task>'})")
    if args.count is not None:  # ManiSkill's tool slices episodes[:count]: -2 would replay all but two
        held = episode_count(path)
        if not 1 <= args.count <= held:
            ap.error(f"--count {args.count}: {path} holds {held} episodes; allowed: 1 to {held}")
    extra = [a for a in args.extra if a != "--"]
    n, ok = replay(path, args.count, extra)
    return 0 if ok == n else 1


if __name__ == "__main__":
    sys.exit(main())
