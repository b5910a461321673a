"""The names params.yaml holds, checked against the registries: tasks, methods, learning-curve budgets.

``nodeil.config`` is the schema every module imports, so it cannot import the registries (they
import its sections); the method sections and these checks live one level up and run at every
stage's start (``nodeil.pipeline.stage.begin``), right after the schema's, before any work.
``python -m nodeil.registries`` prints the whole schema.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from nodeil import config
from nodeil.config import Params, ParamsError, describe, params_type
from nodeil.experiments.ladder import check_rungs
from nodeil.methods import budget_methods, matrix_methods, method_names, method_sections
from nodeil.tasks import get_task, task_names


def _keys_named(section: Any, test: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """Every key of the params whose name passes ``test`` (any section's, nested ones included), with its path."""
    import dataclasses

    out = []
    for f in dataclasses.fields(section):
        value, key = getattr(section, f.name), f"{prefix}{f.name}"
        if test(f.name):
            out.append((key, value))
        elif dataclasses.is_dataclass(value):
            out += _keys_named(value, test, key + ".")
    return out


def _hidden_state_parts(section: Any) -> list[tuple[str, list[str]]]:
    """Every ``hidden_state_parts`` key of the params (control's, bc's, bco.policy's, ...), with its path."""
    return _keys_named(section, lambda name: name == "hidden_state_parts")


def check_names(p: Params) -> Params:
    """Raise ParamsError naming the key and the allowed names for any unknown task or method; ``p`` back."""
    with_budget = budget_methods()

    if not p.base.tasks:
        raise ParamsError("base.tasks: the task list is empty; allowed tasks: " + ", ".join(task_names()))
    for i, t in enumerate(p.base.tasks):
        if t not in task_names():
            raise ParamsError(f"base.tasks[{i}]: unknown task {t!r}; allowed tasks: {', '.join(task_names())}")
    for key, tasks in (("ablate.tasks", p.ablate.tasks), ("ladder.tasks", p.ladder.tasks)):
        for i, t in enumerate(tasks):
            if t not in p.base.tasks:
                raise ParamsError(f"{key}[{i}]: {t!r} is not in base.tasks; allowed: {', '.join(p.base.tasks)}")
    try:
        check_rungs(p.ladder.rungs)
    except ValueError as e:
        raise ParamsError(str(e)) from None
    for key, methods in (("evaluate.methods", p.evaluate.methods), ("sweep.methods", p.sweep.methods)):
        if not methods:
            raise ParamsError(f"{key}: the method list is empty; allowed: " + ", ".join(method_names()))
        for i, m in enumerate(methods):
            if m not in method_names():
                raise ParamsError(f"{key}[{i}]: unknown method {m!r}; allowed: {', '.join(method_names())}")
    fitted_here = matrix_methods()
    for i, m in enumerate(p.baseline.methods):
        if m not in fitted_here:
            raise ParamsError(f"baseline.methods[{i}]: {m!r} is not a method the baseline stage fits; allowed: "
                              f"{', '.join(fitted_here)} (the others' records list fit steps of their own stages)")
    for i, m in enumerate(p.evaluate.methods):  # its model must come from a stage that runs
        if m in fitted_here and m not in p.baseline.methods:
            raise ParamsError(f"evaluate.methods[{i}]: {m!r} is not fitted: add it to baseline.methods (now "
                              f"{', '.join(p.baseline.methods) or 'empty'})")
    for key, methods in (("videos.methods", p.videos.methods),  # films episodes the evaluate stage ran
                         ("validate.methods", p.validate.methods), ("fresh.methods", p.fresh.methods)):
        for i, m in enumerate(methods):  # rolled out from the models the evaluate stage tests
            if m not in p.evaluate.methods:
                raise ParamsError(f"{key}[{i}]: {m!r} is not evaluated; allowed (evaluate.methods): "
                                  f"{', '.join(p.evaluate.methods)}")
    for key, parts in _hidden_state_parts(p):  # a misspelt part would fail deep inside a fit, with a KeyError
        for t in p.base.tasks:
            names = [part.name for part in get_task(t).state_parts]
            for i, name in enumerate(parts):
                if name not in names:
                    raise ParamsError(f"{key}[{i}]: {name!r} is not a state part of task {t!r}; allowed: "
                                      f"{', '.join(names)}")
    for key, table in _keys_named(p, lambda name: name.endswith("_per_task")):  # any section's per-task table
        for t in table:
            if t not in task_names():
                raise ParamsError(f"{key}: unknown task {t!r}; allowed tasks: {', '.join(task_names())}")
    for key in ("action_noise_per_task", "rotation_noise_per_task"):
        for t, value in getattr(p.demos, key).items():
            if value < 0:
                raise ParamsError(f"demos.{key}.{t}: {value} is negative; a noise std is >= 0")
    for t, per_method in p.budgets.factor_per_task.items():
        if t not in task_names():
            raise ParamsError(f"budgets.factor_per_task: unknown task {t!r}; allowed tasks: {', '.join(task_names())}")
        for m in per_method:
            if m not in with_budget:
                raise ParamsError(f"budgets.factor_per_task.{t}: {m!r} has no budget to scale; allowed: "
                                  f"{', '.join(sorted(with_budget))}")
    if not p.curves.methods:
        raise ParamsError("curves.methods: the method list is empty; allowed: " + ", ".join(sorted(with_budget)))
    for i, m in enumerate(p.curves.methods):
        if m not in with_budget:
            raise ParamsError(f"curves.methods[{i}]: {m!r} has no learning-curve budget; allowed: "
                              f"{', '.join(sorted(with_budget))}")
    return p


def load_params(path: str | Path = "params.yaml") -> Params:
    """params.yaml checked against the schema with every registered method's section (names unchecked)."""
    return config.load_params(path, method_sections())


def params_from_dict(data: dict[str, Any]) -> Params:
    """As ``load_params``, from a mapping of sections."""
    return config.params_from_dict(data, method_sections())


def load_checked(path: str | Path = "params.yaml") -> Params:
    """``load_params`` (the schema, with every registered method's section) and ``check_names``
    (the registries): what a stage runs on."""
    return check_names(load_params(path))


def checked_from_dict(data: dict[str, Any]) -> Params:
    """As ``load_checked``, from a mapping of sections."""
    return check_names(params_from_dict(data))


def schema() -> type[Params]:
    """The params class of this checkout: the pipeline's sections and every registered method's."""
    return params_type(method_sections())


#: the params_check stage's output: its content never changes, so a rerun of the check (after any edit
#: of params.yaml) leaves every stage that depends on it up to date
CHECK_OUT = Path("artifacts/params_check.txt")


def check_command(params: str = "params.yaml", out: Path = CHECK_OUT) -> int:
    """The params_check stage (dvc.yaml): validate ``params`` before any other stage runs. DVC deletes
    a stage's outputs (git-tracked metrics included) before it runs the stage's command, so a stage
    checking its params itself would fail cleanly but lose its committed metrics; this stage runs
    first and every other stage depends on its output, so a bad key stops ``dvc repro`` here."""
    from nodeil.pipeline.io import atomic_path

    try:
        load_checked(params)
    except ParamsError as e:
        print(f"params error: {e}\n(nothing else ran and no output was deleted; fix {params} and rerun)",
              file=sys.stderr)
        return 2
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        tmp.write_text(f"{params} passed the schema and the registries' checks (python -m nodeil.registries check)\n")
    print(f"[params_check] {params} is valid")
    return 0


if __name__ == "__main__":  # python -m nodeil.registries: every params key, its type and what it does
    if sys.argv[1:2] == ["check"]:  # the params_check stage
        sys.exit(check_command(sys.argv[2] if len(sys.argv) > 2 else "params.yaml"))
    print("\n".join(describe(schema())))
