"""What the trace scripts share (scripts/trace_*.py): the policy wrapper that records one row per env step,
before the policy's command is applied, so a printed trace lines up with the rollout's steps, and the
rollout of one episode as the evaluate (or ladder) stage rolls it out."""

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any


class Traced:
    """``policy``, recording ``row(x, skill, u)`` at each step: the rollout asks for act, or for plan where
    evaluate.switch_signal plan_majority decides the reach skill (then plan[0] is what it applies)."""

    def __init__(self, policy: Any, row: Callable[[Any, int, Any], tuple]):
        self.policy, self.row, self.rows = policy, row, []

    def act(self, x, skill):
        u = self.policy.act(x, skill)
        self.rows.append(self.row(x, skill, u))
        return u

    def plan(self, x, skill, steps=None):
        plan = self.policy.plan(x, skill, steps)
        self.rows.append(self.row(x, skill, plan[0]))
        return plan

    def state_std(self, skill):
        return self.policy.state_std(skill)


def trace_episode(root: Path, task_name: str, control: Path, split: int, seed: int,
                  row: Callable[[Any], Callable[[Any, int, Any], tuple]], rung_name: str | None = None
                  ) -> tuple[Any, Any, list[tuple]]:
    """One NODE-IL episode of the Control-NODE file ``control`` (split ``split``, seed ``seed``) in the checkout
    ``root`` (its params.yaml and artifacts/<task>/demos; its own code, which the caller put on sys.path), traced
    with ``row(task)``: (the task's view it ran on, the episode record, the rows). ``rung_name``: the file is a
    ladder rung's, rolled out as the ladder stage does (the rung's view of the task, its evaluate.* changes).
    The episode runs on a fresh env, as the videos stage reruns one: the stage that recorded it ran it after its
    split's earlier episodes on one env, which carries simulator state over (Beaker Filling, split 2, seed 1012:
    states 1e-4 apart from the first step), so the recorded length can differ by a step or so."""
    import torch

    from nodeil.data.demos import load_demos
    from nodeil.evaluate.rollout import RolloutOptions, rollout
    from nodeil.experiments.ladder import RUNGS
    from nodeil.methods import load_policy
    from nodeil.registries import load_checked
    from nodeil.tasks import get_task

    torch.set_num_threads(1)  # as the evaluate stage's pool workers plan: the same floats, the same episode
    p = load_checked(str(root / "params.yaml"))
    task = get_task(task_name)
    opts = RolloutOptions.from_params(p, load_demos(root / f"artifacts/{task_name}/demos", task))
    if rung_name is not None:  # as nodeil.experiments.ladder.evaluate_rung_split rolls a rung out
        rung = RUNGS[rung_name].on(task)
        task, opts = rung.task_view(task), dataclasses.replace(opts, **rung.evaluate)
    policy = Traced(load_policy("node_il", {"control": control}, task, split), row(task))
    rec = rollout(task, task.make_env("pd_ee_pose", opts.max_steps + 10), policy, seed, opts)
    return task, rec, policy.rows


def shown(rows: list[tuple], every: int) -> list[tuple[int, tuple]]:
    """The rows a trace prints, with their step: every ``every``-th, the first of each skill (a row's first
    field is its skill) and the last three."""
    out, last = [], None
    for i, r in enumerate(rows):
        if i % every == 0 or r[0] != last or i >= len(rows) - 3:
            out.append((i, r))
        last = r[0]
    return out
