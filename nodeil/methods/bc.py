"""BC: supervised (state, goal) -> action regression on the demonstrations.

One MLP per split with the skill as a one-hot input (not one per (split, skill)): the grasp
skill is only a few steps per demo, too few to fit a network alone, while the reach and insert
skills share most of what a policy must know about the arm; the one-hot still lets it act
differently per skill. Inputs (``Task.policy_observation``): the state x with
``hidden_state_parts`` removed, the skill's goal g (its position slots relative to the current
TCP in the ``relative`` frame) and the skill one-hot. Why the goal: every method gets the same
inputs as NODE-IL's Control-NODE, (x, g); a BC denied g would measure the input feature, not the
method. Targets: u with its position slots taken relative to the current TCP (``relative``: the
same frame NODE-IL's Control-NODE uses) or absolute. Inputs and targets are standardised with
the split's train statistics; the gripper flag psi is regressed as +-1 unscaled.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from nodeil.config import OptimConfig, option
from nodeil.data.demos import Demo, gripper_switches
from nodeil.data.features import STD_FLOOR, action_offset
from nodeil.methods.base import Budget, FitResult, Method, method_dir
from nodeil.methods.regress import (
    CheckpointError,
    EnsembleRegressor,
    MemberData,
    fit_regressor,
    goal_entry,
    load_checkpoint,
    rebuild_regressor,
    recorded_goal,
    regressor_meta,
    save_checkpoint,
)
from nodeil.tasks.base import ACTION_DIM, Task
from nodeil.train.loop import History


@dataclass(frozen=True)
class BCConfig:
    hidden: int = option(256, "hidden width of the MLP (ManiSkill's BC baseline: 256)", lo=1)
    layers: int = option(3, "hidden layers (ManiSkill's BC baseline: 3)", lo=1)
    action_frame: Literal["relative", "absolute"] = option("relative", "relative: TCP position targets as offsets from "
                                                           "the current TCP (NODE-IL's frame); absolute: raw u")
    hidden_state_parts: list[str] = option([], "state parts the policy does not see (dropped from its input)")
    input_noise: float = option(0.0, "std of Gaussian noise on the standardised training inputs (targets unchanged); "
                                "0 = plain BC", lo=0)
    switch_oversample: int = option(1, "repeat each gripper-switch step this many times in the training set "
                                    "(1 = plain BC)", lo=1)
    optim: OptimConfig = field(default_factory=OptimConfig,
                               metadata={"help": "training (one MLP per split, all splits batched)"})


CHECKPOINT = "bc.pt"
GRIPPER = [ACTION_DIM - 1]


def step_skills(bounds: list[tuple[int, int]], n_steps: int) -> np.ndarray:
    """(T,) skill label of every action step of one demo, from its segment bounds."""
    labels = np.full(n_steps, -1)
    for k, (a, b) in enumerate(bounds):
        labels[a:b] = k
    if (labels < 0).any():
        raise ValueError(f"segment bounds {bounds} leave action steps {np.flatnonzero(labels < 0)[:5].tolist()} "
                         f"without a skill; rerun the segment stage")
    return labels


def policy_inputs(task: Task, x: np.ndarray, skills: np.ndarray, hidden_parts: list[str], relative: bool
                  ) -> np.ndarray:
    """x (n, D), skills (n,) -> (n, len(kept dims) + goal_dim + n_skills): ``Task.policy_observation``,
    the goal in the frame of the policy's action (``relative``)."""
    return task.policy_observation(x, skills, hidden_parts, relative)


def to_target(task: Task, x: np.ndarray, u: np.ndarray, relative: bool) -> np.ndarray:
    return u - action_offset(task, x, relative)


def from_target(task: Task, x: np.ndarray, y: np.ndarray, relative: bool) -> np.ndarray:
    return y + action_offset(task, x, relative)


def member_data(task: Task, demos: list[Demo], bounds, indices: list[int], hidden_parts: list[str], relative: bool,
                actions: list[np.ndarray] | None = None, switch_oversample: int = 1) -> MemberData:
    """BC samples of the demos ``indices``; ``actions`` replaces the demos' own (BCO's inferred labels).

    ``switch_oversample``: the steps whose gripper command differs from the previous step's are
    repeated this many times. Why: the reach skill's close command is one step in ~50, the
    regression blurs it into "open" and the policy never hands over to grasp (measured: predicted
    psi 0.5-0.7 at every demo's closing step, 0/60 episodes left the reach skill).
    """
    xs, ys = [], []
    for i in indices:
        d = demos[i]
        u = d.actions if actions is None else actions[i]
        x = d.states[:-1]
        inp = policy_inputs(task, x, step_skills(bounds[i], len(u)), hidden_parts, relative)
        tgt = to_target(task, x, u, relative)
        if switch_oversample > 1:
            switch = np.flatnonzero(gripper_switches(u))
            extra = np.repeat(switch, switch_oversample - 1)
            inp, tgt = np.concatenate([inp, inp[extra]]), np.concatenate([tgt, tgt[extra]])
        xs.append(inp)
        ys.append(tgt)
    return MemberData(np.concatenate(xs), np.concatenate(ys))


def fit_policy(task: Task, demos: list[Demo], bounds, splits, cfg: BCConfig, seed: int, name: str = "bc",
               actions: list[np.ndarray] | None = None) -> tuple[EnsembleRegressor, History]:
    """One member per split, trained on that split's train demos (validated on its val demos)."""
    hidden, rel = cfg.hidden_state_parts, cfg.action_frame == "relative"
    train = [member_data(task, demos, bounds, s["train"], hidden, rel, actions, cfg.switch_oversample) for s in splits]
    val = [member_data(task, demos, bounds, s["val"] or s["train"], hidden, rel, actions) for s in splits]
    return fit_regressor(name, train, val, cfg.hidden, cfg.layers, cfg.optim, seed, GRIPPER, cfg.input_noise)


def train_state_std(task: Task, demos: list[Demo], splits) -> list[list[float]]:
    """Per split, the (D,) std of the train demos' states: the unit of the noise ablation."""
    return [np.maximum(np.concatenate([demos[i].states[:-1] for i in s["train"]]).std(0), STD_FLOOR).tolist()
            for s in splits]


def policy_payload(task: Task, model: EnsembleRegressor, cfg: BCConfig, demos: list[Demo], splits
                   ) -> dict[str, Any]:
    return {"state_std": train_state_std(task, demos, splits), "state_dict": model.state_dict(),
            "model": regressor_meta(model, cfg.hidden, cfg.layers),
            "config": dataclasses.asdict(cfg), "task": task.name, "state_dim": task.state_dim,
            "n_skills": len(task.skills), "splits": [s["split"] for s in splits],
            "n_train": [len(s["train"]) for s in splits], **goal_entry(task)}


def fit_bc(task: Task, demos: list[Demo], bounds, splits, cfg: BCConfig, seed: int, out: Path
           ) -> tuple[History, dict[str, float]]:
    """Fit BC for every split; write ``out`` (bc.pt) atomically; return (history, metrics)."""
    t0 = time.perf_counter()
    model, hist = fit_policy(task, demos, bounds, splits, cfg, seed)
    metrics = {"train_seconds": time.perf_counter() - t0, "val_loss_best": float(min(hist.val_loss))}
    save_checkpoint(out, "bc_policy", policy_payload(task, model, cfg, demos, splits))
    return hist, metrics


class MLPPolicy:
    """The closed-loop policy of BC and BCO: u = MLP_split(x, g, skill), one step at a time."""

    def __init__(self, task: Task, path: Path, split: int, kind: str = "bc_policy"):
        ck = load_checkpoint(path, kind, task.name, task.state_dim)
        task = recorded_goal(task, ck)  # the goal it was fit on (inputs.goal)
        if split not in ck["splits"]:
            raise ValueError(f"{path} holds splits {ck['splits']}, not split {split}; rerun its stage with "
                             "base.n_splits")
        if ck["n_skills"] != len(task.skills):
            raise ValueError(f"{path} was trained for {ck['n_skills']} skills, task {task.name} has {len(task.skills)}")
        self.task, self.member = task, ck["splits"].index(split)
        cfg = ck["config"]
        self.hidden_parts = list(cfg["hidden_state_parts"])
        self.relative = cfg["action_frame"] == "relative"
        want = task.policy_observation_dim(self.hidden_parts)
        if ck["model"]["d_in"] != want:
            # a checkpoint from before the goal was an input (state + skill one-hot only) rebuilds
            # fine from its own shapes and would fail only at the first act(): refuse it here
            raise CheckpointError(f"checkpoint {path} takes {ck['model']['d_in']} inputs, but the policy observation "
                                  f"of task {task.name!r} (kept state dims + goal + skill one-hot) has {want}; "
                                  f"rerun the stage that wrote it")
        self.model = rebuild_regressor(ck["model"], ck["state_dict"], path)
        self._std = np.asarray(ck["state_std"][self.member], dtype=np.float64)

    @torch.no_grad()
    def act(self, x: np.ndarray, skill: int) -> np.ndarray:
        """x (D,) -> u (8,) raw TCP-pose action."""
        inp = policy_inputs(self.task, x[None], np.array([skill]), self.hidden_parts, self.relative)
        E = self.model.mean_in.shape[0]
        batch = torch.zeros(E, 1, inp.shape[1])
        batch[self.member, 0] = torch.tensor(inp[0], dtype=torch.float32)
        y = self.model.predict(batch)[self.member, 0].double().numpy()
        u = from_target(self.task, x[None], y[None], self.relative)[0]
        u[3:7] /= max(float(np.linalg.norm(u[3:7])), 1e-9)
        return u

    def plan(self, x: np.ndarray, skill: int) -> np.ndarray:
        return self.act(x, skill)[None]

    def state_std(self, skill: int) -> np.ndarray:
        """(D,) the split's train-state std (one for all skills: one network serves them all)."""
        return self._std.copy()


# ---- the registry record (nodeil.methods): artifacts are the directory artifacts/<task>/methods/bc/ ----
def _fit(task: Task, demos: list[Demo], bounds, splits, p: Any, seed: int, out: Path) -> FitResult:
    hist, metrics = fit_bc(task, demos, bounds, splits, p.bc, seed, out / CHECKPOINT)
    return FitResult({"bc": out}, metrics, hist)


def _load(artifacts: dict[str, Path], task: Task, split: int) -> MLPPolicy:
    return MLPPolicy(task, method_dir(artifacts, "bc") / CHECKPOINT, split)


METHOD = Method("bc", "BC", _fit, _load, config=BCConfig, column=10,
                budget=Budget(("optim.iterations",), "training iterations", "val_loss_best"))
