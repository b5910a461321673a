"""Do two checkouts fit NODE-IL to the same bytes? ``python scripts/same_fit.py OLD_DIR NEW_DIR``

A refactor or a new option whose default must not change behaviour is checked here in seconds,
before the hours of a full ``dvc repro``: each checkout (its own nodeil/ first on sys.path, in its
own process) fits a Dynamic- and a Control-NODE with the default profile's loss terms on the same
synthetic demos (tests/synthetic_demos.py) for two tasks, and the metrics, the policy's first action
and every weight tensor are compared byte for byte. Exit 0 when all are identical, 1 otherwise.
"""

from __future__ import annotations

import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

TASKS = {"peg_insertion": (4, 6, 9), "hanging": (6,)}


def fit_here(out: Path) -> None:
    import torch
    from synthetic_demos import random_walk_demos

    from nodeil.config import OptimConfig
    from nodeil.methods.node_il import ControlConfig, DynamicsConfig, NodeILPolicy, fit_control, fit_dynamics
    from nodeil.tasks import get_task

    result = {}
    for name, cuts in TASKS.items():
        task = get_task(name)
        demos, bounds, splits = random_walk_demos(task, 6, 12, cuts)
        # NODE-IL's params dataclasses: from its module (older checkouts' node_il.py imports them from nodeil.config)
        opt = OptimConfig(iterations=8, val_every=4, batch_size=4, lr_schedule="cosine", grad_clip=1.0)
        dyn = DynamicsConfig(hidden=16, augment_dim=2, rollout_horizon=3, optim=opt)
        ctrl = ControlConfig(hidden=16, augment_dim=2, horizon=3, optim=opt, action_weight=1000.0, input_noise=0.3,
                             first_state_weight=100.0, gripper_weight=50.0, hidden_state_parts=["tcp_velocity"])
        d, c = out.parent / f"{name}_d.pt", out.parent / f"{name}_c.pt"
        _, dm = fit_dynamics(task, demos, bounds, splits, dyn, True, 0, d)
        _, cm = fit_control(task, demos, bounds, splits, ctrl, d, 0, c)
        act = NodeILPolicy(task, c, 1).act(demos[0].states[0], len(task.skills) - 1)
        for m in (dm, cm):
            m.pop("train_seconds")
        weights = {k: v.numpy().tobytes() for k, v in torch.load(c, weights_only=False)["state_dict"].items()}
        result[name] = {"dynamics metrics": dm, "control metrics": cm, "first action": act.tobytes(),
                        "control weights": weights}
    out.write_bytes(pickle.dumps(result))


def main(old: str, new: str) -> int:
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, root in enumerate((old, new)):
            out = Path(tmp) / str(i) / "fit.pkl"
            out.parent.mkdir()
            code = (f"import sys; sys.path[:0] = [{root!r}, {root + '/tests'!r}, {str(Path(__file__).parent)!r}]; "
                    f"import same_fit; same_fit.fit_here(__import__('pathlib').Path({str(out)!r}))")
            subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp, stderr=subprocess.DEVNULL)
            results.append(pickle.loads(out.read_bytes()))
    differ = [f"{t}: {k}" for t in TASKS for k in results[0][t] if results[0][t][k] != results[1][t][k]]
    for d in differ:
        print(f"differs: {d}")
    print(f"{old} vs {new}: " + ("identical (metrics, first action, every control weight) on " + ", ".join(TASKS)
                                 if not differ else f"{len(differ)} differences"))
    return 1 if differ else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__.splitlines()[0])
    raise SystemExit(main(sys.argv[1], sys.argv[2]))
