"""Per-task simulator and expert throughput (run on demand, not in CI): python benchmarks/bench_tasks.py

For every registered task, in one process, one after another:
1. control steps/s in pd_ee_pose with the state vector read every step (holding the initial TCP
   pose: the cost of the physics and ManiSkill's Python, not of a policy);
2. the privileged expert over ``--seeds`` episode seeds through the demos stage's own recording
   path (expert in ``task.planner_control_mode``, relabelled, replayed in pd_ee_pose): expert
   success rate, replay-kept rate, demos per second (wall, and per CPU-second).

Seeds start at 20_000_000, far from the demo (1000 + ...) and expert-check (10_000_000) seeds.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nodeil.experts.collect import expert_episode  # noqa: E402
from nodeil.experts.recording import TcpRecorder, replay_tcp_actions  # noqa: E402
from nodeil.tasks import get_task, task_names  # noqa: E402
from nodeil.tasks.base import POLICY_CONTROL_MODE  # noqa: E402

SEED_BASE = 20_000_000


def sim_steps_per_second(task, steps: int) -> float:
    env = task.make_env(POLICY_CONTROL_MODE, steps + 10)
    try:
        env.reset(seed=0)
        u = task.tcp_action_from_state(task.state(env), 1.0 if task.segmentation_rule == "gripper" else -1.0)
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(task.env_action(env, u))
            task.state(env)
        return steps / (time.perf_counter() - t0)
    finally:
        env.close()


def expert_throughput(task, seeds: int, max_steps: int) -> dict[str, float]:
    rec = TcpRecorder(task.make_env(task.planner_control_mode, max_steps), task)
    replay = task.make_env(POLICY_CONTROL_MODE, max_steps)
    ok = kept = 0
    lengths = []
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        for i in range(seeds):
            seed = SEED_BASE + i
            try:
                success, actions = expert_episode(task, "planner", rec, seed, None, max_steps)
            except Exception as e:  # noqa: BLE001  (an unreachable pose is a failed episode, as in the demos stage)
                print(f"  seed {seed}: expert raised {type(e).__name__}: {e}")
                success, actions = False, np.zeros((0, 8))
            if not success or len(actions) < 2:
                continue
            ok += 1
            if replay_tcp_actions(task, replay, seed, actions).success:
                kept += 1
                lengths.append(len(actions))
    finally:
        rec.close()
        replay.close()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"expert_success": ok / seeds, "kept": kept / seeds, "demos_per_s": kept / wall,
            "demos_per_cpu_s": kept / cpu, "mean_steps": float(np.mean(lengths)) if lengths else 0.0}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--sim-steps", type=int, default=200)
    ap.add_argument("--tasks", nargs="*", default=None)
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    print("| task | sim steps/s (pd_ee_pose + state) | expert success | replay-kept | demos/s | demos/CPU-s "
          "| mean demo steps |")
    print("|---|---|---|---|---|---|---|")
    for name in args.tasks or task_names():
        task = get_task(name)
        sps = sim_steps_per_second(task, args.sim_steps)
        r = expert_throughput(task, args.seeds, 600)
        print(f"| {name} | {sps:.0f} | {r['expert_success']:.2f} | {r['kept']:.2f} | {r['demos_per_s']:.2f} | "
              f"{r['demos_per_cpu_s']:.2f} | {r['mean_steps']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
