"""One fitting loop for every model: RMSProp/Adam, Table I's step schedule (or cosine), gradient
clipping, best-on-validation checkpoint, NaN/Inf guard, and resume with optimiser + RNG state."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from nodeil.config import OptimConfig
from nodeil.models.ode import WeightGradTape
from nodeil.pipeline.io import atomic_path, load_torch
from nodeil.pipeline.progress import bar as progress_bar


@dataclass
class History:
    iteration: list[int] = field(default_factory=list)
    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    lr: list[float] = field(default_factory=list)


#: (fit name, iteration, train loss, validation loss, lr) -> None, called at every validation point
#: of every fit while registered (nodeil.pipeline.tracking.start_run registers one, so a running stage's
#: curves can be watched in MLflow). A fit in a worker process has none: its process has no run.
FitObserver = Callable[[str, int, float, float, float], None]
_observers: list[FitObserver] = []


@contextmanager
def observing(fn: FitObserver) -> Iterator[None]:
    """Call ``fn`` at each validation point of every fit in this block."""
    _observers.append(fn)
    try:
        yield
    finally:
        _observers.remove(fn)


def notify(name: str, iteration: int, train_loss: float, val_loss: float, lr: float) -> None:
    """Report one validation point to the observers (the fit loop's, and loops of their own: GAIL's rounds)."""
    for fn in list(_observers):
        fn(name, iteration, train_loss, val_loss, lr)


def lr_at(cfg: OptimConfig, it: int) -> float:
    if cfg.lr_schedule == "step":
        return cfg.lr * cfg.lr_decay_factor ** (it // cfg.lr_decay_every)
    if cfg.lr_schedule == "cosine":
        return cfg.lr * 0.5 * (1 + math.cos(math.pi * it / cfg.iterations))
    return cfg.lr


def make_optimizer(params, cfg: OptimConfig) -> torch.optim.Optimizer:
    if cfg.optimizer == "rmsprop":
        return torch.optim.RMSprop(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    return torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)


def fit(name: str, model: torch.nn.Module, loss_fn: Callable[[torch.Generator], torch.Tensor],
        val_fn: Callable[[], torch.Tensor], cfg: OptimConfig, seed: int, ckpt: Path | None = None,
        fingerprint: str = "", frozen: tuple[torch.nn.Module, ...] = (),
        on_iteration: Callable[[int], None] | None = None) -> History:
    """Train ``model`` in place; on return it holds the best-validation weights.

    loss_fn(gen) -> per-member losses (E,) on a fresh batch drawn with ``gen``; their sum is
    minimised (members are independent, so each gets its own gradient). val_fn() -> (E,)
    validation losses; each member keeps its own best weights. ``frozen``: fixed models the loss
    backpropagates through (a Control-NODE's Dynamic-NODE), for WeightGradTape's cheaper backward.
    ``on_iteration(it)``: called before each iteration's loss, resumed runs included (a loss term's
    schedule: the control fit's annealed action anchor).
    """
    params = [p for p in model.parameters() if p.requires_grad]
    opt = make_optimizer(params, cfg)
    gen = torch.Generator().manual_seed(seed)
    hist = History()
    best_val: torch.Tensor | None = None
    best_state = copy.deepcopy(model.state_dict())
    start = 0
    if ckpt is not None and ckpt.exists():
        try:
            state = load_torch(ckpt)
        except Exception:  # a checkpoint from a killed run that is unreadable: start afresh
            state = None
        if state is not None and state.get("fingerprint") == fingerprint:
            model.load_state_dict(state["model"])
            opt.load_state_dict(state["opt"])
            gen.set_state(state["gen"])
            hist, best_val, best_state, start = (History(**state["hist"]), state["best_val"], state["best_state"],
                                                 state["it"])
            print(f"[{name}] resuming from iteration {start} ({ckpt})")

    def member_mask_update(val: torch.Tensor) -> None:
        nonlocal best_val, best_state
        improved = torch.ones_like(val, dtype=torch.bool) if best_val is None else val < best_val
        if improved.any():
            cur = model.state_dict()
            for k, v in cur.items():
                if v.dim() > 0 and v.shape[0] == val.shape[0] and k in best_state and not k.startswith("feat"):
                    sel = improved.reshape(-1, *([1] * (v.dim() - 1)))
                    best_state[k] = torch.where(sel, v, best_state[k]).clone()
            best_val = val.clone() if best_val is None else torch.where(improved, val, best_val)

    bar = progress_bar(range(start, cfg.iterations), desc=name, initial=start, total=cfg.iterations)
    for it in bar:
        lr = lr_at(cfg, it)
        for gp in opt.param_groups:
            gp["lr"] = lr
        if on_iteration is not None:
            on_iteration(it)
        with WeightGradTape(model, *frozen) as tape:
            losses = loss_fn(gen)
            loss = losses.sum()
            if not torch.isfinite(loss):
                raise FloatingPointError(f"[{name}] non-finite training loss {loss.item()} at iteration {it} "
                                         f"(per-member: {losses.tolist()}); nothing was written. Lower the "
                                         f"learning rate, enable grad_clip, or check the demos")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            tape.flush()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
        opt.step()
        last = it == cfg.iterations - 1
        if (it + 1) % cfg.val_every == 0 or last:
            with torch.no_grad():
                val = val_fn()
            if not torch.isfinite(val).all():
                raise FloatingPointError(f"[{name}] non-finite validation loss at iteration {it}: {val.tolist()}")
            member_mask_update(val)
            hist.iteration.append(it + 1)
            hist.train_loss.append(float(losses.detach().mean()))
            hist.val_loss.append(float(val.mean()))
            hist.lr.append(lr)
            bar.set_postfix(loss=f"{float(losses.detach().mean()):.4f}", val=f"{float(val.mean()):.4f}")
            notify(name, it + 1, hist.train_loss[-1], hist.val_loss[-1], lr)
            if ckpt is not None and not last:
                with atomic_path(ckpt) as tmp:
                    torch.save({"fingerprint": fingerprint, "model": model.state_dict(), "opt": opt.state_dict(),
                                "gen": gen.get_state(), "hist": asdict(hist), "best_val": best_val,
                                "best_state": best_state, "it": it + 1}, tmp)
    model.load_state_dict(best_state)
    if ckpt is not None and ckpt.exists():
        ckpt.unlink()
    return hist
