"""Training windows cut from skill segments, padded into one (E, n_max, ...) tensor per ensemble."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from nodeil.data.demos import Demo, gripper_switches


@dataclass
class Windows:
    """states (E, n_max, H+1, D), actions (E, n_max, H, U), mask (E, n_max, H), count (E,) real windows per member."""

    states: torch.Tensor
    actions: torch.Tensor
    mask: torch.Tensor
    count: torch.Tensor

    def sample(self, batch: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        E = self.states.shape[0]
        idx = (torch.rand(E, batch, generator=gen) * self.count[:, None]).long()
        take = lambda a: a[torch.arange(E)[:, None], idx]  # noqa: E731
        return take(self.states), take(self.actions), take(self.mask)

    def subset(self, max_per_member: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """A fixed evaluation batch: the first ``max_per_member`` windows of a seeded permutation."""
        n = int(min(max_per_member, int(self.count.min())))
        E = self.states.shape[0]
        idx = torch.stack([torch.randperm(int(c), generator=gen)[:n] for c in self.count])
        take = lambda a: a[torch.arange(E)[:, None], idx]  # noqa: E731
        return take(self.states), take(self.actions), take(self.mask)


def member_windows(demos: list[Demo], bounds: list[list[tuple[int, int]]], demo_ids: list[int], skill: int,
                   horizon: int, pad: str, switch_oversample: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Windows of ``horizon`` steps starting at every step of skill ``skill`` in the given demos.

    Windows run on past the skill's end into the demo's own future (the next skill's first
    steps): the reach policy must see the gripper close at the end of its horizon, or it never
    hands over to the grasp skill. Past the demo's end, pad="mask" masks steps out (dynamics:
    no fake transitions) and pad="hold" repeats the final state and action with mask 1
    (control: the plan should come to rest).

    ``switch_oversample``: a window whose first action's gripper command differs from the step
    before it (the demo's one-step "open" or "close" event) is repeated this many times in all, so
    that the command the MPC applies (u_0) is learnt at the state where the expert switched rather
    than averaged away by the many same-looking steps around it (1 = every window once).
    """
    xs, us, ms = [], [], []
    for i in demo_ids:
        d = demos[i]
        T = len(d.actions)
        start, end = bounds[i][skill]
        switch = gripper_switches(d.actions)
        for t in range(start, end):
            idx = np.arange(t, t + horizon + 1)
            valid = idx[1:] <= T
            reps = switch_oversample if switch[t] else 1
            xs += [d.states[np.minimum(idx, T)]] * reps
            us += [d.actions[np.minimum(idx[:-1], T - 1)]] * reps
            ms += [valid.astype(np.float32) if pad == "mask" else np.ones(horizon, np.float32)] * reps
    if not xs:
        raise ValueError(f"skill {skill}: no training windows (empty segments in demos {demo_ids})")
    return np.stack(xs), np.stack(us), np.stack(ms)


def stack_members(per_member: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> Windows:
    n_max = max(len(x) for x, _, _ in per_member)

    def pad(a: np.ndarray) -> np.ndarray:
        out = np.zeros((n_max, *a.shape[1:]), dtype=np.float32)
        out[: len(a)] = a
        return out

    return Windows(
        states=torch.tensor(np.stack([pad(x) for x, _, _ in per_member])),
        actions=torch.tensor(np.stack([pad(u) for _, u, _ in per_member])),
        mask=torch.tensor(np.stack([pad(m) for _, _, m in per_member])),
        count=torch.tensor([len(x) for x, _, _ in per_member]),
    )
