"""What every stage script shares: argument parsing, params loading, determinism, paths."""

from __future__ import annotations

import argparse
import os
import random
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nodeil.config import Params, ParamsError, flatten, params_hash, to_dict


@dataclass
class StageContext:
    name: str
    task_name: str
    params: Params
    flat: dict
    hash: str
    t0: float

    def art(self, stage: str) -> Path:
        return self.task_artifacts / stage

    @property
    def task_artifacts(self) -> Path:
        """artifacts/<task>/: what ``nodeil.methods.artifact_map`` finds the trained methods under."""
        return Path("artifacts") / self.task_name

    def metrics_path(self, stage: str) -> Path:
        return Path("metrics") / self.task_name / f"{stage}.json"

    def done(self, wrote: list[str | Path]) -> None:
        """Move the timings out of the metrics files the stage wrote (nodeil.pipeline.timings: tracked files
        hold results only, timings/ the wall times), record the stage's wall time there, and print
        one line saying what it wrote."""
        from nodeil.pipeline.timings import separate

        seconds = time.time() - self.t0
        mp = self.metrics_path(self.name)
        separate([*map(Path, wrote), mp], stage_file=mp, wall_seconds=seconds)
        print(f"[{self.name}:{self.task_name}] wrote {', '.join(map(str, wrote))} in {seconds:.1f}s")


DVC_YAML = Path(__file__).resolve().parents[2] / "dvc.yaml"


def declared_params(stage: str, dvc_yaml: Path | None = None, item: dict[str, str] | None = None) -> list[str]:
    """The params keys (sections or dotted keys) that dvc.yaml declares for ``stage``.

    One list, read from the file DVC reads, so the MLflow ``params_hash`` tag describes exactly
    what DVC tracks (the stages used to keep their own copy, and two of them disagreed). A matrix
    stage's keys may name its item (``${item.method}``): ``item`` fills them in ({"method": "bc"}).
    """
    import yaml

    path = dvc_yaml or (Path("dvc.yaml") if Path("dvc.yaml").exists() else DVC_YAML)
    stages = yaml.safe_load(path.read_text())["stages"]
    if stage not in stages:
        raise KeyError(f"{path} has no stage {stage!r}; stages: {', '.join(stages)}")
    body = stages[stage].get("do", stages[stage])
    keys = [k if isinstance(k, str) else next(iter(k)) for k in body.get("params", [])]
    for name, value in (item or {}).items():
        keys = [k.replace(f"${{item.{name}}}", value) for k in keys]
    unresolved = [k for k in keys if "${" in k]
    if unresolved:
        raise KeyError(f"{path}: stage {stage!r} declares {unresolved[0]!r}; pass its item ({{name: value}})")
    return keys


def select_params(p: Params, keys: list[str]) -> dict[str, Any]:
    """{key: value} for sections ("control") and dotted keys ("control.solver") of ``p``."""
    out = {}
    for key in keys:
        v: Any = p
        for part in key.split("."):
            v = getattr(v, part)
        out[key] = to_dict(v)
    return out


def seed_globals(seed: int) -> None:
    """Seed Python's, NumPy's and torch's global RNGs: a stage's process (``begin``) and a fit job on a
    cluster worker (``fit_job``) start from the same state."""
    import torch

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def begin(stage: str, argv: list[str] | None = None, method: str | None = None) -> StageContext:
    """Parse --task, load + validate params.yaml (failing before any work), seed everything.

    ``method``: the method a matrix stage's instance fits (stage baseline): the context is named
    after it (its metrics file metrics/<task>/<method>.json) and fills ``${item.method}`` in.

    The params keys dvc.yaml declares for the stage (``declared_params``) are logged to MLflow and
    hashed into the run's ``params_hash`` tag; base.profile is logged beside them as a label.
    """
    ap = argparse.ArgumentParser(prog=f"python -m stages.{stage}")
    ap.add_argument("--task", required=stage != "report")
    ap.add_argument("--params", default="params.yaml")
    args = ap.parse_args(argv)
    if not Path("dvc.yaml").is_file():  # outputs are relative paths: they would land in this directory
        print(f"error: python -m stages.{stage} runs from the repository root (where dvc.yaml is), not from "
              f"{Path.cwd()}: cd there first (dvc repro does)", file=sys.stderr)
        raise SystemExit(2)
    try:
        from nodeil.registries import load_checked

        p = load_checked(args.params)
    except ParamsError as e:
        print(f"params error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    if args.task is not None and args.task not in p.base.tasks:
        print(f"params error: --task {args.task!r} is not in base.tasks {p.base.tasks}", file=sys.stderr)
        raise SystemExit(2)
    from nodeil.pipeline.signals import install_stop_handlers

    install_stop_handlers()  # SIGTERM = Ctrl-C (outputs discarded, MLflow run KILLED); dies with dvc
    import torch

    torch.set_num_threads(p.base.torch_threads)
    torch.set_flush_denormal(True)  # ReLU + RMSProp produce denormals: 7x slower iterations without this
    seed_globals(p.base.seed)
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    chosen = select_params(p, declared_params(stage, item={"method": method} if method else None))
    flat = {**flatten(chosen), "base.profile": p.base.profile}
    return StageContext(method or stage, args.task or "all", p, flat, params_hash(chosen), time.time())


def training_data(ctx: StageContext, task):
    """(demos, skill bounds, splits) as the demos and segment stages wrote them."""
    from nodeil.data.demos import load_demos
    from nodeil.pipeline.io import read_json

    demos = load_demos(ctx.art("demos"), task)
    seg = read_json(ctx.art("segment") / "segments.json", "segments")
    splits = read_json(ctx.art("segment") / "splits.json", "splits")
    if len(seg["bounds"]) != len(demos):
        raise SystemExit(f"{ctx.art('segment')}/segments.json covers {len(seg['bounds'])} demos, the demo file "
                         f"{len(demos)}: rerun the segment stage (dvc repro)")
    return demos, [[tuple(b) for b in bb] for bb in seg["bounds"]], splits


def fit_inputs(ctx: StageContext, step: Any) -> Any:
    """What fit step ``step`` (a ``nodeil.methods.base.FitStep``) gets in stage ``ctx``: the demos and the
    segment stage's bounds and splits, the task (with ``inputs.goal`` where the step reads ``inputs``),
    the params keys it declares (``budgets.factor_per_task`` applied) and its output folder, made."""
    from nodeil.methods import method_inputs, task_budgets
    from nodeil.methods.base import StepInputs
    from nodeil.tasks import get_task

    task = get_task(ctx.task_name)
    demos, bounds, splits = training_data(ctx, task)
    step_task, view = method_inputs(task_budgets(ctx.params, task.name), task, step.reads)
    out = ctx.task_artifacts / step.out
    out.mkdir(parents=True, exist_ok=True)
    return StepInputs(step_task, demos, bounds, splits, view, ctx.params.base.seed, ctx.task_artifacts, out,
                      ctx.task_artifacts / f".{step.name}.resume.pt")


def run_fit(ctx: StageContext, step: Any) -> Any:
    """Fit step ``step`` of stage ``ctx``: its ``FitResult``. Here, in the stage's process; or, with
    ``NODEIL_SCHEDULER`` set, as one job on that Dask cluster (docs/cluster.md), so that a cluster fits
    tasks and methods side by side while the host only logs. The job reads the inputs and writes the
    step's files on the shared checkout, on the stage's torch threads with the global RNGs seeded as
    ``begin`` seeds them: the same bytes as here (tests/test_pipeline.py). It has no MLflow run, so the
    live loss curves are missing; the whole history is logged when it returns."""
    from nodeil.pipeline.cluster import SCHEDULER_ENV

    if not os.environ.get(SCHEDULER_ENV):
        return step.run(fit_inputs(ctx, step))
    import torch

    from nodeil.pipeline.pool import JobPool

    with JobPool(1) as pool:
        return pool.submit(fit_job, ctx, step.name, torch.get_num_threads()).result()


def fit_job(ctx: StageContext, step_name: str, threads: int) -> Any:
    """On a cluster worker (``run_fit``): fit step ``step_name`` as the stage's own process would."""
    import torch

    from nodeil.methods import fit_step

    _, step = fit_step(step_name)
    torch.set_num_threads(threads)  # the stage's (base.torch_threads or the step's own); run_job restores 1
    seed_globals(ctx.params.base.seed)  # as begin seeds the stage's own process
    return step.run(fit_inputs(ctx, step))


def log_history(run, prefix: str, hist) -> None:
    run.log_curve(f"{prefix}_train_loss", hist.iteration, hist.train_loss)
    run.log_curve(f"{prefix}_val_loss", hist.iteration, hist.val_loss)
    run.log_curve(f"{prefix}_lr", hist.iteration, hist.lr)


def plot_history(path: Path, title: str, hist) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from nodeil.pipeline.io import atomic_path

    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.semilogy(hist.iteration, hist.train_loss, label="train (batch)")
    ax.semilogy(hist.iteration, hist.val_loss, label="validation")
    ax.set_xlabel("iteration")
    ax.set_ylabel("loss (mean over members)")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
