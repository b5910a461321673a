"""The smoke DAG in a scratch copy of the repo, for the two pipeline test modules (tests/test_pipeline.py,
tests/test_pipeline_faults.py). tests/conftest.py offers the fixtures; their module scope gives each module
a build of its own, so that scripts/test.sh's two pytest workers run the two modules side by side."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from nodeil.pipeline.profile import switch

REPO = Path(__file__).resolve().parents[1]
IGNORE = shutil.ignore_patterns(".venv", ".reproduction", "artifacts", "metrics", "mlflow.db", ".git", "cache", "tmp",
                                "reports", "__pycache__", "*.egg-info", ".pytest_cache", ".mypy_cache", ".ruff_cache",
                                "dvc.lock")


def run(cmd, cwd, env):
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, shell=True)
    assert r.returncode == 0, f"{cmd} failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r.stdout + r.stderr


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The smoke DAG run once in a scratch repo, then committed whole (sources, dvc.lock, metrics)
    as ``built``, with a copy of its MLflow store beside it: the state every test starts from."""
    root = tmp_path_factory.mktemp("pipeline") / "repo"
    shutil.copytree(REPO, root, ignore=IGNORE)
    switch("smoke", root)  # params.yaml <- profiles/default.yaml with profiles/smoke.yaml over it
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
           "MLFLOW_TRACKING_URI": f"sqlite:///{root / 'mlflow.db'}", "MLFLOW_DISABLE_TELEMETRY": "true",
           # dvc exp commits experiments: give git an identity even on a machine without one
           "GIT_AUTHOR_NAME": "nodeil-test", "GIT_AUTHOR_EMAIL": "test@localhost",
           "GIT_COMMITTER_NAME": "nodeil-test", "GIT_COMMITTER_EMAIL": "test@localhost"}
    run("git init -q && git add -A && git -c user.email=t@t -c user.name=t commit -qm init", root, env)
    out = run("dvc repro", root, env)
    run("git add -A && git -c user.email=t@t -c user.name=t commit -qm built && git tag built", root, env)
    shutil.copyfile(root / "mlflow.db", root.parent / "mlflow.db.built")
    return root, env, out


@pytest.fixture
def repo(built):
    """The built repo as the smoke DAG left it, whatever the test before did (no test depends on
    another's order): tracked files back to the ``built`` commit, untracked files (a new method's
    module) removed, the MLflow store copied back, and every DVC output checked out from the cache
    as dvc.lock names it."""
    root, env, _ = built
    run("git reset -q --hard built && git clean -fdq", root, env)
    for sidecar in ("mlflow.db-journal", "mlflow.db-wal", "mlflow.db-shm"):
        (root / sidecar).unlink(missing_ok=True)
    shutil.copyfile(root.parent / "mlflow.db.built", root / "mlflow.db")
    run("dvc checkout -f -q", root, env)
    return built
