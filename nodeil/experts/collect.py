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
    """Run the expert once; return (expert success, its TCP-pose actions (T, 8): as sent for the
    feedback expert, hindsight-relabelled for the others)."""
    if source == "feedback":
        from nodeil.experts.feedback import run_feedback_episode

        ep = run_feedback_episode(task, env, seed, max_steps)
        return ep.success, ep.actions
    if source == "planner":
        ok = task.run_planner(env, seed)
    else:
        from nodeil.experts.rl import run_rl_episode

        ok = run_rl_episode(env, rl_model, seed, max_steps)
    return ok, np.stack(env.actions) if env.actions else np.zeros((0, 8))


def _raise_if_weak(task: Task, source: str, stats: dict, n_demos: int, min_success_rate: float) -> None:
    if stats["expert_success_rate"] < min_success_rate:
        raise ExpertTooWeakError(
            f"expert {source!r} on {task.name} succeeded in {stats['expert_successes']}/{stats['attempts']} episodes "
            f"({stats['expert_success_rate']:.0%}) < expert.min_success_rate={min_success_rate:.0%}; "
            f"train it longer (expert.rl.total_timesteps) or use another expert.source")
    if stats["kept"] < n_demos:
        raise ExpertTooWeakError(
            f"only {stats['kept']}/{n_demos} successful demos after {stats['attempts']} attempts (demos.max_attempts); "
            f"raise demos.max_attempts or lower demos.n_demos")


def _collect_feedback(task: Task, n_demos: int, max_attempts: int, max_episode_steps: int, seed_base: int,
                      min_success_rate: float, action_noise: float = 0.0) -> tuple[list[Episode], dict[str, float]]:
    """State-feedback expert episodes, recorded as they run (nothing to relabel or replay)."""
    from nodeil.experts.feedback import action_lead_mm, make_feedback_env, run_feedback_episode

    env = make_feedback_env(task, max_episode_steps + 1)
    kept: list[Episode] = []
    attempts = 0
    leads: list[np.ndarray] = []
    t0 = time.perf_counter()
    pbar = bar(total=n_demos, desc=f"demos {task.name} (feedback)")
    try:
        while len(kept) < n_demos and attempts < max_attempts:
            seed = seed_base + attempts
            attempts += 1
            ep = run_feedback_episode(task, env, seed, max_episode_steps, action_noise)
            if ep.success and len(ep.actions) >= 2:
                kept.append(ep)
                leads.append(action_lead_mm(task, ep.states, ep.actions))
                pbar.update(1)
            if attempts >= 20 and len(kept) / attempts < min_success_rate:
                break
    finally:
        pbar.close()
        env.close()
    lead = np.concatenate(leads) if leads else np.zeros(1)
    dt = time.perf_counter() - t0
    stats = {"attempts": attempts, "expert_successes": len(kept), "kept": len(kept),
             "expert_success_rate": len(kept) / max(attempts, 1), "kept_rate": len(kept) / max(attempts, 1),
             "seconds": dt, "demos_per_second": len(kept) / max(dt, 1e-9),
             # how far each command leads the TCP position it reaches one step later: small = u identifiable from x
             "action_lead_mm_mean": float(lead.mean()), "action_lead_mm_p95": float(np.percentile(lead, 95)),
             "action_lead_mm_max": float(lead.max())}
    _raise_if_weak(task, "feedback", stats, n_demos, min_success_rate)
    return kept, stats


def collect(task: Task, source: str, n_demos: int, max_attempts: int, max_episode_steps: int, seed_base: int,
            rl_model_path: Path | None = None, rl_control_mode: str = "pd_ee_delta_pose",
            min_success_rate: float = 0.0, action_noise: float = 0.0) -> tuple[list[Episode], dict[str, float]]:
    if source == "feedback":
        return _collect_feedback(task, n_demos, max_attempts, max_episode_steps, seed_base, min_success_rate,
                                 action_noise)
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
    _raise_if_weak(task, source, stats, n_demos, min_success_rate)
    return kept, stats
