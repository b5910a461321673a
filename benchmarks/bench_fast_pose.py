"""Env steps per second with ManiSkill's pose arithmetic and with nodeil.envs.fast_pose, side by side.

    python benchmarks/bench_fast_pose.py [--tasks peg_insertion kits_assembling ...] [--episodes 3] [--repeats 2]

For each task, runs ``--episodes`` feedback-expert demo episodes (the demos stage's own episodes,
so nothing needs a prior ``dvc repro``) on fresh envs, alternately with ManiSkill's original
``Pose`` / quaternion code and with the numpy path, ``--repeats`` times each, in this one process.
Prints milliseconds per env step (the whole episode loop: controller, physics, task state and
metrics, the expert) of each and their ratio, and checks that both give the same states and actions
to the bit. Quote the ratio, not the milliseconds: these machines are shared.
"""

from __future__ import annotations

import argparse
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=["peg_insertion", "kits_assembling", "beaker_filling",
                                                    "excavating", "hanging"])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()

    import numpy as np
    import torch

    import nodeil.envs  # noqa: F401  (installs fast_pose)
    from nodeil.envs import fast_pose
    from nodeil.experts.feedback import make_feedback_env, run_feedback_episode
    from nodeil.registries import load_params
    from nodeil.tasks import get_task

    torch.set_num_threads(1)
    p = load_params()
    print(f"{'task':<16} {'maniskill ms/step':>18} {'fast_pose ms/step':>18} {'speed-up':>9}  identical")
    for name in args.tasks:
        task = get_task(name)
        tail = p.demos.tail_steps if task.has_release_skill else 0
        seeds = [p.base.seed * 1000 + 1000 + i for i in range(args.episodes)]
        per_step: dict[bool, list[float]] = {False: [], True: []}
        episodes: dict[bool, list] = {}
        for _ in range(args.repeats):
            for fast in (False, True):
                (fast_pose.install if fast else fast_pose.uninstall)()
                steps, seconds, eps = 0, 0.0, []
                for seed in seeds:
                    env = make_feedback_env(task, p.demos.max_episode_steps + tail + 1)
                    t0 = time.perf_counter()
                    ep = run_feedback_episode(task, env, seed, p.demos.max_episode_steps, p.demos.action_noise, tail)
                    seconds += time.perf_counter() - t0
                    env.close()
                    steps += len(ep.actions)
                    eps.append(ep)
                per_step[fast].append(1000 * seconds / max(steps, 1))
                episodes[fast] = eps
        fast_pose.install()
        same = all(np.array_equal(a.states, b.states) and np.array_equal(a.actions, b.actions)
                   for a, b in zip(episodes[False], episodes[True]))
        orig, ours = min(per_step[False]), min(per_step[True])  # the least-disturbed repeat of each
        print(f"{name:<16} {orig:>18.2f} {ours:>18.2f} {orig / ours:>8.2f}x  {same}", flush=True)


if __name__ == "__main__":
    main()
