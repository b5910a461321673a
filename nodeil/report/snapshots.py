"""Figure 3: a rendered snapshot of each task's initial state and of a solved final state.

The demos stage renders its first kept demonstration (initial frame, and the frame after the
replayed expert actions, where the replay succeeded); the report stage tiles every task's pair.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nodeil.pipeline.io import atomic_path
from nodeil.tasks.base import POLICY_CONTROL_MODE


def _frame(env) -> np.ndarray:
    img = env.render()
    img = img.cpu().numpy() if hasattr(img, "cpu") else np.asarray(img)
    return np.asarray(img[0] if img.ndim == 4 else img, dtype=np.uint8)


def render_demo_snapshots(task, seed: int, actions: np.ndarray, initial_png: Path, final_png: Path) -> bool:
    """Replay ``actions`` from ``seed`` with rendering on; write the first and last frame as PNGs.

    Returns whether the rendered replay succeeded (it must: it is the same replay the demos stage
    kept, so a False means rendering changed the simulation and is reported as such)."""
    import imageio.v2 as imageio

    env = task.make_env(POLICY_CONTROL_MODE, len(actions) + 10, render=True)
    try:
        env.reset(seed=seed)
        first = _frame(env)
        for u in actions:
            env.step(task.env_action(env, u))
        last = _frame(env)
        success = bool(task.metrics(env)["success"])
    finally:
        env.close()
    for path, img in ((initial_png, first), (final_png, last)):
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            imageio.imwrite(tmp, img, format="png")
    return success


def fig3_grid(snapshots: dict[str, tuple[Path, Path]], labels: dict[str, str], path: Path) -> None:
    """Tile (initial, final) snapshot pairs: one column per task, rows initial / solved."""
    import imageio.v2 as imageio
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = [t for t, (a, b) in snapshots.items() if a.exists() and b.exists()]
    if not tasks:
        raise FileNotFoundError("no task snapshots found (metrics/<task>/snapshot_*.png): run the demos stage")
    fig, axes = plt.subplots(2, len(tasks), figsize=(3.2 * len(tasks), 5.6), squeeze=False)
    for j, t in enumerate(tasks):
        for i, (p, row) in enumerate(zip(snapshots[t], ("initial state", "solved (expert demo)"))):
            ax = axes[i, j]
            ax.imshow(imageio.imread(p))
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(labels.get(t, t))
            if j == 0:
                ax.set_ylabel(row)
    fig.suptitle("Figure 3 — initial and solved states")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
