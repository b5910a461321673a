"""MLflow tracking: one store for every stage, deterministic run names, tags, batched logging.

Default store: SQLite at an *absolute* path inside the repo (``<repo>/mlflow.db``) so that
``dvc exp run --queue`` runs, which execute in temporary copies of the repo, land in the same
store as workspace runs. ``MLFLOW_TRACKING_URI`` overrides it.

Stage runs are nested under one parent run per pipeline run, so MLflow's UI groups what one
``dvc repro`` or one experiment produced: ``scripts/run.sh`` opens a parent (``python -m
nodeil.pipeline.tracking open-parent``) and exports its id as ``NODEIL_PARENT_RUN``; a ``dvc exp run``
experiment (``DVC_EXP_NAME``) gets a parent named after it, made by its first stage.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")


def repo_root() -> Path:
    """The *user's* repo root, also from inside a DVC temp/queue copy (DVC_ROOT is the copy)."""
    env = os.environ.get("NODEIL_REPO_ROOT")
    if env:
        return Path(env)
    here = Path.cwd().resolve()
    # `dvc exp run --temp/--queue` runs stages in <repo>/.dvc/tmp/exps/<tmpdir>
    marker = f"{os.sep}.dvc{os.sep}tmp{os.sep}exps{os.sep}"
    if marker in str(here):
        return Path(str(here).split(marker)[0])
    try:
        top = subprocess.run(["git", "rev-parse", "--git-common-dir"], capture_output=True, text=True, check=True,
                             cwd=here).stdout.strip()
        common = (here / top).resolve()
        if common.name == ".git":
            return common.parent
    except (subprocess.CalledProcessError, FileNotFoundError):
        pass
    return here


def tracking_uri() -> str:
    return os.environ.get("MLFLOW_TRACKING_URI") or f"sqlite:///{repo_root() / 'mlflow.db'}"


def _git() -> tuple[str, bool]:
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        # what `dvc repro` itself rewrites while it runs does not make the code dirty
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                                     ":!dvc.lock", ":!metrics", ":!reports"], capture_output=True,
                                    text=True, check=True).stdout.strip())
        return sha, dirty
    except (subprocess.CalledProcessError, FileNotFoundError):
        return "unknown", False


class TrackingError(RuntimeError):
    pass


EXPERIMENT = "nodeil"


#: where the runs' artifacts go: ``<repo>/mlruns/nodeil/<run_id>/artifacts``; ``serve`` hands
#: ``<repo>/mlruns`` to ``mlflow server --artifacts-destination``, so the server's proxied artifact
#: endpoint serves them by a path relative to the repo (``nodeil/<run_id>/artifacts/<file>``)
ARTIFACT_DIR = "mlruns"


def _experiment_id(client: Any) -> str:
    exp = client.get_experiment_by_name(EXPERIMENT)
    if exp:
        return exp.experiment_id
    # explicit, not MLflow's default ./mlruns of the current directory: a `dvc exp run --queue`
    # stage runs in a temporary copy of the repo, whose ./mlruns is deleted with the copy
    return client.create_experiment(EXPERIMENT, artifact_location=str(repo_root() / ARTIFACT_DIR / EXPERIMENT))


def _source_tags(stage: str, sha: str) -> dict[str, str]:
    """The tags MLflow's UI reads for a run's source and commit (``sha``, beside our own git_commit)."""
    tags = {"mlflow.source.type": "LOCAL", "mlflow.source.name": f"stages/{stage}.py"}
    if sha != "unknown":
        tags["mlflow.source.git.commit"] = sha
    return tags


def open_parent(client: Any, name: str, tags: dict[str, str] | None = None) -> str:
    """Create a parent run (RUNNING until ``close_parent``) and return its id."""
    run = client.create_run(_experiment_id(client), run_name=name,
                            tags={"nodeil_parent": name, **_source_tags("pipeline", _git()[0]), **(tags or {})})
    return run.info.run_id


def _parent_id(client: Any) -> tuple[str | None, bool]:
    """(the parent run of this stage's run, whether this stage keeps its status): NODEIL_PARENT_RUN
    (scripts/run.sh opens and closes it), or the ``dvc exp run`` experiment's, made by its first
    stage. Nothing runs after an experiment's last stage to close its parent, so each stage sets it
    RUNNING while it runs and ends it with its own status: after the experiment (or a ``dvc queue
    kill``) the parent holds the last stage's outcome, never RUNNING."""
    if os.environ.get("NODEIL_PARENT_RUN"):
        return os.environ["NODEIL_PARENT_RUN"], False
    exp_name = os.environ.get("DVC_EXP_NAME")
    if not exp_name:
        return None, False
    name = f"dvc exp {exp_name}"
    found = client.search_runs([_experiment_id(client)], f"tags.nodeil_parent = '{name}'", max_results=1)
    if not found:
        return open_parent(client, name, {"dvc_exp_name": exp_name}), True
    client.update_run(found[0].info.run_id, status="RUNNING")
    return found[0].info.run_id, True


def _store_error(db: Path, e: Exception) -> TrackingError | None:
    """A clear TrackingError for a damaged or full SQLite store (SQLAlchemy's own is a raw traceback
    naming neither the file nor what to do); None for any other error."""
    import shutil

    text = str(e).splitlines()[0] if str(e) else type(e).__name__
    if "malformed" in text or "not a database" in text:
        return TrackingError(f"MLflow store {db} is damaged ({text}): restore it from a backup, or move it aside "
                             f"(mv {db} {db}.broken) to start a new store; no pipeline output depends on it")
    if "disk is full" in text or "No space left" in text:
        free = shutil.disk_usage(db.parent).free / 2**20
        return TrackingError(f"MLflow store {db}: the disk is full ({free:.0f} MiB free on {db.parent}); free space "
                             f"and rerun (the stage's outputs were not written)")
    return None


class Run:
    """Thin wrapper over an active MLflow run with batched metric logging."""

    def __init__(self, client: Any, run_id: str):
        self.client, self.run_id = client, run_id

    def log_params(self, flat: dict[str, Any]) -> None:
        from mlflow.entities import Param

        params = [Param(k, str(v)[:6000]) for k, v in flat.items()]
        for i in range(0, len(params), 100):
            self.client.log_batch(self.run_id, params=params[i:i + 100])

    def log_metrics(self, metrics: dict[str, float], step: int = 0) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        ms = [Metric(k, float(v), now, step) for k, v in metrics.items()]
        for i in range(0, len(ms), 500):
            self.client.log_batch(self.run_id, metrics=ms[i:i + 500])

    def log_curve(self, name: str, steps: list[int], values: list[float]) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        ms = [Metric(name, float(v), now, int(s)) for s, v in zip(steps, values)]
        for i in range(0, len(ms), 500):
            self.client.log_batch(self.run_id, metrics=ms[i:i + 500])

    def log_fit_point(self, fit: str, iteration: int, train_loss: float, val_loss: float, lr: float) -> None:
        """One validation point of a fit that is running, as ``live/<fit>/{train_loss,val_loss,lr}`` at
        step ``iteration`` (the stage logs each fit's whole curve again under its own names at the end)."""
        self.log_metrics({f"live/{fit}/train_loss": train_loss, f"live/{fit}/val_loss": val_loss,
                          f"live/{fit}/lr": lr}, step=iteration)

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        self.client.log_artifact(self.run_id, str(path), artifact_path)


def _check_reachable(uri: str, timeout_s: float = 3.0) -> None:
    """Fail in seconds, not after MLflow's ~260 s of HTTP retries, when no server listens at ``uri``."""
    import socket
    from urllib.parse import urlsplit

    u = urlsplit(uri)
    port = u.port or (443 if u.scheme == "https" else 80)
    try:
        socket.create_connection((u.hostname or "127.0.0.1", port), timeout=timeout_s).close()
    except OSError as e:
        raise TrackingError(f"no MLflow server answers at {uri} ({e.strerror or e}); start one "
                            f"(mlflow server --host 127.0.0.1 --port {port}) or unset MLFLOW_TRACKING_URI "
                            f"to use the project's mlflow.db") from None


@contextlib.contextmanager
def start_run(task: str, stage: str, params: dict[str, Any], params_hash: str, method: str | None = None,
              split: int | None = None, extra_tags: dict[str, str] | None = None,
              script: str | None = None) -> Iterator[Run]:
    """Open a run named ``{task}__{stage}[__{method}__split{k}]`` with the standard tags (``script``: the
    stage module that runs it, ``stages/<script>.py``, where it is not the stage's name: the fit steps')."""
    import mlflow
    from mlflow.tracking import MlflowClient

    uri = tracking_uri()
    if uri.startswith("sqlite:///"):
        db = Path(uri[len("sqlite:///"):])
        if not db.parent.is_dir() or not os.access(db.parent, os.W_OK) or (db.exists() and not os.access(db, os.W_OK)):
            raise TrackingError(f"MLflow store {db} is not writable (its folder is missing or read-only); "
                                f"fix its permissions or set MLFLOW_TRACKING_URI")
        if db.exists() and db.stat().st_size == 0:
            # MLflow would silently create fresh tables in it: every earlier run's record would be gone
            raise TrackingError(f"MLflow store {db} is empty (0 bytes): its tracking history is lost (truncated?). "
                                f"Restore it from a backup, or delete it to start a new store")
    elif uri.startswith(("http://", "https://")):
        _check_reachable(uri)
    mlflow.set_tracking_uri(uri)
    client = MlflowClient(uri)
    store = Path(uri[len("sqlite:///"):]) if uri.startswith("sqlite:///") else None
    name = (f"{task}__{stage}" + (f"__{method}" if method is not None else "")
            + (f"__split{split}" if split is not None else ""))
    sha, dirty = _git()
    tags = {"dvc_stage": os.environ.get("DVC_STAGE", stage), "task": task, "stage": stage,
            "git_commit": sha, "git_dirty": str(dirty), "params_hash": params_hash,
            "dvc_exp_name": os.environ.get("DVC_EXP_NAME", ""), "profile": str(params.get("base.profile", ""))}
    if method is not None:
        tags["method"] = method
    if split is not None:
        tags["split"] = str(split)
    tags.update(_source_tags(script or stage, sha))
    tags.update(extra_tags or {})
    for attempt in range(8):  # SQLite under concurrent queue workers: retry on "database is locked"
        try:
            parent, owns_parent = _parent_id(client)
            run = client.create_run(_experiment_id(client), run_name=name,
                                    tags={**tags, **({"mlflow.parentRunId": parent} if parent else {})})
            break
        except Exception as e:  # noqa: BLE001
            if "locked" in str(e) and attempt < 7:
                time.sleep(0.5 * 2**attempt)
                continue
            if "already exists" in str(e):
                continue
            clear = _store_error(store, e) if store is not None else None
            if clear is not None:
                raise clear from None
            raise
    r = Run(client, run.info.run_id)
    r.log_params(params)
    status = "FAILED"
    from nodeil.train.loop import observing

    try:
        with observing(r.log_fit_point):  # curves appear while the stage trains, not when it ends
            yield r
        status = "FINISHED"
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (nodeil.pipeline.signals)
        status = "KILLED"
        raise
    finally:
        client.set_terminated(r.run_id, status=status)
        if parent and owns_parent:
            client.set_terminated(parent, status=status)


def serve_command(port: int = 5000) -> list[str]:
    """``mlflow server`` on this project's store, listening on loopback only, with the repo's
    artifact folder as the proxied artifact root (``/api/2.0/mlflow-artifacts/artifacts/...``)."""
    import sys

    return [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", tracking_uri(), "--artifacts-destination",
            str(repo_root() / ARTIFACT_DIR), "--host", "127.0.0.1", "--port", str(port), "--workers", "1"]


def proxied_artifact_url(server: str, run: Any, path: str) -> str:
    """The URL under which ``serve``'s server returns artifact ``path`` of ``run`` (an MLflow Run)."""
    root = Path(run.info.artifact_uri.removeprefix("file://")).resolve()
    base = (repo_root() / ARTIFACT_DIR).resolve()
    # a moved repo: the run's recorded root is elsewhere, its last three parts are <exp>/<run>/artifacts
    rel = root.relative_to(base) if root.is_relative_to(base) else Path(*root.parts[-3:])
    return f"{server.rstrip('/')}/api/2.0/mlflow-artifacts/artifacts/{rel.as_posix()}/{path}"


def _cli(argv: list[str]) -> None:
    """``open-parent NAME`` prints a new parent run's id; ``close-parent RUN_ID EXIT_STATUS`` ends
    it; ``serve [PORT]`` runs MLflow's server (UI and artifacts over HTTP) on 127.0.0.1."""
    if argv[:1] == ["serve"] and len(argv) <= 2:
        if len(argv) == 2 and not argv[1].isdigit():
            raise SystemExit(f"serve takes a port number, got {argv[1]!r}: the server listens on 127.0.0.1 only "
                             f"(e.g. python -m nodeil.pipeline.tracking serve 5000)")
        cmd = serve_command(int(argv[1]) if len(argv) == 2 else 5000)
        os.execv(cmd[0], cmd)
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri())
    if len(argv) == 2 and argv[0] == "open-parent":
        print(open_parent(client, argv[1]))
    elif len(argv) == 3 and argv[0] == "close-parent":
        client.set_terminated(argv[1], status="FINISHED" if argv[2] == "0" else "FAILED")
    else:
        raise SystemExit("usage: python -m nodeil.pipeline.tracking open-parent NAME | close-parent RUN_ID EXIT_STATUS "
                         "| serve [PORT]")


if __name__ == "__main__":
    import sys

    _cli(sys.argv[1:])
