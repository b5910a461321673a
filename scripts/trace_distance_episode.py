"""Per-step trace of one NODE-IL episode on a task whose skills hand over by distance (Beaker Filling,
Hanging): where the TCP and the policy's command are against the skill's goal, to read how an episode fails
(the sweep's timed_out_in_carry places).

    python scripts/trace_distance_episode.py TASK CHECKOUT CONTROL_PT SPLIT SEED [EVERY]

CHECKOUT is a checkout whose params.yaml and artifacts/TASK/demos hold a run of TASK (e.g. the reproduction copy
.reproduction/beaker_filling); its own code is used. CONTROL_PT is a NODE-IL control_node.pt, e.g.
CHECKOUT/artifacts/beaker_filling/sweep/node_il_n10/control_node.pt (NODE-IL fitted on 10 train demos) or
.../node_il_wo_dynamics_n10/control_wo_dynamics.pt (the same without the Dynamic-NODE). Prints a row every
EVERY steps (default 10) and on every skill change: skill, the TCP's distance to the skill's goal position (mm;
the tracker hands over under segment.distance_threshold), the commanded target's distance to it (mm), the
commanded step (mm), the TCP height (mm) and the task's progress (Beaker Filling: the fill fraction; Hanging:
released).
"""

import sys
from pathlib import Path

import numpy as np

task_name = sys.argv[1]
root = Path(sys.argv[2]).resolve()
sys.path.insert(0, str(root))

from episode_trace import shown, trace_episode  # noqa: E402  (scripts/, beside this file)

#: the state part that shows how far the task has got
PROGRESS = {"beaker_filling": "fill_fraction", "hanging": "released"}


def distance_row(task):
    """What a trace row holds at each step: skill, the TCP's and the command's distance (mm) to the skill's goal
    position, the commanded step (mm), the TCP height (mm), the task's progress."""
    def row(x, skill, u):
        tcp = x[task.part_slice("tcp_pose")][:3]
        goal = np.asarray(task.goal(x, skill))[:3]
        target = task.denormalize_pos(u[:3])
        return (skill, np.linalg.norm(tcp - goal) * 1000, np.linalg.norm(target - goal) * 1000,
                np.linalg.norm(target - tcp) * 1000, tcp[2] * 1000, float(x[task.part_slice(PROGRESS[task.name])][0]))
    return row


def main(control: Path, split: int, seed: int, every: int) -> None:
    if task_name not in PROGRESS:
        raise SystemExit(f"unknown task {task_name!r} for this trace; allowed: {', '.join(PROGRESS)}")
    task, rec, rows = trace_episode(root, task_name, control, split, seed, distance_row)
    print(f"{control.parent.name} split {split} seed {seed}: success {rec.success:.0f}, {rec.failure}, "
          f"{rec.length} steps")
    print(f"step skill | TCP to goal (mm) | command to goal (mm) | step (mm) | TCP z (mm) | {PROGRESS[task_name]}")
    for i, (k, d_tcp, d_cmd, step, z, progress) in shown(rows, every):
        print(f"{i:4d} {task.skills[k]:>7} | {d_tcp:7.1f} | {d_cmd:7.1f} | {step:5.1f} | {z:6.1f} | {progress:4.2f}")


if __name__ == "__main__":
    if len(sys.argv) not in (6, 7):
        raise SystemExit(__doc__.splitlines()[4].strip())
    main(Path(sys.argv[3]).resolve(), int(sys.argv[4]), int(sys.argv[5]),
         int(sys.argv[6]) if len(sys.argv) == 7 else 10)
