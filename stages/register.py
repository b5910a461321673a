"""register: every method's trained policy of every split as an MLflow model, registered by name.

Each (method, split) policy that the evaluate stage tests becomes a pyfunc model
(nodeil.pipeline.model_store) logged to a run of its own under ``policy/`` and registered as a new version
of ``nodeil-<task>-<method>`` (tagged with its split). Before anything is written the stage checks
the round trip: the loaded model's actions on states from the split's test demos must equal the
policy's own, to the bit. Writes ``registry/<task>.json``: each model's registered name and alias
(``models:/<name>@split<k>``) and the hash of every file of the model, which a rerun leaves
byte-identical; the run id and version number, new on every run, stay in MLflow (the alias resolves
to the latest). Load a model through nodeil, which checks those hashes before anything runs:

    nodeil.pipeline.model_store.load_registered("peg_insertion", "node_il", 0).predict(frame)
"""

from pathlib import Path

import numpy as np
import pandas as pd

from nodeil.methods import artifact_map, load_policy
from nodeil.pipeline.io import write_json
from nodeil.pipeline.model_store import (
    load_checked_model,
    log_policy_model,
    project_requirements,
    register,
    state_columns,
)
from nodeil.pipeline.stage import begin, training_data
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task

ROOT = Path(__file__).resolve().parents[1]
#: states per split the round trip compares (spread over one test demo, every skill visited)
CHECK_STATES = 12


def check_frame(task, demos, bounds, split: dict) -> pd.DataFrame:
    """CHECK_STATES rows (state columns + skill) from the split's first test demo."""
    i = split["test"][0]
    states = demos[i].states
    steps = np.linspace(0, len(states) - 2, CHECK_STATES).round().astype(int)
    skill = [next((k for k, (a, b) in enumerate(bounds[i]) if a <= t < b), len(bounds[i]) - 1) for t in steps]
    frame = pd.DataFrame(states[steps].astype(np.float64), columns=state_columns(task.state_dim))
    frame["skill"] = np.asarray(skill, dtype=np.int64)
    return frame


def main() -> None:
    ctx = begin("register")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, bounds, splits = training_data(ctx, task)
    artifacts = {m: artifact_map(ctx.task_artifacts, [m]) for m in p.evaluate.methods}
    pins = project_requirements(ROOT)
    record: dict = {}
    for method in p.evaluate.methods:
        for split in splits:
            k = split["split"]
            frame = check_frame(task, demos, bounds, split)
            policy = load_policy(method, artifacts[method], task, k)
            expected = np.stack([policy.act(row[:-1], int(row[-1])) for row in frame.to_numpy()]).astype(np.float64)
            with start_run(task.name, "register", ctx.flat, ctx.hash, method=method, split=k) as run:
                uri, files = log_policy_model(run.client, run.run_id, task.name, method, artifacts[method], k,
                                              task.state_dim, pins, frame.head(2))
                got = np.asarray(load_checked_model(uri, files).predict(frame), np.float64)
                diff = float(np.abs(got - expected).max())
                run.log_metrics({"roundtrip_max_abs_diff": diff})
                if got.shape != expected.shape or diff != 0.0:
                    raise SystemExit(f"[register:{task.name}] {method} split {k}: the MLflow model acts differently "
                                     f"from the policy (max |diff| {diff:g}, shapes {got.shape} / {expected.shape})")
                name = f"nodeil-{task.name}-{method}"
                version = register(run.client, name, uri, run.run_id, {"split": str(k), "task": task.name},
                                   f"split{k}")
            record.setdefault(method, {})[str(k)] = {"registered_model": name, "alias": f"models:/{name}@split{k}",
                                                     "artifact_path": uri.rsplit("/", 1)[-1],
                                                     "roundtrip_max_abs_diff": diff, "files": files}
            print(f"[register:{task.name}] {method} split {k}: {uri} -> models:/{name}/{version} (@split{k})")
    out = Path("registry") / f"{task.name}.json"  # not under metrics/: the report reads all of metrics/
    write_json(out, record)
    ctx.done([out])


if __name__ == "__main__":
    main()
