"""Demonstrations in ManiSkill's trajectory format: ``trajectory.h5`` + ``trajectory.json``.

h5: one group ``traj_{i}`` per episode with ``obs`` (T+1, state_dim: our task state vector x),
``actions`` (T, 8: TCP-pose actions, see nodeil.tasks.base.ACTION_DIM), ``env_states`` (T+1, S:
the simulator's flat state, for exact replays), ``success``/``terminated``/``truncated`` (T,).
json: ``env_info`` (env_id, env_kwargs incl. control_mode, max_episode_steps) and ``episodes``
(episode_id, episode_seed, reset_kwargs, elapsed_steps, info) as ManiSkill writes them, plus a
``nodeil`` block with the task name and the state/action layout, checked on load.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from nodeil.pipeline.io import atomic_path, read_json, write_json
from nodeil.tasks.base import ACTION_DIM, POLICY_CONTROL_MODE, Episode, Task

ACTION_LAYOUT = [["tcp_pos_normalised", 3], ["tcp_quat_wxyz", 4], ["gripper", 1]]


class DemoFileError(ValueError):
    pass


@dataclass
class Demo:
    seed: int
    states: np.ndarray  # (T + 1, D)
    actions: np.ndarray  # (T, 8)


def gripper_switches(actions: np.ndarray) -> np.ndarray:
    """(T,) bool: step t's gripper command has the other sign than step t-1's (never at t = 0).

    The one-step "open" / "close" events that regression averages away; BC and the Control-NODE
    windows oversample exactly these steps (``switch_oversample``)."""
    sign = np.sign(np.asarray(actions)[:, -1])
    return np.diff(sign, prepend=sign[:1]) != 0


def save_demos(out_dir: Path, task: Task, episodes: list[Episode], env_id: str, max_episode_steps: int,
               expert_source: str) -> None:
    """Write ``out_dir/trajectory.{h5,json}`` atomically (the whole directory is renamed in).

    The HDF5 file is built in memory and written with one Python write: HDF5's own writes on a full
    disk printed "Exception ignored" noise and then crashed the process (exit -11) with the temporary
    left behind; a Python write fails cleanly (nodeil.pipeline.io.DiskFullError) and atomic_path removes it."""
    buf = io.BytesIO()
    with atomic_path(out_dir) as tmp:
        tmp.mkdir()
        with h5py.File(buf, "w") as f:
            # the .h5's own record of what it holds, checked against the .json sidecar on load: a
            # swapped or stale file fails naming both instead of training on another task's demos
            f.attrs.update({"nodeil_task": task.name, "env_id": env_id, "n_episodes": len(episodes),
                            "state_layout": json.dumps(task.state_layout())})
            for i, ep in enumerate(episodes):
                g = f.create_group(f"traj_{i}")
                T = len(ep.actions)
                g.create_dataset("obs", data=ep.states.astype(np.float32))
                g.create_dataset("actions", data=ep.actions.astype(np.float32))
                if ep.env_states:
                    g.create_dataset("env_states",
                                     data=np.stack([np.asarray(s) for s in ep.env_states]).astype(np.float32))
                succ = np.zeros(T, dtype=bool)
                succ[-1] = ep.success
                g.create_dataset("success", data=succ)
                g.create_dataset("terminated", data=succ)
                g.create_dataset("truncated", data=np.zeros(T, dtype=bool))
        (tmp / "trajectory.h5").write_bytes(buf.getvalue())
        meta = {
            "env_info": {"env_id": env_id, "max_episode_steps": max_episode_steps,
                         "env_kwargs": {"obs_mode": "state_dict", "control_mode": POLICY_CONTROL_MODE,
                                        "sim_backend": "cpu", **task.env_kwargs()}},
            "episodes": [{"episode_id": i, "episode_seed": ep.seed, "reset_kwargs": {"seed": ep.seed},
                          "control_mode": POLICY_CONTROL_MODE, "elapsed_steps": len(ep.actions),
                          "info": {"success": ep.success, **ep.metrics}} for i, ep in enumerate(episodes)],
            "nodeil": {"task": task.name, "state_layout": task.state_layout(), "action_layout": ACTION_LAYOUT,
                       "expert_source": expert_source},
        }
        write_json(tmp / "trajectory.json", meta)


def _check_record(f: h5py.File, meta: dict, task: Task, h5_path: Path, json_path: Path) -> None:
    """The .h5's attributes and episode list against the .json sidecar's and the task's."""
    rerun = "the two files are not one recording; rerun the demos stage (dvc repro demos)"
    attrs = dict(f.attrs)
    if "nodeil_task" not in attrs:
        raise DemoFileError(f"{h5_path} carries no record of its task (written by another tool or an older nodeil); "
                            f"rerun the demos stage (dvc repro demos)")
    recorded = {"task": (attrs["nodeil_task"], task.name),
                "env_id": (attrs.get("env_id"), meta.get("env_info", {}).get("env_id")),
                "state layout": (attrs.get("state_layout"), json.dumps(task.state_layout()))}
    for what, (in_h5, expected) in recorded.items():
        if in_h5 != expected:
            raise DemoFileError(f"{h5_path} holds {what} {in_h5!r}, {json_path} / task {task.name!r} say {expected!r}: "
                                f"{rerun}")
    listed = {f"traj_{ep['episode_id']}" for ep in meta["episodes"]}
    stored = {k for k in f.keys() if k.startswith("traj_")}
    if stored != listed or attrs.get("n_episodes") != len(listed):
        raise DemoFileError(f"{h5_path} holds {len(stored)} episodes (record: {attrs.get('n_episodes')}), {json_path} "
                            f"lists {len(listed)}: {rerun}")


def load_demos(demo_dir: str | Path, task: Task) -> list[Demo]:
    """Load and validate demos; any problem raises DemoFileError naming the file and the fault."""
    demo_dir = Path(demo_dir)
    h5_path, json_path = demo_dir / "trajectory.h5", demo_dir / "trajectory.json"
    try:
        meta = read_json(json_path, "demo metadata")
    except (FileNotFoundError, ValueError) as e:
        raise DemoFileError(str(e)) from e
    info = meta.get("nodeil", {})
    if info.get("task") != task.name:
        raise DemoFileError(f"{json_path}: demos are for task {info.get('task')!r}, expected {task.name!r}")
    if info.get("state_layout") != task.state_layout():
        raise DemoFileError(f"{json_path}: state layout {info.get('state_layout')} does not match the task's "
                            f"{task.state_layout()}; re-collect the demos (dvc repro demos)")
    mode = meta.get("env_info", {}).get("env_kwargs", {}).get("control_mode")
    if mode != POLICY_CONTROL_MODE:
        raise DemoFileError(f"{json_path}: demos were recorded with control mode {mode!r}; NODE-IL needs "
                            f"{POLICY_CONTROL_MODE!r} TCP-pose actions (re-collect them with the demos stage)")
    if not h5_path.exists():
        raise DemoFileError(f"demo file {h5_path} is missing: run the demos stage (dvc repro)")
    demos = []
    try:
        with h5py.File(h5_path, "r") as f:
            _check_record(f, meta, task, h5_path, json_path)
            for ep in meta["episodes"]:
                key = f"traj_{ep['episode_id']}"
                if key not in f:
                    raise DemoFileError(f"{h5_path}: episode {key} listed in {json_path.name} is missing")
                obs, act = np.asarray(f[key]["obs"], np.float64), np.asarray(f[key]["actions"], np.float64)
                if obs.ndim != 2 or obs.shape[1] != task.state_dim or act.ndim != 2 or act.shape[1] != ACTION_DIM \
                        or len(obs) != len(act) + 1:
                    raise DemoFileError(f"{h5_path}:{key}: shapes obs {obs.shape} / actions {act.shape} do not match "
                                        f"state_dim={task.state_dim}, action_dim={ACTION_DIM}, T+1 states")
                if not (np.isfinite(obs).all() and np.isfinite(act).all()):
                    raise DemoFileError(f"{h5_path}:{key}: contains NaN/Inf")
                if len(act) != ep.get("elapsed_steps", len(act)):
                    raise DemoFileError(f"{h5_path}:{key} has {len(act)} steps, {json_path.name} records "
                                        f"{ep['elapsed_steps']}: the two files are not one recording; rerun the demos "
                                        "stage")
                demos.append(Demo(seed=int(ep["episode_seed"]), states=obs, actions=act))
    except OSError as e:  # h5py's error for truncated / corrupt files
        raise DemoFileError(f"demo file {h5_path} is unreadable (truncated or corrupt: {e}); "
                            f"delete it and rerun the demos stage") from e
    if not demos:
        raise DemoFileError(f"{h5_path}: holds no episodes")
    return demos
