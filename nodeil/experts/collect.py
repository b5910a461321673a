"""Collect demonstrations from an expert source ("planner" or "rl"), relabelled to TCP-pose actions.

Episode seeds are ``seed_base + attempt``; only episodes that succeed both under the expert and
when replayed in pd_ee_pose are kept (nodeil.experts.recording explains why).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from nodeil.experts.recording import TcpRecorder, replay_tcp_actions
from nodeil.pipeline.progress import bar
from nodeil.tasks.base import POLICY_CONTROL_MODE, Episode, Task


class ExpertTooWeakError(RuntimeError):
    pass


def expert_episode(task: Task, source: str, env, seed: int, rl_model=None,
                   max_steps: int = 600) -> tuple[bool, np.ndarray]:
    """Run the expert once; return (expert success, its TCP-pose actions (T, 8): as sent for the
    feedback expert, hindsight-relabelled for the others)."""
    if source == "feedback":
        from nodeil.experts.feedback import run_feedback_episode

        ep = run_feedback_episode(task, env, seed, max_steps)
        return ep.success, ep.actions
    if source == "planner":
        from nodeil.experts.planners import run_planner

        ok = run_planner(task, env, seed)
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


def feedback_episodes(task_name: str, seeds: list[int], max_episode_steps: int, action_noise: float,
                      tail_steps: int, rotation_noise: float = 0.0) -> list[Episode]:
    """One job: the feedback expert from each of ``seeds``, each on an env of its own.

    A fresh env per episode is what makes an episode depend on its seed alone: a reused env carries
    simulator state from one episode into the next (seed 1008 on a fresh env and after 8 episodes
    differ), so a per-worker env made the demos depend on which worker ran which chunk. Building an
    env costs about 0.2 s, against 0.3-1 s for the episode."""
    from nodeil.experts.feedback import make_feedback_env, run_feedback_episode
    from nodeil.tasks import get_task

    task = get_task(task_name)
    episodes = []
    for seed in seeds:
        env = make_feedback_env(task, max_episode_steps + tail_steps + 1)
        try:
            episodes.append(run_feedback_episode(task, env, seed, max_episode_steps, action_noise, tail_steps,
                                                 rotation_noise))
        finally:
            env.close()
    return episodes


def _collect_feedback(task: Task, n_demos: int, max_attempts: int, max_episode_steps: int, seed_base: int,
                      min_success_rate: float, action_noise: float = 0.0, tail_steps: int = 0, workers: int = 1,
                      chunk: int = 8, rotation_noise: float = 0.0) -> tuple[list[Episode], dict[str, float]]:
    """State-feedback expert episodes, recorded as they run (nothing to relabel or replay).

    Seeds run in chunks of ``chunk`` on ``workers`` processes, but their results are taken in seed
    order with the sequential rule (stop at n_demos successes, or when the success rate after 20
    attempts is below ``min_success_rate``); episodes run past the stopping point are discarded.
    Every episode runs on a fresh env, so the demos are identical whatever ``workers``, ``chunk``
    or the order in which the pool's workers pick the chunks up."""
    from nodeil.experts.feedback import action_lead_mm
    from nodeil.pipeline.pool import JobPool

    kept: list[Episode] = []
    attempts = 0
    leads: list[np.ndarray] = []
    t0 = time.perf_counter()
    pbar = bar(total=n_demos, desc=f"demos {task.name} (feedback)")
    next_seed, done = 0, False
    try:
        with JobPool(workers) as pool:
            while not done and next_seed < max_attempts:
                # one round: a chunk per worker, never past max_attempts
                jobs = []
                for _ in range(max(workers, 1)):
                    seeds = [seed_base + i for i in range(next_seed, min(next_seed + chunk, max_attempts))]
                    if seeds:
                        jobs.append(pool.submit(feedback_episodes, task.name, seeds, max_episode_steps,
                                                action_noise, tail_steps, rotation_noise))
                        next_seed += len(seeds)
                for job in jobs:
                    for ep in job.result():
                        if done:
                            break
                        attempts += 1
                        if ep.success and len(ep.actions) >= 2:
                            kept.append(ep)
                            leads.append(action_lead_mm(task, ep.states, ep.actions))
                            pbar.update(1)
                        if len(kept) >= n_demos or (attempts >= 20 and len(kept) / attempts < min_success_rate):
                            done = True
    finally:
        pbar.close()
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
            min_success_rate: float = 0.0, action_noise: float = 0.0, tail_steps: int = 0, workers: int = 1,
            rotation_noise: float = 0.0) -> tuple[list[Episode], dict[str, float]]:
    if source == "feedback":
        return _collect_feedback(task, n_demos, max_attempts, max_episode_steps, seed_base, min_success_rate,
                                 action_noise, tail_steps, workers, rotation_noise=rotation_noise)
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
