"""The ladder's rungs against what they claim to change: the paper's goal g, the paper's solver,
the annealed action anchor, and the fit loop's per-iteration hook they rely on."""

import dataclasses

import numpy as np
import pytest
import torch
from synthetic_demos import random_walk_demos

from nodeil.config import OptimConfig
from nodeil.experiments.ladder import RUNGS, check_rungs, control_config, paper_skills
from nodeil.methods.node_il import (
    ControlConfig,
    DynamicsConfig,
    NodeILPolicy,
    action_weight_at,
    fit_control,
    fit_dynamics,
)
from nodeil.tasks import get_task, task_names
from nodeil.train.loop import fit


@pytest.mark.parametrize("name", task_names())
def test_the_paper_goal_is_the_named_parts_pose_and_leaves_the_task_alone(name):
    task = get_task(name)
    paper = task.with_goal("paper")
    x = np.random.default_rng(1).normal(size=(5, task.state_dim))
    for k, part in enumerate(task.paper_goal_parts):
        np.testing.assert_array_equal(paper.goal(x, k), x[:, task.part_slice(part)])
        assert paper.goal(x, k).shape[-1] == 7  # a pose: position + quaternion
    assert paper.goal_dim == 7
    assert task.with_goal("derived") is task
    # the registry's task keeps its own goal: the view is a copy
    assert get_task(name).goal.__func__ is type(task).goal
    with pytest.raises(ValueError, match="allowed: derived, paper"):
        task.with_goal("object")


def test_the_action_anchor_anneals_linearly_to_zero():
    cfg = ControlConfig(action_weight=1000.0, action_weight_schedule="linear", optim=OptimConfig(iterations=200))
    assert action_weight_at(cfg, 0) == 1000.0
    assert action_weight_at(cfg, 100) == 500.0
    assert action_weight_at(cfg, 200) == 0.0
    const = dataclasses.replace(cfg, action_weight_schedule="constant")
    assert {action_weight_at(const, it) for it in (0, 100, 200)} == {1000.0}


def test_on_iteration_sees_every_iteration_once_across_a_resume(tmp_path):
    model = torch.nn.Linear(1, 1)
    cfg = OptimConfig(iterations=6, val_every=1, batch_size=1)
    seen: list[int] = []

    def interrupt_at_4(it: int) -> None:
        if it == 4 and not seen.count(-1):
            seen.append(-1)
            raise KeyboardInterrupt
        seen.append(it)

    def loss(_gen):
        return model.weight.pow(2).sum().reshape(1)

    ckpt = tmp_path / "fit.ckpt"
    with pytest.raises(KeyboardInterrupt):
        fit("t", model, loss, lambda: loss(None), cfg, 0, ckpt, on_iteration=interrupt_at_4)
    assert ckpt.exists()  # checkpointed after iteration 3
    fit("t", model, loss, lambda: loss(None), cfg, 0, ckpt, on_iteration=interrupt_at_4)
    assert seen == [0, 1, 2, 3, -1, 4, 5]


def test_rung_configs_change_what_they_name_and_nothing_else():
    control = ControlConfig(action_weight=1000.0, action_weight_per_task={"hanging": 100.0})
    check_rungs(list(RUNGS))
    solver = control_config(control, "peg_insertion", RUNGS["solver_paper"]).solver
    assert (solver.method, solver.adjoint, solver.rtol, solver.atol) == ("dopri5", True, 1e-3, 1e-3)
    assert solver.steps_per_interval == control.solver.steps_per_interval and solver.dtype == control.solver.dtype
    assert RUNGS["solver_paper"].refits_dynamics and not RUNGS["goal_paper"].refits_dynamics
    # solver_dopri5: the paper's solver but for the gradient method, on both NODEs
    direct = control_config(control, "peg_insertion", RUNGS["solver_dopri5"]).solver
    assert dataclasses.replace(direct, adjoint=True) == solver and not direct.adjoint
    assert RUNGS["solver_dopri5"].dynamics == {"solver": {**RUNGS["solver_paper"].dynamics["solver"], "adjoint": False}}
    assert control_config(control, "hanging", RUNGS["goal_paper"]).goal == "paper"
    assert control_config(control, "hanging", RUNGS["goal_paper"]).action_weight == 100.0  # the task's own entry
    pure = control_config(control, "peg_insertion", RUNGS["paper_pure"])
    assert (pure.goal, pure.action_weight, pure.action_frame) == ("paper", 0.0, "absolute")
    for rung in RUNGS.values():  # every change is a field the config has
        unknown = set(rung.control) - {f.name for f in dataclasses.fields(ControlConfig)}
        unknown |= set(rung.dynamics) - {f.name for f in dataclasses.fields(DynamicsConfig)}
        assert not unknown, (rung.name, unknown)


def test_a_paper_goal_fit_plans_with_the_paper_goal_after_a_round_trip(tmp_path, peg):
    demos, bounds, splits = random_walk_demos(peg, 6, 12, (4, 6, 9))
    opt = OptimConfig(iterations=4, val_every=2, batch_size=4)
    dcfg = DynamicsConfig(hidden=16, augment_dim=2, rollout_horizon=3, optim=opt)
    fit_dynamics(peg, demos, bounds, splits, dcfg, True, 0, tmp_path / "d.pt")
    plans = {}
    for goal in ("derived", "paper"):
        ccfg = ControlConfig(hidden=16, augment_dim=2, horizon=3, optim=opt, goal=goal, action_weight=10.0,
                             action_weight_schedule="linear")
        fit_control(peg, demos, bounds, splits, ccfg, tmp_path / "d.pt", 0, tmp_path / f"c_{goal}.pt")
        policy = NodeILPolicy(peg, tmp_path / f"c_{goal}.pt", split=1)
        assert policy.task.goal_dim == (7 if goal == "paper" else peg.goal_dim)
        x = demos[0].states[0]
        np.testing.assert_array_equal(policy.task.goal(x, 2), peg.with_goal(goal).goal(x, 2))
        plans[goal] = policy.act(x, 2)
        assert np.isfinite(plans[goal]).all()
    assert not np.array_equal(plans["derived"], plans["paper"])


@pytest.mark.parametrize("name", task_names())
def test_paper_skills_merge_the_state_rule_skills_and_change_nothing_else(name):
    task = get_task(name)
    paper = paper_skills(task)
    if not task.entry_rules:  # Beaker Filling, Excavating, Hanging: the paper's distance rule is the task's own
        assert paper is task
        rung = RUNGS["segmentation_paper"].on(task)
        assert rung.skills == "task" and not rung.refits_control and not rung.refits_dynamics
        assert RUNGS["paper_pure"].on(task).skills == "task" and RUNGS["paper_pure"].on(task).refits_control
        return
    assert paper.skills == ("reach", "grasp", "reach_target")
    assert paper.entry_rules == {} and paper.exit_rules == {}
    assert get_task(name).skills == task.skills and len(task.skills) > 3  # the registry's task keeps its own
    x = np.random.default_rng(2).normal(size=(5, task.state_dim))
    for variant in ("derived", "paper"):  # the merged skill's goal is reach_target's, in both goal variants
        for k in range(3):
            np.testing.assert_array_equal(paper.with_goal(variant).goal(x, k), task.with_goal(variant).goal(x, k))
    assert paper.with_goal("paper").goal_dim == 7 and paper.policy_observation_dim([]) == (
        task.policy_observation_dim([]) - (len(task.skills) - 3))
    rung = RUNGS["segmentation_paper"].on(task)
    assert rung.skills == "paper" and rung.refits_control and rung.refits_dynamics
    assert rung.changes() == {"segmentation": "paper"}
    assert rung.task_view(task).skills == paper.skills


def test_a_merged_skill_fit_round_trips_with_the_paper_skills_only(tmp_path, peg):
    """Both NODEs fit on the paper's three skills; the policy loads for that task view (skill 2 plans) and
    not for the full task, whose insert skill has no model."""
    paper = paper_skills(peg)
    demos, bounds, splits = random_walk_demos(paper, 6, 12, (4, 6))
    opt = OptimConfig(iterations=2, val_every=2, batch_size=4)
    fit_dynamics(paper, demos, bounds, splits, DynamicsConfig(hidden=16, augment_dim=2, rollout_horizon=3,
                                                              optim=opt), True, 0, tmp_path / "d.pt")
    ccfg = ControlConfig(hidden=16, augment_dim=2, horizon=3, optim=opt, action_weight=10.0)
    fit_control(paper, demos, bounds, splits, ccfg, tmp_path / "d.pt", 0, tmp_path / "c.pt")
    policy = NodeILPolicy(paper, tmp_path / "c.pt", split=1)
    assert sorted(policy.index) == [0, 1, 2]
    assert np.isfinite(policy.act(demos[0].states[3], 2)).all()
    with pytest.raises(ValueError):
        NodeILPolicy(peg, tmp_path / "c.pt", split=1)  # (split, 3) is no member of the checkpoint
