"""Trained policies as MLflow models: ``mlflow.pyfunc.load_model(uri).predict(frame)`` acts.

Each (method, split) policy the evaluate stage tests is saved as a pyfunc model whose input is one
row per query: the state ``x0 ... x{n-1}`` (the task's state vector, ``Task.state_parts`` order)
and the active ``skill``; its output is the (rows, 8) raw TCP-pose action ``Policy.act`` returns
(normalised position, wxyz quaternion, gripper). The model carries the method's checkpoint files as
MLflow artifacts and loads them through the method registry (``nodeil.methods.load_policy``), so it
acts exactly as the rollout's policy does; loading needs the ``nodeil`` package installed (the
project's venv), which the model's pip requirements name.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from mlflow.pyfunc import PythonModel

MODEL_DIR = "policy"  #: the artifact path of the model in its run: runs:/<run_id>/policy


def state_columns(state_dim: int) -> list[str]:
    return [f"x{i}" for i in range(state_dim)]


def signature(state_dim: int) -> Any:
    from mlflow.models import ModelSignature
    from mlflow.types import ColSpec, Schema, TensorSpec

    cols: list[ColSpec | TensorSpec] = [ColSpec("double", c) for c in state_columns(state_dim)]
    inputs = Schema([*cols, ColSpec("long", "skill")])
    return ModelSignature(inputs=inputs, outputs=Schema([TensorSpec(np.dtype("float64"), (-1, 8))]))


class PolicyModel(PythonModel):
    """The pyfunc face of one split's policy of one method."""

    def load_context(self, context: Any) -> None:
        from nodeil.methods import load_policy
        from nodeil.tasks import get_task

        meta = json.loads(Path(context.artifacts["meta"]).read_text())
        self.task = get_task(meta["task"])
        arts = {k: Path(context.artifacts[k]) for k in meta["artifact_keys"]}
        self.policy = load_policy(meta["method"], arts, self.task, meta["split"])
        self.columns = state_columns(self.task.state_dim)

    # no type hints: MLflow reads them as a schema (ours is the explicit signature)
    def predict(self, context, model_input, params=None):  # type: ignore[no-untyped-def]
        missing = [c for c in (*self.columns, "skill") if c not in model_input.columns]
        if missing:
            raise ValueError(f"the input lacks columns {missing[:5]}{'...' if len(missing) > 5 else ''}: one row per "
                             f"query, the state as x0..x{self.task.state_dim - 1} and the active skill")
        x = model_input[self.columns].to_numpy(np.float64)
        skill = model_input["skill"].to_numpy()
        return np.stack([np.asarray(self.policy.act(x[i], int(skill[i])), np.float64) for i in range(len(x))])


def save_policy_model(path: Path, task_name: str, method: str, artifacts: dict[str, Path], split: int,
                      state_dim: int, pip_requirements: list[str], input_example: Any = None) -> None:
    """Write the pyfunc model of ``method``'s ``split`` policy to the directory ``path``."""
    import mlflow.pyfunc

    with tempfile.TemporaryDirectory() as tmp:
        meta = Path(tmp) / "meta.json"
        meta.write_text(json.dumps({"task": task_name, "method": method, "split": split,
                                    "artifact_keys": sorted(artifacts)}))
        mlflow.pyfunc.save_model(str(path), python_model=PolicyModel(),
                                 artifacts={"meta": str(meta), **{k: str(v) for k, v in artifacts.items()}},
                                 signature=signature(state_dim), pip_requirements=pip_requirements,
                                 input_example=input_example)


def log_policy_model(client: Any, run_id: str, task_name: str, method: str, artifacts: dict[str, Path], split: int,
                     state_dim: int, pip_requirements: list[str], input_example: Any = None) -> str:
    """Save the model and log it to ``run_id`` under ``policy/``; returns ``runs:/<run_id>/policy``."""
    tmp = Path(tempfile.mkdtemp())
    try:
        save_policy_model(tmp / MODEL_DIR, task_name, method, artifacts, split, state_dim, pip_requirements,
                          input_example)
        client.log_artifacts(run_id, str(tmp / MODEL_DIR), MODEL_DIR)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return f"runs:/{run_id}/{MODEL_DIR}"


def register(client: Any, name: str, model_uri: str, run_id: str, tags: dict[str, str], alias: str) -> str:
    """A new version of registered model ``name`` (created on first use) pointing at ``model_uri``,
    and ``alias`` moved to it (``models:/<name>@<alias>`` names the latest whatever the version)."""
    from mlflow.exceptions import MlflowException

    try:
        client.create_registered_model(name)
    except MlflowException as e:
        if "already exists" not in str(e).lower() and "RESOURCE_ALREADY_EXISTS" not in str(e):
            raise
    version = str(client.create_model_version(name, model_uri, run_id=run_id, tags=tags).version)
    client.set_registered_model_alias(name, alias, version)
    return version


def project_requirements(root: Path) -> list[str]:
    """The pins the model needs (requirements.lock), so MLflow does not infer them (slow, and wrong
    for an editable install); plus this project itself."""
    lock = root / "requirements.lock"
    pins = [ln.strip() for ln in lock.read_text().splitlines() if ln.strip() and not ln.startswith(("#", "-"))]
    return [*pins, "nodeil"]
