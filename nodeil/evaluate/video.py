"""Rollout videos (MP4), rendered with SAPIEN's CPU renderer: ``film_rollout`` films one episode
of a policy on a fresh render env; the evaluate stage's video (``render_video_job``) and the
videos stage (``nodeil.videos.film_job``) both go through it.

SAPIEN's CPU renderer takes about 0.1 s a frame at any resolution, far more than an env step, so
a long rollout is filmed every ``stride`` steps (``RenderEvery``), plus its last state.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from nodeil.evaluate.rollout import EpisodeRecord, RolloutOptions, rollout
from nodeil.io import atomic_path
from nodeil.tasks.base import POLICY_CONTROL_MODE

#: the placeholder frame RenderEvery returns on steps it does not film (dropped from the video)
_SKIPPED = np.zeros((0, 0, 3), np.uint8)
#: control steps per second of the envs (20 Hz): a video plays in real time at 20 / stride frames a second
CONTROL_HZ = 20.0


class RenderEvery(gym.Wrapper):
    """An env whose ``render()`` renders only every ``stride``-th call (the first included) and
    returns an empty placeholder otherwise; ``keep`` drops the placeholders from a frame list."""

    def __init__(self, env, stride: int):
        super().__init__(env)
        self.stride, self.calls = int(stride), 0

    def render(self):
        self.calls += 1
        if (self.calls - 1) % self.stride:
            return _SKIPPED
        return self.env.render()

    @staticmethod
    def keep(frames: list) -> list[np.ndarray]:
        return [np.asarray(f, np.uint8) for f in frames if np.asarray(f).size]


def film_rollout(task: Any, policy: Any, seed: int, opts: RolloutOptions, path: Path | Callable[[EpisodeRecord], Path],
                 stride: int = 1, last_state: bool = False) -> tuple[EpisodeRecord, list[np.ndarray], Path]:
    """Roll ``policy`` out from ``seed`` on a fresh render env, filmed every ``stride`` env steps
    (and its final state too with ``last_state``), and write the MP4 atomically, in real time, to
    ``path`` (or to ``path(record)``: a video named by how its episode ended). The episode's
    record, the frames ((H, W, 3) uint8) and the MP4's path back."""
    import imageio.v2 as imageio

    env = task.make_env(POLICY_CONTROL_MODE, opts.max_steps + 10, render=True)
    if stride > 1:
        env = RenderEvery(env, stride)
    try:
        frames: list = []
        rec = rollout(task, env, policy, seed, opts, frames=frames)
        if last_state:  # whatever the stride
            last: Any = env.unwrapped.render()
            frames.append(last.cpu().numpy() if hasattr(last, "cpu") else np.asarray(last))
    finally:
        env.close()
    frames = [f[0] if f.ndim == 4 else f for f in RenderEvery.keep(frames)]
    target = path(rec) if callable(path) else path
    with atomic_path(target) as tmp:
        imageio.mimwrite(tmp, frames, fps=max(1.0, CONTROL_HZ / stride), format="FFMPEG")
    return rec, frames, target


def render_video_job(task_name: str, method: str, artifacts: dict[str, str], seeds: list[int], opts: RolloutOptions,
                     out_dir: str) -> list[str]:
    """The evaluate stage's videos as a JobPool job (names and strings in, paths as strings out),
    so they render on a worker beside the evaluation instead of after it on one core: split 0's
    policy from each of ``seeds``, every step filmed."""
    from nodeil.methods import load_policy
    from nodeil.tasks import get_task

    task = get_task(task_name)
    policy = load_policy(method, {k: Path(v) for k, v in artifacts.items()}, task, 0)
    paths = []
    for seed in seeds:
        path = Path(out_dir) / f"rollout_split0_seed{seed}.mp4"
        rec, _, _ = film_rollout(task, policy, seed, opts, path)
        print(f"[video] seed {seed}: success={rec.success} -> {path}")
        paths.append(str(path))
    return paths
