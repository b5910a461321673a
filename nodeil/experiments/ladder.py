"""The departure ladder: which of the default profile's departures from the paper carry NODE-IL's success.

Each rung takes the default NODE-IL and sets one departure back to the paper's value (or, for
``paper_pure``, every departure a param controls at once), refits what the change touches (the
Control-NODE; the Dynamic-NODE too where it reads the changed key) and rolls the policy out on the
validate stage's initial states: each split's validation demos and the fresh validation seeds,
never a test seed. The default itself is the validate stage's own NODE-IL row, on the same seeds.

``segmentation_paper`` is the one rung that is code, not a param: the task seen through
``paper_skills``, the paper's segmentation alone (Sec. IV-B: reach, grasp, reach for the target),
its state-rule skills (Peg Insertion's insert, Kits Assembling's place and release) merged into
reach_target. Both NODEs are refit on the demos segmented that way and rolled out with that task.
A task without state-rule skills is segmented as the paper does already: there the rung is the
default's own policy, rolled out again on the same seeds.

``without_dynamics`` is the Table V ablation on validation rollouts: the same Control-NODE trained
on the demonstrated action sequences, no Dynamic-NODE in its loss. ``action_weight_annealed`` is no
paper value but a probe of the same claim: the action anchor decays to 0 during training. Departures
that no rung runs are listed in ``NOT_A_PARAM`` with the reason.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from nodeil.tasks.base import Task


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
    #: "paper": the task's skills as the paper's segmentation alone gives them (``paper_skills``)
    skills: str = "task"

    @property
    def refits_dynamics(self) -> bool:
        """The Dynamic-NODE reads control.action_frame (its action features' frame): refit it with the
        frame, or with the rung's own dynamics.* changes, or on other skills (one model per skill)."""
        return "action_frame" in self.control or bool(self.dynamics) or self.skills == "paper"

    @property
    def refits_control(self) -> bool:
        return bool(self.control) or self.without_dynamics or self.skills == "paper"

    def task_view(self, task: Task) -> Task:
        """The task as the rung's fits and rollouts see it."""
        return paper_skills(task) if self.skills == "paper" else task

    def on(self, task: Task) -> Rung:
        """The rung as it applies to ``task``: the paper's skills dropped where they are the task's own
        (no state-rule skills), so that nothing is refit for a change that changes nothing."""
        if self.skills == "paper" and paper_skills(task) is task:
            return dataclasses.replace(self, skills="task")
        return self

    def changes(self) -> dict[str, Any]:
        """What the rung sets, by params key (``segmentation``: the ``skills`` field, code, not a param)."""
        return {**{f"control.{k}": v for k, v in self.control.items()},
                **{f"evaluate.{k}": v for k, v in self.evaluate.items()},
                **{f"dynamics.{k}": v for k, v in self.dynamics.items()},
                **({"dynamics": "none"} if self.without_dynamics else {}),
                **({"segmentation": "paper"} if self.skills == "paper" else {})}


_PAPER_CONTROL: dict[str, Any] = {"action_weight": 0.0, "first_state_weight": 0.0, "gripper_weight": 0.0,
                                  "input_noise": 0.0, "hidden_state_parts": [], "switch_oversample": 1,
                                  "action_frame": "absolute", "goal": "paper"}
#: the paper's solver (Table I): dopri5, rtol = atol = 1e-3, gradients by the adjoint method
_PAPER_SOLVER: dict[str, Any] = {"method": "dopri5", "rtol": 1e-3, "atol": 1e-3, "adjoint": True}
#: the paper's solver with its gradients by direct backprop through the solver's steps: the adjoint's gradients
#: equal these within 0.2 % (benchmarks/bench_node.py), at 1/14 of its cost (benchmarks/bench_solver_rung.py)
_PAPER_SOLVER_DIRECT: dict[str, Any] = {**_PAPER_SOLVER, "adjoint": False}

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
    Rung("solver_dopri5", "both NODEs solved with the paper's dopri5 (rtol = atol = 1e-3), in training and at test "
         "time, its gradients by direct backprop instead of the adjoint (the same gradients within 0.2 %, 1/14 of "
         "the adjoint's cost): the solver's effect on success where solver_paper is too slow to run",
         {"solver": _PAPER_SOLVER_DIRECT}, dynamics={"solver": _PAPER_SOLVER_DIRECT}),
    Rung("segmentation_paper", "the paper's segmentation alone (Sec. IV-B: reach, grasp, reach for the target; "
         "the gripper / distance rules): the state-rule skills merged into reach_target", skills="paper"),
    Rung("paper_pure", "every departure above at the paper's value at once, the solver excepted (solver_paper "
         "alone: 7-30x slower fits)", dict(_PAPER_CONTROL), {"switch_signal": "first_action"}, skills="paper"),
    Rung("action_weight_annealed", "not a paper value, a probe of the Dynamic-NODE's role (issue 29): the "
         "action anchor decays linearly to 0 over training, so the final plans are shaped by the "
         "Dynamic-NODE's state loss alone", {"action_weight_schedule": "linear"}),
)}

#: departures of the default that no rung runs yet, and why
NOT_A_PARAM: dict[str, str] = {}

#: the skills the paper's gripper rule gives a grasping task (Sec. IV-B: "(1) reaching, (2) grasping, and (3)
#: reaching for the target")
PAPER_GRIPPER_SKILLS = 3


def paper_skills(task: Task) -> Task:
    """``task`` segmented by the paper's rule alone: for a grasping task with skills that a state rule enters
    after reach_target (``Task.entry_rules``), a copy whose skills end at reach_target, without entry and exit
    rules, so that segmentation and the online tracker merge those skills into it; any other task itself.

    The merged skill keeps reach_target's goal: every task with state-rule skills gives them reach_target's
    goal already (the TCP target at the hole or the slot; the paper's goal: the hole's or slot's pose), which
    is checked on a random state, so that the merge changes the skills and nothing else."""
    import copy

    import numpy as np

    if not task.entry_rules:
        return task
    if task.segmentation_rule != "gripper" or set(task.entry_rules) != set(task.skills[PAPER_GRIPPER_SKILLS:]):
        raise ValueError(f"task {task.name!r}: paper_skills merges the state-rule skills after reach_target "
                         f"(skills {task.skills}, entry rules {sorted(task.entry_rules)}); this task's do not fit")
    x = np.random.default_rng(0).normal(size=(4, task.state_dim))
    last = PAPER_GRIPPER_SKILLS - 1
    for variant in ("derived", "paper"):
        view = task.with_goal(variant)
        for k in range(PAPER_GRIPPER_SKILLS, len(task.skills)):
            if not np.allclose(view.goal(x, k), view.goal(x, last)):
                raise ValueError(f"task {task.name!r}: skill {task.skills[k]}'s {variant} goal is not "
                                 f"{task.skills[last]}'s; merging them would change the goal too")
    merged = copy.copy(task)
    merged.skills = task.skills[:PAPER_GRIPPER_SKILLS]
    merged.paper_goal_parts = task.paper_goal_parts[:PAPER_GRIPPER_SKILLS]
    merged.entry_rules, merged.exit_rules = {}, {}
    return merged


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


def rung_bounds(task: Task, demos: list, segment: Any) -> list:
    """Every demo's skill bounds under ``task``'s rules (the segment stage's call, for a rung's task view)."""
    from nodeil.data.segment import segment_demo

    return [segment_demo(task, d.states, d.actions, segment.gripper_settle_tol, segment.distance_threshold,
                         segment.min_segment_steps) for d in demos]


def fit_rung(task_name: str, demos: list, bounds: list, splits: list[dict], rung: Rung, control: Any, dynamics: Any,
             dynamics_path: str, seed: int, out: str, segment: Any = None) -> dict[str, str]:
    """One job: the rung's models on ``splits``; {"control": path} for nodeil.methods' node_il loader.
    ``segment`` (the segment section) resegments the demos for a rung with the paper's skills."""
    from nodeil.methods.node_il import fit_control, fit_dynamics
    from nodeil.tasks import get_task

    task = rung.task_view(get_task(task_name))
    if rung.skills == "paper":
        if segment is None:
            raise ValueError(f"rung {rung.name}: resegmenting the demos needs the segment section")
        bounds = rung_bounds(task, demos, segment)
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


def evaluate_rung_split(task_name: str, rung_name: str, method: str, artifacts: dict[str, str], split: int,
                        seeds: list[int], opts: Any, noise_seed: int) -> list[dict]:
    """One job: the rung's policy for ``split`` rolled out on ``seeds`` with the rung's task view
    (nodeil.evaluate.run.evaluate_one_split's steps, noise-free, the task as the rung sees it)."""
    from nodeil.evaluate.rollout import evaluate_policy
    from nodeil.methods import load_policy
    from nodeil.tasks import get_task

    task = get_task(task_name)
    task = RUNGS[rung_name].on(task).task_view(task)
    policy = load_policy(method, {k: Path(v) for k, v in artifacts.items()}, task, split)
    recs = evaluate_policy(task, policy, seeds, opts, 0.0, noise_seed, desc=f"{rung_name} split{split}")
    return [r.to_dict() for r in recs]


def check_rungs(names: list[str]) -> None:
    """Raise ValueError naming an unknown rung and the allowed ones."""
    for i, n in enumerate(names):
        if n not in RUNGS:
            raise ValueError(f"ladder.rungs[{i}]: unknown rung {n!r}; allowed: {', '.join(RUNGS)}")
