"""Dynamic-NODE and Control-NODE (augmented Neural ODEs), as ensembles over (split, skill) members.

Shapes: E members, B windows per member, D = state features, U = action features, G = goal
features, A = augmentation. All inputs are already standardised (see nodeil.data.features).
``select(idx)`` / ``member(e)`` cut an ensemble down to some of its members (the MPC policy runs one
member at batch 1).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from nodeil.config import SolverConfig
from nodeil.models.ode import EnsembleLinear, TimeMLP, member_state, solve


class _DynamicsField(nn.Module):
    """d/dt [x, a, u] = [f_dyn(x, a, u, t), 0]: the action rides along in the state, constant.

    Why in the state rather than a closure: odeint_adjoint only returns gradients for the state
    and ``adjoint_params``, and Control-NODE training needs d loss / d u (torchdiffeq #128, #145).
    """

    def __init__(self, members: int, state_dim: int, action_dim: int, augment: int, hidden: int, layers: int):
        super().__init__()
        self.za = state_dim + augment
        self.mlp = TimeMLP(members, self.za + action_dim, self.za, hidden, layers)
        self.nfe = 0

    def forward(self, t: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        self.nfe += 1
        dz = self.mlp(t, z)
        return torch.cat([dz, torch.zeros_like(z[..., self.za:])], dim=-1)


class DynamicNODE(nn.Module):
    """x_{t+1} = ODESolve(f_dyn, [x_t, 0_A], u_t held constant, [0, 1])[:D]."""

    _t01: torch.Tensor

    def __init__(self, members: int, state_dim: int, action_dim: int, hidden: int = 320, layers: int = 3,
                 augment: int = 8, solver: SolverConfig | None = None):
        super().__init__()
        self.state_dim, self.action_dim, self.augment = state_dim, action_dim, augment
        self.hidden, self.layers = hidden, layers
        self.field = _DynamicsField(members, state_dim, action_dim, augment, hidden, layers)
        self.solver = solver or SolverConfig()
        self.register_buffer("_t01", torch.tensor([0.0, 1.0]))
        self.to(getattr(torch, self.solver.dtype))

    def select(self, idx: Sequence[int]) -> DynamicNODE:
        """The members ``idx`` (in that order) as an ensemble of their own, weights copied. It is built as
        any DynamicNODE is, so its initialisation draws from torch's global RNG before the copy."""
        sub = DynamicNODE(len(idx), self.state_dim, self.action_dim, self.hidden, self.layers, self.augment,
                          self.solver)
        sub.load_state_dict(member_state(self, idx))
        return sub.train(self.training)

    def member(self, e: int) -> DynamicNODE:
        """Member ``e`` alone (E = 1); see ``select``."""
        return self.select([e])

    def step(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """x (E, B, D), u (E, B, U) -> x_next (E, B, D), in x's dtype (the solve runs in the model's)."""
        aug = x.new_zeros(*x.shape[:-1], self.augment)
        z0 = torch.cat([x, aug, u], dim=-1).to(self._t01.dtype)
        z1 = solve(self.field, z0, self._t01, self.solver)[-1]
        return z1[..., : self.state_dim].to(x.dtype)

    def rollout(self, x0: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """x0 (E, B, D), actions (E, B, H, U) -> states x_1..x_H (E, B, H, D)."""
        xs, x = [], x0
        for k in range(actions.shape[2]):
            x = self.step(x, actions[:, :, k])
            xs.append(x)
        return torch.stack(xs, dim=2)


class _ControlField(nn.Module):
    def __init__(self, members: int, zdim: int, cond_dim: int, hidden: int, layers: int):
        super().__init__()
        self.mlp = TimeMLP(members, zdim + cond_dim, zdim, hidden, layers)
        self.cond: torch.Tensor | None = None
        self.nfe = 0

    def forward(self, t: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        self.nfe += 1
        assert self.cond is not None
        return self.mlp(t, torch.cat([z, self.cond], dim=-1))


class _CondField(nn.Module):
    """Adjoint-safe variant: the condition rides in the state with zero derivative."""

    def __init__(self, inner: _ControlField, zdim: int):
        super().__init__()
        self.inner, self.zdim = inner, zdim

    def forward(self, t: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        z, c = s[..., : self.zdim], s[..., self.zdim:]
        self.inner.cond = c
        return torch.cat([self.inner(t, z), torch.zeros_like(c)], dim=-1)


class ControlNODE(nn.Module):
    """(x_0, g) -> u_0..u_{N-1}: one ODE solve of an augmented state z over t = 0..N.

    z(0) = [x_0, g, 0_A] projected to (U + A) by a linear map; u_k is read from z(k + 1)[:U].
    Reading at t = k + 1 (not t = k) makes u_0 a nonlinear function of (x_0, g), not the
    linear initial projection.
    """

    def __init__(self, members: int, state_dim: int, goal_dim: int, action_dim: int, horizon: int,
                 hidden: int = 640, layers: int = 3, augment: int = 8, solver: SolverConfig | None = None):
        super().__init__()
        self.state_dim, self.goal_dim, self.action_dim, self.horizon = state_dim, goal_dim, action_dim, horizon
        self.hidden, self.layers, self.augment = hidden, layers, augment
        self.zdim = action_dim + augment
        cond = state_dim + goal_dim
        self.encode = EnsembleLinear(members, cond, self.zdim)
        self.field = _ControlField(members, self.zdim, cond, hidden, layers)
        self.cond_field = _CondField(self.field, self.zdim)
        self.solver = solver or SolverConfig()
        self.to(getattr(torch, self.solver.dtype))

    def select(self, idx: Sequence[int]) -> ControlNODE:
        """The members ``idx`` (in that order) as an ensemble of their own, weights copied. It is built as
        any ControlNODE is, so its initialisation draws from torch's global RNG before the copy."""
        sub = ControlNODE(len(idx), self.state_dim, self.goal_dim, self.action_dim, self.horizon, self.hidden,
                          self.layers, self.augment, self.solver)
        sub.load_state_dict(member_state(self, idx))
        return sub.train(self.training)

    def member(self, e: int) -> ControlNODE:
        """Member ``e`` alone (E = 1); see ``select``."""
        return self.select([e])

    def forward(self, x0: torch.Tensor, g: torch.Tensor, steps: int | None = None) -> torch.Tensor:
        """x0 (E, B, D), g (E, B, G) -> actions (E, B, steps, U); steps defaults to the horizon.

        steps=1 integrates only to the first action: what MPC applies.
        """
        n = self.horizon if steps is None else steps
        dtype = self.encode.weight.dtype
        c = torch.cat([x0, g], dim=-1).to(dtype)
        z0 = self.encode(c)
        times = torch.arange(n + 1, dtype=dtype, device=x0.device)
        if self.solver.adjoint:
            zs = solve(self.cond_field, torch.cat([z0, c], dim=-1), times, self.solver)[..., : self.zdim]
        else:
            self.field.cond = c
            zs = solve(self.field, z0, times, self.solver)
        return zs[1:, ..., : self.action_dim].permute(1, 2, 0, 3).to(x0.dtype)
