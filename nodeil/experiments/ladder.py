"""The departure ladder: which of the default profile's departures from the paper carry NODE-IL's success.

Each rung takes the default NODE-IL and sets one departure back to the paper's value (or, for
``paper_pure``, every departure a param controls at once), refits what the change touches (the
Control-NODE; the Dynamic-NODE too where it reads the changed key) and rolls the policy out on the
validate stage's initial states: each split's validation demos and the fresh validation seeds,
never a test seed. The default itself is the validate stage's own NODE-IL row, on the same seeds.

``without_dynamics`` is the Table V ablation on validation rollouts: the same Control-NODE trained
on the demonstrated action sequences, no Dynamic-NODE in its loss. ``action_weight_annealed`` is no
paper value but a probe of the same claim: the action anchor decays to 0 during training. Departures
that are code, not a param, are listed in ``NOT_A_PARAM`` with the reason no rung runs them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Rung:
    name: str
    #: what the rung changes, as the paper has it
    paper: str
    control: dict[str, Any] = field(default_factory=dict)
    evaluate: dict[str, Any] = field(default_factory=dict)
    #: changes to dynamics.* (the Dynamic-NODE is refit with them)
    dynamics: dict[str, Any] = field(default_factory=dict)
    #: the Control-NODE trained on the demonstrated actions, no Dynamic-NODE in its loss
    without_dynamics: bool = False

    @property
    def refits_dynamics(self) -> bool:
        """The Dynamic-NODE reads control.action_frame (its action features' frame): refit it with the
        frame, or with the rung's own dynamics.* changes."""
        return "action_frame" in self.control or bool(self.dynamics)

    @property
    def refits_control(self) -> bool:
        return bool(self.control) or self.without_dynamics


_PAPER_CONTROL: dict[str, Any] = {"action_weight": 0.0, "first_state_weight": 0.0, "gripper_weight": 0.0,
                                  "input_noise": 0.0, "hidden_state_parts": [], "switch_oversample": 1,
                                  "action_frame": "absolute", "goal": "paper"}
#: the paper's solver (Table I): dopri5, rtol = atol = 1e-3, gradients by the adjoint method
_PAPER_SOLVER: dict[str, Any] = {"method": "dopri5", "rtol": 1e-3, "atol": 1e-3, "adjoint": True}

RUNGS: dict[str, Rung] = {r.name: r for r in (
    Rung("without_dynamics", "NODE-IL w/o Dynamic-NODE (Table V): below NODE-IL", without_dynamics=True),
    Rung("action_weight_0", "no action term in the Control-NODE loss (states only)", {"action_weight": 0.0}),
    Rung("first_state_weight_0", "no extra weight on the first predicted state", {"first_state_weight": 0.0}),
    Rung("gripper_weight_0", "no gripper term in the loss (states only)", {"gripper_weight": 0.0}),
    Rung("input_noise_0", "clean planning states in training", {"input_noise": 0.0}),
    Rung("hidden_state_parts_none", "the policy sees the whole state (TCP velocity included)",
         {"hidden_state_parts": []}),
    Rung("switch_oversample_1", "every training window once (no repeat of the gripper-switch windows)",
         {"switch_oversample": 1}),
    Rung("action_frame_absolute", "absolute TCP targets and goal (Dynamic-NODE refit in that frame)",
         {"action_frame": "absolute"}),
    Rung("switch_signal_first_action", "reach hands over to grasp on u_0's gripper command",
         evaluate={"switch_signal": "first_action"}),
    Rung("goal_paper", "the skill goal g is the object's or target's pose (the hole, the slot, the beaker, the "
         "bed, the rod), not the TCP target the task derives from it", {"goal": "paper"}),
    Rung("solver_paper", "both NODEs solved with dopri5 + adjoint (Table I), not the default's midpoint",
         {"solver": _PAPER_SOLVER}, dynamics={"solver": _PAPER_SOLVER}),
    Rung("paper_pure", "every departure above at the paper's value at once, the solver excepted (solver_paper "
         "alone: 7-30x slower fits)", dict(_PAPER_CONTROL), {"switch_signal": "first_action"}),
    Rung("action_weight_annealed", "not a paper value, a probe of the Dynamic-NODE's role (issue 29): the "
         "action anchor decays linearly to 0 over training, so the final plans are shaped by the "
         "Dynamic-NODE's state loss alone", {"action_weight_schedule": "linear"}),
)}

#: departures of the default that no rung runs yet, and why
NOT_A_PARAM: dict[str, str] = {
    "extra state-rule skills": "Task.skills / entry_rules are code (Peg Insertion's insert, Kits Assembling's "
                               "place and release): the paper's gripper / distance segmentation alone needs a "
                               "segment param first",
}


def _replaced(cfg: Any, changes: dict[str, Any]) -> Any:
    """``cfg`` with ``changes``; a dict change of a nested config (the solver) replaces only its named fields."""
    nested = {k for k, v in changes.items() if isinstance(v, dict) and dataclasses.is_dataclass(getattr(cfg, k))}
    out = {k: dataclasses.replace(getattr(cfg, k), **v) if k in nested else v for k, v in changes.items()}
    return dataclasses.replace(cfg, **out)


def control_config(control: Any, task_name: str, rung: Rung) -> Any:
    """The default's Control-NODE config for ``task_name`` (its per-task entries folded in) with the
    rung's changes; the per-task tables are emptied so that fit_control's own for_task leaves them."""
    cfg = control.for_task(task_name)
    cfg = dataclasses.replace(cfg, action_weight_per_task={}, switch_oversample_per_task={}, iterations_per_task={})
    return _replaced(cfg, rung.control)


def dynamics_path(task_dir: Path) -> Path:
    """The default's Dynamic-NODE (the dynamics step's file), which a rung that refits no dynamics trains through."""
    from nodeil.methods.node_il import DYNAMICS_FILE

    return Path(task_dir) / "dynamics" / DYNAMICS_FILE


def fit_rung(task_name: str, demos: list, bounds: list, splits: list[dict], rung: Rung, control: Any, dynamics: Any,
             dynamics_path: str, seed: int, out: str) -> dict[str, str]:
    """One job: the rung's models on ``splits``; {"control": path} for nodeil.methods' node_il loader."""
    from nodeil.methods.node_il import fit_control, fit_dynamics
    from nodeil.tasks import get_task

    task = get_task(task_name)
    cfg = control_config(control, task_name, rung)
    out_dir = Path(out)
    dyn: Path | None = Path(dynamics_path)
    if rung.without_dynamics:
        dyn = None
    elif rung.refits_dynamics:
        dyn = out_dir / "dynamic_node.pt"
        fit_dynamics(task, demos, bounds, splits, _replaced(dynamics, rung.dynamics), cfg.action_frame == "relative",
                     seed, dyn)
    fit_control(task, demos, bounds, splits, cfg, dyn, seed, out_dir / "control_node.pt")
    return {"control": str(out_dir / "control_node.pt")}


def check_rungs(names: list[str]) -> None:
    """Raise ValueError naming an unknown rung and the allowed ones."""
    for i, n in enumerate(names):
        if n not in RUNGS:
            raise ValueError(f"ladder.rungs[{i}]: unknown rung {n!r}; allowed: {', '.join(RUNGS)}")
