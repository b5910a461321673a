"""Per-step trace of one Peg Insertion episode of NODE-IL: where the peg's head is in the hole's
frame, its tilt, and what the policy commands against what the expert would command there.

    python scripts/trace_peg_insert.py CHECKOUT SPLIT SEED [EVERY]

CHECKOUT is a checkout whose artifacts/ and params.yaml hold a Peg Insertion run (this repository
after `dvc repro`, or a reproduction copy, e.g. .reproduction/peg_insertion); its own code is used.
Prints a row every EVERY steps (default 10) and the last steps: skill, head (x along the hole's
axis, y, z; mm), tilt (deg), the policy's TCP offset (mm) and the expert's (mm, world frame).
Written to read the stalled insert failures of the reproduction ladder (issue 29).
"""

import sys
from pathlib import Path

import numpy as np

root = Path(sys.argv[1]).resolve()
sys.path.insert(0, str(root))

from episode_trace import trace_episode  # noqa: E402  (scripts/, beside this file)

from nodeil.experts.peg_feedback import expert_action  # noqa: E402
from nodeil.tasks.peg_insertion import peg_geometry  # noqa: E402


def peg_row(task):
    """What a trace row holds at each step: skill, the peg head in the hole's frame (mm), its tilt (deg), the
    policy's TCP offset and the expert's (mm, world frame)."""
    def row(x, skill, u):
        g = peg_geometry(task, x)
        tilt = float(np.degrees(np.arccos(np.clip(np.asarray(g["axis_in_hole"])[0], -1.0, 1.0))))
        tcp = x[task.part_slice("tcp_pose")][:3]
        cmd = (task.denormalize_pos(u[:3]) - tcp) * 1000
        expert = (task.denormalize_pos(expert_action(task, x)[:3]) - tcp) * 1000
        return (skill, np.asarray(g["head_in_hole"]) * 1000, tilt, cmd, expert)
    return row


def main(split: int, seed: int, every: int) -> None:
    _, rec, rows = trace_episode(root, "peg_insertion", root / "artifacts/peg_insertion/control/control_node.pt",
                                 split, seed, peg_row)
    print(f"split {split} seed {seed}: success {rec.success:.0f}, {rec.failure}, {rec.length} steps")
    print("step skill | head x y z (mm) | tilt (deg) | policy dTCP (mm) | expert dTCP (mm)")
    for i, (k, h, tilt, cmd, expert) in enumerate(rows):
        if i % every == 0 or i >= len(rows) - 3:
            print(f"{i:4d} {k} | {h[0]:7.1f} {h[1]:6.1f} {h[2]:6.1f} | {tilt:4.1f} | "
                  f"{cmd[0]:6.1f} {cmd[1]:6.1f} {cmd[2]:6.1f} | {expert[0]:6.1f} {expert[1]:6.1f} {expert[2]:6.1f}")


if __name__ == "__main__":
    if len(sys.argv) not in (4, 5):
        raise SystemExit(__doc__.splitlines()[2].strip())
    main(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]) if len(sys.argv) == 5 else 10)
