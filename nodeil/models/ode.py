"""Ensemble time-dependent MLP vector fields and the ODE solve behind both NODEs.

Every model here is an *ensemble*: parameters carry a leading member axis E and inputs are
(E, batch, features). One ensemble holds the models of every (split, skill) pair, so the CPU
multiplies (E, batch, 640) blocks with one batched GEMM instead of E small ones.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torchdiffeq import odeint, odeint_adjoint

from nodeil.config import SolverConfig

ADAPTIVE = {"dopri5", "bosh3", "dopri8", "adaptive_heun"}


class _TapedLinear(torch.autograd.Function):
    """baddbmm whose weight gradient is accumulated in place on a tape (see WeightGradTape)."""

    @staticmethod
    def forward(ctx, x, weight, bias, tape):  # type: ignore[override]
        ctx.save_for_backward(x)
        ctx.tape = tape
        return torch.baddbmm(bias, x, weight)

    @staticmethod
    def backward(ctx, gy):  # type: ignore[override]
        (x,) = ctx.saved_tensors
        tape = ctx.tape
        if ctx.needs_input_grad[1]:
            if tape.grad is None:
                tape.grad = torch.bmm(x.transpose(1, 2), gy)
            else:  # accumulate in place: plain autograd writes each call's gradient, then adds it
                tape.grad.baddbmm_(x.transpose(1, 2), gy)
        gx = torch.bmm(gy, tape.weight_t) if ctx.needs_input_grad[0] else None
        gb = gy.sum(1, keepdim=True) if ctx.needs_input_grad[2] else None
        return gx, None, gb, None


class _Tape:
    def __init__(self, weight: torch.Tensor):
        self.weight_t = weight.detach().transpose(1, 2).contiguous()
        self.grad: torch.Tensor | None = None


class EnsembleLinear(nn.Module):
    """y = x @ W_e + b_e for each member e; x (E, B, in) -> (E, B, out)."""

    def __init__(self, members: int, d_in: int, d_out: int):
        super().__init__()
        bound = 1.0 / math.sqrt(d_in)
        self.weight = nn.Parameter(torch.empty(members, d_in, d_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(members, 1, d_out).uniform_(-bound, bound))
        self.tape: _Tape | None = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.tape is not None and torch.is_grad_enabled() and (x.requires_grad or self.weight.requires_grad):
            return _TapedLinear.apply(x, self.weight, self.bias, self.tape)
        return torch.baddbmm(self.bias, x, self.weight)


def member_state(model: nn.Module, idx: Sequence[int]) -> dict[str, torch.Tensor]:
    """``model``'s state dict with every EnsembleLinear weight and bias cut to the members ``idx`` (in that
    order, leading axis), every other entry as it is: the weights of a sub-ensemble built like ``model``."""
    ensemble = {f"{name}.{p}" if name else p for name, m in model.named_modules(remove_duplicate=False)
                if isinstance(m, EnsembleLinear) for p in ("weight", "bias")}
    return {k: v[list(idx)] if k in ensemble else v for k, v in model.state_dict().items()}


class WeightGradTape:
    """Cheaper backward passes for the EnsembleLinear layers of ODE vector fields.

    An ODE solve calls every layer once per function evaluation (32 times for rk4 over an 8-step
    rollout). For each call plain autograd (torch.profiler, batch 16, 320 wide) computes the
    input gradient against a *transposed view* of the weight (~1.5x slower than against a
    contiguous copy here), writes that call's weight gradient to a fresh tensor, and adds it to
    the running sum (an ``add_`` as costly as the GEMM itself). Inside this context each layer
    keeps one contiguous W^T for the whole pass and accumulates its weight gradient in place
    (``baddbmm_``); ``flush()`` moves the sums to ``.grad``. Frozen layers (e.g. the Dynamic-NODE
    a Control-NODE trains through) get the contiguous W^T too. Same gradients up to float
    summation order (tests/test_ode.py checks them against plain autograd).

    Usage: ``with WeightGradTape(model, frozen_model) as tape: loss.backward(); tape.flush()``.
    Leaving the block without ``flush()`` (an exception) leaves every ``.grad`` untouched. The
    weights must not change inside the block (the optimiser steps after it).
    """

    def __init__(self, *modules: nn.Module):
        # the adjoint's backward re-evaluates the field and asks autograd for parameter gradients
        # directly (torch.autograd.grad), which never sees the tape: those models keep plain autograd
        plain = [mod for mod in modules if getattr(getattr(mod, "solver", None), "adjoint", False)]
        self.layers = [m for mod in modules if mod not in plain for m in mod.modules() if isinstance(m, EnsembleLinear)]

    def __enter__(self) -> WeightGradTape:
        for layer in self.layers:
            layer.tape = _Tape(layer.weight)
        return self

    def flush(self) -> None:
        for layer in self.layers:
            tape = layer.tape
            if tape is None or tape.grad is None:
                continue
            layer.weight.grad = tape.grad if layer.weight.grad is None else layer.weight.grad + tape.grad
            tape.grad = None

    def __exit__(self, *exc) -> None:
        for layer in self.layers:
            layer.tape = None


class TimeMLP(nn.Module):
    """Time-dependent MLP f(z, c, t): ``layers`` hidden layers of ``hidden`` units.

    Activations follow Table I's "ReLU & Tanh": ReLU on the hidden layers, Tanh on the last one
    (keeps the vector field bounded, which keeps adaptive solvers from stalling).
    """

    def __init__(self, members: int, d_in: int, d_out: int, hidden: int, layers: int, smooth: bool = False):
        super().__init__()
        self.smooth = smooth  # smooth=True: Tanh everywhere (a C-infinity field, for numerical oracles)
        dims = [d_in + 1] + [hidden] * layers
        self.hidden = nn.ModuleList(EnsembleLinear(members, a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.out = EnsembleLinear(members, hidden, d_out)
        with torch.no_grad():  # start near a zero vector field: x_{t+1} ~ x_t, u_k ~ u_0
            self.out.weight.mul_(0.1)
            self.out.bias.zero_()

    def forward(self, t: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        tt = t.reshape(1, 1, 1).expand(h.shape[0], h.shape[1], 1).to(h.dtype)
        h = torch.cat([h, tt], dim=-1)
        for i, layer in enumerate(self.hidden):
            h = layer(h)
            h = torch.tanh(h) if self.smooth or i == len(self.hidden) - 1 else torch.relu(h)
        return self.out(h)


def solve(func: nn.Module, z0: torch.Tensor, times: torch.Tensor, cfg: SolverConfig) -> torch.Tensor:
    """Integrate dz/dt = func(t, z) from times[0]; returns z at every time, (len(times), *z0.shape)."""
    options: dict = {}
    kwargs: dict = {"method": cfg.method}
    if cfg.method in ADAPTIVE:
        kwargs.update(rtol=cfg.rtol, atol=cfg.atol)
        options["max_num_steps"] = cfg.max_num_steps
    else:
        options["step_size"] = float((times[1] - times[0]) / cfg.steps_per_interval) if len(times) > 1 else 1.0
    kwargs["options"] = options
    try:
        if cfg.adjoint:
            params = tuple(p for p in func.parameters() if p.requires_grad)
            return odeint_adjoint(func, z0, times, adjoint_params=params, adjoint_options=dict(options), **kwargs)
        return odeint(func, z0, times, **kwargs)
    except AssertionError as e:  # torchdiffeq signals an exhausted step budget with an assert
        if "max_num_steps" in str(e):
            raise FloatingPointError(
                f"ODE solve ({cfg.method}, rtol={cfg.rtol}, atol={cfg.atol}) exceeded its step budget "
                f"max_num_steps={cfg.max_num_steps}: the vector field is stiff or diverging"
            ) from e
        raise
