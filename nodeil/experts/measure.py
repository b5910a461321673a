"""The expert stage's logic: train the RL expert (if selected) and measure the expert's success."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from nodeil.config import Params
from nodeil.experts.collect import expert_episode
from nodeil.experts.recording import TcpRecorder
from nodeil.tasks.base import Task

#: expert-check episodes use seeds far away from the demo seeds
CHECK_SEED_BASE = 10_000_000


def prepare_expert(task: Task, p: Params, out: Path) -> tuple[dict, dict | None]:
    out.mkdir(parents=True, exist_ok=True)
    curve = None
    model = None
    t0 = time.perf_counter()
    if p.expert.source == "rl":
        from nodeil.experts.rl import load_rl_model, make_rl_env, train_rl

        curve = train_rl(task, p.expert.rl, p.base.seed, out / "rl_policy.pt")
        model = load_rl_model(out / "rl_policy.pt")
        env = TcpRecorder(make_rl_env(task, p.expert.rl.control_mode, p.expert.rl.max_episode_steps), task)
        max_steps = p.expert.rl.max_episode_steps
    elif p.expert.source == "feedback":
        from nodeil.experts.feedback import make_feedback_env

        env = make_feedback_env(task, p.demos.max_episode_steps + 1)
        max_steps = p.demos.max_episode_steps
    else:
        env = TcpRecorder(task.make_env(task.planner_control_mode, p.demos.max_episode_steps), task)
        max_steps = p.demos.max_episode_steps
    train_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    wins, steps = 0, 0
    for i in range(p.expert.check_episodes):
        try:
            ok, acts = expert_episode(task, p.expert.source, env, CHECK_SEED_BASE + i, model, max_steps)
        except Exception:  # noqa: BLE001  (a planner failure is a failed episode)
            ok, acts = False, np.zeros((0, 8))
        wins += int(ok)
        steps += len(acts)
    env.close()
    check_s = time.perf_counter() - t1
    summary = {"source": p.expert.source, "success_rate": wins / p.expert.check_episodes,
               "check_episodes": p.expert.check_episodes, "train_seconds": train_s,
               "steps_per_second": steps / max(check_s, 1e-9),
               "episodes_per_second": p.expert.check_episodes / max(check_s, 1e-9)}
    return summary, curve
