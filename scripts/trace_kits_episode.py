"""Per-step trace of one Kits Assembling episode of a NODE-IL model: the skill, the gripper, and where
the piece is against its slot, to read how an episode fails (the sweep's dropped / stalled places).

    python scripts/trace_kits_episode.py [--rung RUNG] CHECKOUT CONTROL_PT SPLIT SEED [EVERY]

CHECKOUT is a checkout whose params.yaml and artifacts/kits_assembling/demos hold a Kits Assembling run
(e.g. the reproduction copy .reproduction/kits_assembling); its own code is used. CONTROL_PT is a NODE-IL
control_node.pt, e.g. CHECKOUT/artifacts/kits_assembling/sweep/node_il_n30/control_node.pt (NODE-IL fitted on 30
train demos) or .../node_il_wo_dynamics_n30/control_node.pt (the same without the Dynamic-NODE). Prints a
row every EVERY steps (default 5) and on every skill change: skill, gripper opening (mm), holding, the
commanded gripper, the piece's X-Y distance (mm), yaw error (deg) and height (mm) against the slot.
--rung RUNG: CONTROL_PT is a ladder rung's (CHECKOUT/artifacts/kits_assembling/ladder/RUNG/control_node.pt), rolled
out as the ladder stage does, on the rung's view of the task (segmentation_paper: place and release merged
into reach_target) with its evaluate.* changes.
"""

import sys
from pathlib import Path

rung_name = None
if sys.argv[1:2] == ["--rung"]:
    rung_name = sys.argv[2]
    del sys.argv[1:3]

root = Path(sys.argv[1]).resolve()
sys.path.insert(0, str(root))

from episode_trace import shown, trace_episode  # noqa: E402  (scripts/, beside this file)

from nodeil.tasks.kits_assembling import kits_geometry  # noqa: E402


def kits_row(task):
    """What a trace row holds at each step: skill, opening (mm), holding, gripper command, the piece's X-Y
    distance (mm), yaw error (deg) and height (mm) against the slot."""
    def row(x, skill, u):
        g = kits_geometry(task, x)
        return (skill, g["opening"] * 1000, task.holding(x), float(u[-1]), g["xy_err"] * 1000, g["yaw_err_deg"],
                g["height"] * 1000)
    return row


def main(control: Path, split: int, seed: int, every: int) -> None:
    task, rec, rows = trace_episode(root, "kits_assembling", control, split, seed, kits_row, rung_name)
    print(f"{rung_name or control.parent.name} split {split} seed {seed}: success {rec.success:.0f}, {rec.failure}, "
          f"{rec.length} steps")
    print("step skill | opening (mm) holding | gripper cmd | piece xy (mm) yaw (deg) height (mm)")
    for i, (k, opening, held, grip, xy, yaw, h) in shown(rows, every):
        print(f"{i:4d} {task.skills[k]:>12} | {opening:5.1f} {held!s:>5} | {grip:6.2f} | {xy:6.1f} {yaw:6.1f} {h:6.1f}")


if __name__ == "__main__":
    if len(sys.argv) not in (5, 6):
        raise SystemExit(__doc__.splitlines()[2].strip())
    main(Path(sys.argv[2]).resolve(), int(sys.argv[3]), int(sys.argv[4]),
         int(sys.argv[5]) if len(sys.argv) == 6 else 5)
