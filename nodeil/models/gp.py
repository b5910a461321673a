"""Gaussian-process dynamics model (GP-IL's replacement for Dynamic-NODE), as an ensemble.

One exact GP per member with D independent outputs: inputs are the standardised state
features x_t and action features u_t concatenated (D + U), output d is the standardised
one-step change (x_{t+1} - x_t - mean_dx) / std_dx of state feature d. Kernel: scaled ARD RBF,
a constant mean per output, Gaussian noise. The outputs share one member's kernel
hyperparameters (lengthscales, output scale, noise), so each member costs one n x n Cholesky,
not D of them. Why shared: with separate hyperparameters per output, the batch exact GP
(E x D = 15 x 28 GPs of 200 points on Peg Insertion) cost 5-10 s per marginal-likelihood
iteration here, in gpytorch and in plain torch alike (Cholesky-bound); shared, ~0.1-0.3 s.
The targets are standardised per output, which is what makes one output scale reasonable.

The fit and the prediction are plain torch (one batched Cholesky; no lazy tensors); gpytorch's
exact GP is the oracle in tests/test_gp_il.py: the same hyperparameters must give gpytorch's
marginal log likelihood and posterior mean. Posterior mean, precomputed into buffers:
    m(z*) = c + s exp(-|(z* - Z) / l|^2 / 2) @ alpha,    alpha = (K_ZZ + noise I)^{-1} (Y - c)
It is smooth in z*, so differentiable in the actions (finite-difference test).

Members with fewer transitions than the largest are padded with rows of noise PAD_NOISE: their
alpha is ~0 and their likelihood terms constant, so each member is fitted on its own data.

Shapes: E members, B batch, D state features, U action features, n training rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn.functional import softplus

#: floor of the per-output target std (standardised units): near-constant outputs (a resting
#: hole pose) must not turn numerical noise into a unit-variance target
DELTA_STD_FLOOR = 1e-3
#: fixed extra noise variance of padding rows
PAD_NOISE = 1e6


@dataclass(frozen=True)
class GPFitOptions:
    iterations: int = 60
    lr: float = 0.1
    noise_floor: float = 1e-4
    val_every: int = 10


class GPDynamics(nn.Module):
    """x_{t+1} = x_t + mean_dx + std_dx * GP-mean(x_t, u_t), per member; buffers only."""

    train_z: torch.Tensor  # (E, n, D + U) training inputs
    alpha: torch.Tensor  # (E, D, n)
    lengthscale: torch.Tensor  # (E, D + U)
    outputscale: torch.Tensor  # (E,)
    noise: torch.Tensor  # (E,) likelihood noise variance (kept for inspection)
    const: torch.Tensor  # (E, D) constant mean per output
    mean_dx: torch.Tensor  # (E, D)
    std_dx: torch.Tensor  # (E, D)

    def __init__(self, members: int, state_dim: int, action_dim: int, n_points: int):
        super().__init__()
        self.state_dim, self.action_dim = state_dim, action_dim
        E, D, n, In = members, state_dim, n_points, state_dim + action_dim
        dt = torch.float64  # alpha is large where the noise is small: float32 would cancel badly
        for name, shape in [("train_z", (E, n, In)), ("alpha", (E, D, n)), ("lengthscale", (E, In)),
                            ("outputscale", (E,)), ("noise", (E,)), ("const", (E, D)),
                            ("mean_dx", (E, D)), ("std_dx", (E, D))]:
            self.register_buffer(name, torch.zeros(shape, dtype=dt))

    def kernel(self, z: torch.Tensor) -> torch.Tensor:
        """z (E, B, D + U) -> k(z, Z) (E, B, n)."""
        return rbf(z.to(self.train_z.dtype), self.train_z, self.lengthscale, self.outputscale)

    def mean_delta(self, z: torch.Tensor) -> torch.Tensor:
        """z (E, B, D + U) -> standardised GP mean of the change (E, B, D)."""
        return self.const.unsqueeze(1) + self.kernel(z) @ self.alpha.transpose(1, 2)

    def step(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """x (E, B, D), u (E, B, U) standardised features -> x_next (E, B, D)."""
        dz = self.mean_delta(torch.cat([x, u], dim=-1))
        dx = self.mean_dx.unsqueeze(1) + self.std_dx.unsqueeze(1) * dz
        return x + dx.to(x.dtype)

    def rollout(self, x0: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """x0 (E, B, D), actions (E, B, H, U) -> states x_1..x_H (E, B, H, D)."""
        xs, x = [], x0
        for k in range(actions.shape[2]):
            x = self.step(x, actions[:, :, k])
            xs.append(x)
        return torch.stack(xs, dim=2)

    def select(self, idx: list[int]) -> GPDynamics:
        """A sub-ensemble holding only the members ``idx`` (in that order)."""
        sub = GPDynamics(len(idx), self.state_dim, self.action_dim, self.train_z.shape[1])
        sub.load_state_dict({k: v[idx] for k, v in self.state_dict().items()})
        return sub


def rbf(a: torch.Tensor, b: torch.Tensor, lengthscale: torch.Tensor, outputscale: torch.Tensor) -> torch.Tensor:
    """Scaled ARD RBF kernel: a (E, B, In), b (E, n, In), lengthscale (E, In), outputscale (E,) -> (E, B, n)."""
    a, b = a / lengthscale.unsqueeze(1), b / lengthscale.unsqueeze(1)
    # |a|^2 + |b|^2 - 2ab: one batched matmul instead of a (B, n, In) difference tensor
    d2 = (a.pow(2).sum(-1, keepdim=True) + b.pow(2).sum(-1).unsqueeze(-2) - 2 * a @ b.transpose(-1, -2)).clamp_min(0)
    return outputscale[:, None, None] * torch.exp(-0.5 * d2)


def _inv_softplus(v: float) -> float:
    return v + math.log(-math.expm1(-v))


class _Hyper(nn.Module):
    """Unconstrained hyperparameters; softplus keeps scales positive and the noise above its floor."""

    def __init__(self, E: int, D: int, In: int, noise_floor: float):
        super().__init__()
        dt = torch.float64
        # standardised inputs in In dims lie ~sqrt(2 In) apart: start the lengthscales at sqrt(In)
        self.raw_l = nn.Parameter(torch.full((E, In), _inv_softplus(math.sqrt(In)), dtype=dt))
        self.raw_s = nn.Parameter(torch.full((E,), _inv_softplus(1.0), dtype=dt))
        self.raw_n = nn.Parameter(torch.full((E,), _inv_softplus(0.1), dtype=dt))
        self.const = nn.Parameter(torch.zeros(E, D, dtype=dt))
        self.noise_floor = noise_floor

    def values(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return softplus(self.raw_l), softplus(self.raw_s), softplus(self.raw_n) + self.noise_floor


def _cholesky(h: _Hyper, z: torch.Tensor, pad: torch.Tensor) -> torch.Tensor:
    ls, s, noise = h.values()
    K = rbf(z, z, ls, s) + torch.diag_embed(noise.unsqueeze(-1) + pad)
    L, info = torch.linalg.cholesky_ex(K)
    if bool((info > 0).any()):
        raise FloatingPointError("GP kernel matrix is not positive definite; raise gp_il.noise_floor")
    return L


def neg_mll(h: _Hyper, z: torch.Tensor, y: torch.Tensor, pad: torch.Tensor, counts: torch.Tensor) -> torch.Tensor:
    """Exact negative marginal log likelihood per member (E,), divided by its real rows x outputs.

    z (E, n, In), y (E, D, n) with padding rows 0; pad (E, n) extra noise of padding rows.
    Padding rows add only a constant (0.5 log(PAD_NOISE) each), subtracted here, so the value
    equals the unpadded member's.
    """
    L = _cholesky(h, z, pad)
    r = (y - h.const.unsqueeze(-1)) * (pad == 0).unsqueeze(1)  # (E, D, n)
    a = torch.cholesky_solve(r.transpose(1, 2), L)  # (E, n, D)
    D = y.shape[1]
    quad = 0.5 * (r.transpose(1, 2) * a).sum((1, 2))
    logdet = D * torch.log(L.diagonal(dim1=-2, dim2=-1)).sum(-1)
    n_pad = (pad > 0).sum(-1)
    logdet = logdet - D * 0.5 * n_pad * math.log(PAD_NOISE)
    return (quad + logdet + 0.5 * D * counts * math.log(2 * math.pi)) / (counts * D)


def fit_gp_dynamics(x: torch.Tensor, u: torch.Tensor, x_next: torch.Tensor, opts: GPFitOptions, seed: int,
                    val: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
                    counts: torch.Tensor | None = None) -> tuple[GPDynamics, list[tuple[int, float, float]]]:
    """Fit the ensemble on x (E, n, D), u (E, n, U) -> x_next (E, n, D) (standardised features).

    counts (E,): member e's real rows are its first counts[e] (default: all n), the rest padding.
    Returns the model and a history of (iteration, -MLL per output point, held-out one-step MSE
    on ``val`` = (x, u, x_next) of shape (E, m, ...), NaN without it). Deterministic: Adam from
    a fixed initialisation on fixed data (no random draws; ``seed`` is kept for the interface).
    """
    del seed
    E, n, D = x.shape
    x, u, x_next = x.double(), u.double(), x_next.double()
    counts = torch.full((E,), n) if counts is None else counts.long()
    real = (torch.arange(n)[None, :] < counts[:, None]).double()  # (E, n)
    pad = (1 - real) * PAD_NOISE
    dx = x_next - x
    w = real.unsqueeze(-1) / real.sum(1)[:, None, None]
    mean_dx = (dx * w).sum(1)
    std_dx = ((dx - mean_dx.unsqueeze(1)).pow(2) * w).sum(1).sqrt().clamp_min(DELTA_STD_FLOOR)
    y = ((dx - mean_dx.unsqueeze(1)) / std_dx.unsqueeze(1) * real.unsqueeze(-1)).transpose(1, 2).contiguous()
    z = torch.cat([x, u], dim=-1)  # (E, n, In)
    h = _Hyper(E, D, z.shape[-1], opts.noise_floor)
    out = GPDynamics(E, D, u.shape[-1], n)
    with torch.no_grad():
        out.train_z.copy_(z)
        out.mean_dx.copy_(mean_dx)
        out.std_dx.copy_(std_dx)

    def refresh() -> None:
        with torch.no_grad():
            L = _cholesky(h, z, pad)
            r = (y - h.const.unsqueeze(-1)) * real.unsqueeze(1)
            out.alpha.copy_(torch.cholesky_solve(r.transpose(1, 2), L).transpose(1, 2))
            ls, s, noise = h.values()
            out.lengthscale.copy_(ls)
            out.outputscale.copy_(s)
            out.noise.copy_(noise)
            out.const.copy_(h.const)

    def val_mse() -> float:
        if val is None:
            return float("nan")
        vx, vu, vn = (t.double() for t in val)
        with torch.no_grad():
            return float((out.step(vx, vu) - vn).pow(2).mean())

    opt = torch.optim.Adam(h.parameters(), lr=opts.lr)
    hist: list[tuple[int, float, float]] = []
    for it in range(opts.iterations):
        opt.zero_grad(set_to_none=True)
        losses = neg_mll(h, z, y, pad, counts)
        loss = losses.sum()  # members are independent: each gets its own gradient
        if not torch.isfinite(loss):
            raise FloatingPointError(f"GP marginal likelihood is not finite at iteration {it}; "
                                     f"raise gp_il.noise_floor or lower gp_il.lr")
        loss.backward()
        opt.step()
        if (it + 1) % opts.val_every == 0 or it == opts.iterations - 1:
            refresh()
            hist.append((it + 1, float(losses.detach().mean()), val_mse()))
    if opts.iterations == 0:
        refresh()
    return out, hist
