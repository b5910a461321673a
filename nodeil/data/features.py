"""Standardisation and action/goal frames, per ensemble member (one member = one split x skill).

Raw quantities: x (D,) task state; u (8,) TCP-pose action (nodeil.tasks.base.ACTION_DIM);
g (G,) skill goal from ``task.goal``. Learned models only ever see standardised features:

* state features    (x - mean_x) / std_x
* action features   (u - mean_u) / std_u                       (what Dynamic-NODE consumes)
* control outputs   (u - off(x_0) - mean_d) / std_d            (what Control-NODE emits)
  with off(x_0) = the planning state's normalised TCP position in "relative" frame, 0 otherwise
* goal features     (g - [tcp(x_0), 0] - mean_g) / std_g        (relative) or (g - mean_g) / std_g
  with g - [tcp(x_0), 0] = Task.goal_in_frame (the frame BC, BCO and GAIL see the goal in, too)

Statistics come from the member's *train* demos only; the gripper flag psi is left unscaled. Std is
floored (STD_FLOOR) so that near-constant dimensions (e.g. a fixed hole height) do not amplify noise.

``EnsembleFeatures.from_demos`` fits every member's statistics from the demos; ``.member(e)`` is one
member's features, ``.to_stats()`` the statistics its buffers hold (what a Control-NODE checkpoint stores).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np
import torch

from nodeil.tasks.base import Task

if TYPE_CHECKING:
    from nodeil.data.demos import Demo

STD_FLOOR = 1e-2


def _stats(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return a.mean(0), np.maximum(a.std(0), STD_FLOOR)


def action_offset(task: Task, x: np.ndarray, relative: bool) -> np.ndarray:
    """off(x) (..., 8): the normalised TCP position of x in the position slots (relative frame)."""
    off = np.zeros((*x.shape[:-1], 8))
    if relative:
        off[..., :3] = task.normalize_pos(x[..., task.part_slice("tcp_pose")][..., :3])
    return off


@dataclass
class MemberStats:
    """Arrays of shape (D,), (8,), (8,), (G,) ... for one (split, skill) member."""

    mean_x: np.ndarray
    std_x: np.ndarray
    mean_u: np.ndarray
    std_u: np.ndarray
    mean_d: np.ndarray
    std_d: np.ndarray
    mean_g: np.ndarray
    std_g: np.ndarray

    @staticmethod
    def fit(task: Task, skill: int, states: np.ndarray, actions: np.ndarray, relative: bool,
            plan_offsets: np.ndarray | None = None) -> MemberStats:
        """states (n, D) at which actions (n, 8) were taken; plan_offsets (m, 8): the control
        targets u_{t+k} - off(x_t) over a planning horizon (defaults to k = 0 only). Without the
        horizon, the per-step displacement's tiny std would make a 10-step plan's targets huge."""
        g = task.goal(states, skill)
        mx, sx = _stats(states)
        mu, su = _stats(actions)
        md, sd = _stats(actions - action_offset(task, states, relative) if plan_offsets is None else plan_offsets)
        mg, sg = _stats(task.goal_in_frame(g, states, relative))
        # psi is already a +-1 flag and is constant within most skills: standardising it by a
        # floored std would turn a switch into a +-200 target; keep it as is
        mu[-1], su[-1], md[-1], sd[-1] = 0.0, 1.0, 0.0, 1.0
        return MemberStats(mx, sx, mu, su, md, sd, mg, sg)

    @staticmethod
    def from_demos(task: Task, demos: list[Demo], bounds, demo_ids: Sequence[int], skill: int, relative: bool,
                   horizon: int = 1) -> MemberStats:
        """The statistics of skill ``skill`` in demos ``demo_ids`` (one member's train demos); the control
        targets span a plan of ``horizon`` steps: u_{t+k} - off(x_t), k < horizon, clamped at the demo's end."""
        xs, us, ds = [], [], []
        for i in demo_ids:
            a, b = bounds[i][skill]
            d = demos[i]
            xs.append(d.states[a:b])
            us.append(d.actions[a:b])
            off, last = action_offset(task, d.states[a:b], relative), len(d.actions) - 1
            for k in range(horizon):  # plan targets u_{t+k} relative to the planning state x_t
                ds.append(d.actions[np.minimum(np.arange(a, b) + k, last)] - off)
        return MemberStats.fit(task, skill, np.concatenate(xs), np.concatenate(us), relative, np.concatenate(ds))

    def to_dict(self) -> dict[str, list[float]]:
        return {k: v.tolist() for k, v in self.__dict__.items()}

    @staticmethod
    def from_dict(d: dict) -> MemberStats:
        return MemberStats(**{k: np.asarray(v, dtype=np.float64) for k, v in d.items()})


class EnsembleFeatures(torch.nn.Module):
    """Torch-side feature maps for E members; every buffer is (E, 1, dim) to broadcast over batch.

    ``stats``: the statistics it was built from, as given (float64; a Dynamic-NODE checkpoint stores
    these); the buffers hold them rounded to float32 (``to_stats``).
    """

    ws_c: torch.Tensor
    ws_h: torch.Tensor
    mean_x: torch.Tensor
    std_x: torch.Tensor
    mean_u: torch.Tensor
    std_u: torch.Tensor
    mean_d: torch.Tensor
    std_d: torch.Tensor
    mean_g: torch.Tensor
    std_g: torch.Tensor

    def __init__(self, task: Task, stats: list[MemberStats], relative: bool):
        super().__init__()
        self.relative = relative
        self.task = task
        self.stats = list(stats)
        self.tcp = task.part_slice("tcp_pose")
        c = (task.workspace_high + task.workspace_low) / 2
        h = (task.workspace_high - task.workspace_low) / 2
        self.register_buffer("ws_c", torch.tensor(c, dtype=torch.float32))
        self.register_buffer("ws_h", torch.tensor(h, dtype=torch.float32))
        for name in stats[0].__dict__:
            arr = np.stack([getattr(s, name) for s in stats])[:, None, :]
            self.register_buffer(name, torch.tensor(arr, dtype=torch.float32))

    @classmethod
    def from_demos(cls, task: Task, demos: list[Demo], bounds, splits, members: Sequence[tuple[int, int]],
                   relative: bool, horizon: int = 1) -> EnsembleFeatures:
        """One member per (split, skill) in ``members``, its statistics from that split's train demos
        (``MemberStats.from_demos``); ``horizon``: the control targets' planning horizon (1 for dynamics)."""
        return cls(task, [MemberStats.from_demos(task, demos, bounds, splits[split]["train"], skill, relative, horizon)
                          for split, skill in members], relative)

    def member(self, e: int) -> EnsembleFeatures:
        """Member ``e``'s features alone (E = 1): the same buffers as row e of these."""
        return EnsembleFeatures(self.task, [self.stats[e]], self.relative)

    def to_stats(self) -> list[MemberStats]:
        """Per member, the statistics these buffers hold (float32 values in float64 arrays):
        ``EnsembleFeatures(task, f.to_stats(), relative)`` has f's buffers exactly."""
        names = [f.name for f in fields(MemberStats)]
        return [MemberStats(**{n: getattr(self, n)[e, 0].double().numpy() for n in names})
                for e in range(self.mean_x.shape[0])]

    def _bcast(self, buf: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        return buf.reshape(buf.shape[0], *([1] * (ref.dim() - 2)), buf.shape[-1])

    def state(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self._bcast(self.mean_x, x)) / self._bcast(self.std_x, x)

    def state_inv(self, xf: torch.Tensor) -> torch.Tensor:
        return xf * self._bcast(self.std_x, xf) + self._bcast(self.mean_x, xf)

    def _action_off(self, x0: torch.Tensor) -> torch.Tensor:
        off = torch.zeros(*x0.shape[:-1], 8, dtype=x0.dtype)
        if self.relative:
            off[..., :3] = (x0[..., self.tcp][..., :3] - self.ws_c) / self.ws_h
        return off

    def goal(self, g: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
        # the frame every policy's goal is declared in (Task.goal_in_frame: the baselines see the same g)
        g = self.task.goal_in_frame(g, x0, self.relative)
        return (g - self._bcast(self.mean_g, g)) / self._bcast(self.std_g, g)

    def action(self, u: torch.Tensor) -> torch.Tensor:
        return (u - self._bcast(self.mean_u, u)) / self._bcast(self.std_u, u)

    def control_to_action(self, cf: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
        """Control-NODE output features (E, B, N, 8) + planning state x0 (E, B, D) -> raw u (E, B, N, 8)."""
        off = self._action_off(x0).unsqueeze(2)
        return cf * self._bcast(self.std_d, cf) + self._bcast(self.mean_d, cf) + off

    def action_to_control(self, u: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
        off = self._action_off(x0).unsqueeze(2)
        return (u - off - self._bcast(self.mean_d, u)) / self._bcast(self.std_d, u)
