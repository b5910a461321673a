"""The policy wrapper the trace scripts share (scripts/trace_*.py): one row per env step, recorded before
the policy's command is applied, so a printed trace lines up with the rollout's steps."""

from collections.abc import Callable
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
