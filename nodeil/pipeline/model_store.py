"""Trained policies as MLflow models: ``mlflow.pyfunc.load_model(uri).predict(frame)`` acts.

Each (method, split) policy the evaluate stage tests is saved as a pyfunc model whose input is one
row per query: the state ``x0 ... x{n-1}`` (the task's state vector, ``Task.state_parts`` order)
and the active ``skill``; its output is the (rows, 8) raw TCP-pose action ``Policy.act`` returns
(normalised position, wxyz quaternion, gripper). The model carries the method's checkpoint files as
MLflow artifacts and loads them through the method registry (``nodeil.methods.load_policy``), so it
acts exactly as the rollout's policy does; loading needs the ``nodeil`` package installed (the
project's venv), which the model's pip requirements name.

No pickled object: the model's code is nodeil/pipeline/mlflow_policy.py (MLflow's models-from-code). A
pyfunc model is still code by design: loading one from an untrusted store runs its code, as
installing a package does. So ``model_digest`` records a hash of every file of each model in
``registry/<task>.json`` and ``load_checked_model`` refuses a model whose files differ (a replaced
code file, a tampered checkpoint) before MLflow loads anything.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from mlflow.pyfunc import PythonModel

MODEL_DIR = "policy"  #: the artifact path of the model in its run: runs:/<run_id>/policy
CODE = Path(__file__).with_name("mlflow_policy.py")  #: the model's code (models-from-code)
#: MLmodel entries that differ between two saves of the same model (ids, times, source paths)
VOLATILE = ("model_uuid", "utc_time_created", "model_id", "run_id", "artifact_path", "model_size_bytes")


class TamperedModelError(ValueError):
    """A model whose files are not those its registry record hashed."""


def _canonical_mlmodel(path: Path) -> bytes:
    """MLmodel without what differs between two saves of one model; the code file by its name in the
    model (the loader runs that file), the artifacts by their paths in it."""
    from nodeil.config import read_yaml

    m = read_yaml(path)
    for key in VOLATILE:
        m.pop(key, None)
    pf = m.get("flavors", {}).get("python_function", {})
    for art in (pf.get("artifacts") or {}).values():
        art.pop("uri", None)
    if pf.get("model_code_path"):
        pf["model_code_path"] = Path(pf["model_code_path"]).name
    return json.dumps(m, sort_keys=True, default=str).encode()


def model_digest(model_dir: Path) -> dict[str, str]:
    """{file path in the model: sha256} for every file of a saved model (MLmodel canonicalised)."""
    out = {}
    for f in sorted(p for p in Path(model_dir).rglob("*") if p.is_file()):
        rel = f.relative_to(model_dir).as_posix()
        out[rel] = hashlib.sha256(_canonical_mlmodel(f) if rel == "MLmodel" else f.read_bytes()).hexdigest()
    return out


def load_checked_model(model_uri: str, expected: dict[str, str]) -> Any:
    """``mlflow.pyfunc.load_model`` of ``model_uri`` (a runs:/ or models:/ URI, or a folder) once every
    file of the model hashes as ``expected`` (registry/<task>.json); TamperedModelError, naming the
    files, before anything of the model is loaded or run otherwise."""
    import mlflow.artifacts
    import mlflow.pyfunc

    local = Path(model_uri) if Path(model_uri).is_dir() else Path(mlflow.artifacts.download_artifacts(model_uri))
    got = model_digest(local)
    bad = sorted({f for f in got.keys() | expected.keys() if got.get(f) != expected.get(f)})
    if bad:
        raise TamperedModelError(f"model {model_uri}: {', '.join(bad[:5])}{' ...' if len(bad) > 5 else ''} "
                                 f"differ from the hashes its registry record holds (added, removed or changed); "
                                 f"refusing to load it: loading a model runs its code. Rerun the register stage "
                                 f"to re-register the policies this checkout trained")
    return mlflow.pyfunc.load_model(str(local))


def load_registered(task_name: str, method: str, split: int, registry: Path = Path("registry")) -> Any:
    """The registered model of ``method``'s ``split`` policy on ``task_name``, checked against
    ``registry/<task>.json`` (``models:/nodeil-<task>-<method>@split<k>``)."""
    from nodeil.pipeline.io import read_json

    rec = read_json(registry / f"{task_name}.json", "registry record")[method][str(split)]
    return load_checked_model(rec["alias"], rec["files"])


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
        mlflow.pyfunc.save_model(str(path), python_model=str(CODE),
                                 artifacts={"meta": str(meta), **{k: str(v) for k, v in artifacts.items()}},
                                 signature=signature(state_dim), pip_requirements=pip_requirements,
                                 input_example=input_example)


def log_policy_model(client: Any, run_id: str, task_name: str, method: str, artifacts: dict[str, Path], split: int,
                     state_dim: int, pip_requirements: list[str],
                     input_example: Any = None) -> tuple[str, dict[str, str]]:
    """Save the model and log it to ``run_id`` under ``policy/``; (``runs:/<run_id>/policy``, the
    model's file hashes, taken from the saved copy before it was logged)."""
    tmp = Path(tempfile.mkdtemp())
    try:
        save_policy_model(tmp / MODEL_DIR, task_name, method, artifacts, split, state_dim, pip_requirements,
                          input_example)
        digest = model_digest(tmp / MODEL_DIR)
        client.log_artifacts(run_id, str(tmp / MODEL_DIR), MODEL_DIR)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return f"runs:/{run_id}/{MODEL_DIR}", digest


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
