"""Rollout videos (MP4) of the MPC policy, rendered with SAPIEN's CPU renderer."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nodeil.evaluate.rollout import RolloutOptions, rollout
from nodeil.experts.recording import POLICY_CONTROL_MODE
from nodeil.io import atomic_path


def render_video_job(task_name: str, method: str, artifacts: dict[str, str], seeds: list[int], opts: RolloutOptions,
                     out_dir: str) -> list[str]:
    """``render_rollout_video`` as a JobPool job (names and strings in, paths as strings out), so
    the video renders on a worker beside the evaluation instead of after it on one core."""
    from nodeil.tasks import get_task

    paths = render_rollout_video(get_task(task_name), method, {k: Path(v) for k, v in artifacts.items()}, seeds, opts,
                                 Path(out_dir))
    return [str(p) for p in paths]


def render_rollout_video(task, method: str, artifacts: dict, seeds: list[int], opts: RolloutOptions,
                         out_dir: Path) -> list[Path]:
    import imageio.v2 as imageio

    from nodeil.methods import load_policy

    policy = load_policy(method, artifacts, task, 0)
    env = task.make_env(POLICY_CONTROL_MODE, opts.max_steps + 10, render=True)
    paths = []
    try:
        for seed in seeds:
            frames: list = []
            rec = rollout(task, env, policy, seed, opts, frames=frames)
            path = out_dir / f"rollout_split0_seed{seed}.mp4"
            with atomic_path(path) as tmp:
                imageio.mimwrite(tmp, [np.asarray(f, dtype=np.uint8) for f in frames], fps=20, format="FFMPEG")
            print(f"[video] seed {seed}: success={rec.success} -> {path}")
            paths.append(path)
    finally:
        env.close()
    return paths
