"""MLflow's server serves our runs' artifacts over HTTP, also after the repo has moved."""

import shutil
import socket
import subprocess
import time
import urllib.request

import pytest


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.read()


def test_the_server_serves_a_runs_artifacts_by_a_path_relative_to_the_repo(tmp_path, monkeypatch):
    from mlflow.tracking import MlflowClient

    from nodeil import tracking

    repo = tmp_path / "repo"
    repo.mkdir()
    monkeypatch.setenv("NODEIL_REPO_ROOT", str(repo))
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.delenv("NODEIL_PARENT_RUN", raising=False)
    artifact = tmp_path / "loss.png"
    artifact.write_bytes(b"\x89PNG not really, but bytes to compare " * 50)
    with tracking.start_run("peg_insertion", "dynamics", {"a": 1}, "hash") as run:
        run.log_artifact(artifact)
    logged = MlflowClient(tracking.tracking_uri()).get_run(run.run_id)
    assert logged.info.artifact_uri.startswith(str(repo / "mlruns" / "nodeil"))  # inside the repo, not the cwd

    # the repo moves: the proxied endpoint finds the artifact relative to the new location
    moved = tmp_path / "moved"
    shutil.move(repo, moved)
    monkeypatch.setenv("NODEIL_REPO_ROOT", str(moved))
    port = _free_port()
    cmd = tracking.serve_command(port)
    assert cmd[cmd.index("--host") + 1] == "127.0.0.1"  # loopback only
    server = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 120
        while True:
            try:
                _get(f"{base}/health")
                break
            except OSError:
                if time.monotonic() > deadline or server.poll() is not None:
                    pytest.fail("mlflow server did not come up")
                time.sleep(1)
        url = tracking.proxied_artifact_url(base, logged, "loss.png")
        assert url == f"{base}/api/2.0/mlflow-artifacts/artifacts/nodeil/{run.run_id}/artifacts/loss.png"
        assert _get(url) == artifact.read_bytes()
    finally:
        server.terminate()
        server.wait(timeout=30)
