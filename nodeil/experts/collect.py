"""Collect demonstrations from an expert source ("planner" or "rl"), relabelled to TCP-pose actions.

Episode seeds are ``seed_base + attempt``; only episodes that succeed both under the expert and
when replayed in pd_ee_pose are kept (nodeil.experts.recording explains why).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from nodeil.experts.recording import POLICY_CONTROL_MODE, Episode, TcpRecorder, replay_tcp_actions
from nodeil.progress import bar
from nodeil.tasks.base import Task


class ExpertTooWeakError(RuntimeError):
    pass


def expert_episode(task: Task, source: str, env, seed: int, rl_model=None, max_steps: int = 600) -> tuple[bool, np.ndarray]:
    """Run the expert once; return (expert success, hindsight TCP-pose actions (T, 8))."""
    if source == "planner":
        ok = task.run_planner(env, seed)
    else:
        from nodeil.experts.rl import run_rl_episode

        ok = run_rl_episode(env, rl_model, seed, max_steps)
    return ok, np.stack(env.actions) if env.actions else np.zeros((0, 8))


def collect(task: Task, source: str, n_demos: int, max_attempts: int, max_episode_steps: int, seed_base: int,
            rl_model_path: Path | None = None, rl_control_mode: str = "pd_ee_delta_pose",
            min_success_rate: float = 0.0) -> tuple[list[Episode], dict[str, float]]:
    rl_model = None
    if source == "planner":
        env = TcpRecorder(task.make_env(task.planner_control_mode, max_episode_steps), task)
    else:
        from nodeil.experts.rl import load_rl_model, make_rl_env

        env = TcpRecorder(make_rl_env(task, rl_control_mode, max_episode_steps), task)
        rl_model = load_rl_model(rl_model_path)
    replay_env = task.make_env(POLICY_CONTROL_MODE, max_episode_steps)
    kept: list[Episode] = []
    attempts = expert_ok = 0
    t0 = time.perf_counter()
    pbar = bar(total=n_demos, desc=f"demos {task.name} ({source})")
    while len(kept) < n_demos and attempts < max_attempts:
        seed = seed_base + attempts
        attempts += 1
        try:
            ok, actions = expert_episode(task, source, env, seed, rl_model, max_episode_steps)
        except Exception as e:  # the planner raises on unreachable poses: count it as a failed attempt
            print(f"[demos] seed {seed}: expert raised {type(e).__name__}: {e}")
            ok, actions = False, np.zeros((0, 8))
        if not ok or len(actions) < 2:
            continue
        expert_ok += 1
        ep = replay_tcp_actions(task, replay_env, seed, actions)
        if ep.success:
            kept.append(ep)
            pbar.update(1)
        # fail early rather than burn the whole attempt budget on a hopeless expert
        if attempts >= 20 and expert_ok / attempts < min_success_rate:
            break
    pbar.close()
    env.close()
    replay_env.close()
    stats = {"attempts": attempts, "expert_successes": expert_ok, "kept": len(kept),
             "expert_success_rate": expert_ok / max(attempts, 1), "kept_rate": len(kept) / max(attempts, 1),
             "seconds": time.perf_counter() - t0, "demos_per_second": len(kept) / max(time.perf_counter() - t0, 1e-9)}
    if stats["expert_success_rate"] < min_success_rate:
        raise ExpertTooWeakError(
            f"expert {source!r} on {task.name} succeeded in {expert_ok}/{attempts} episodes "
            f"({stats['expert_success_rate']:.0%}) < expert.min_success_rate={min_success_rate:.0%}; "
            f"train it longer (expert.rl.total_timesteps) or use expert.source=planner")
    if len(kept) < n_demos:
        raise ExpertTooWeakError(
            f"only {len(kept)}/{n_demos} successful demos after {attempts} attempts (demos.max_attempts); "
            f"raise demos.max_attempts or lower demos.n_demos")
    return kept, stats
