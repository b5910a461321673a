"""MLflow: the server serves our runs' artifacts over HTTP, also after the repo has moved; fits' curves arrive live."""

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


@pytest.mark.pipeline  # an MLflow server process
def test_the_server_serves_a_runs_artifacts_by_a_path_relative_to_the_repo(tmp_path, monkeypatch):
    from mlflow.tracking import MlflowClient

    from nodeil.pipeline import tracking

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


def test_a_fits_curve_is_in_mlflow_while_the_fit_runs(tmp_path, monkeypatch):
    """Inside a stage's run, every fit's validation points reach MLflow as they happen: the
    store, read from within the fit's own loss function, already holds the earlier points."""
    import torch
    from mlflow.tracking import MlflowClient

    from nodeil.config import OptimConfig
    from nodeil.pipeline import tracking
    from nodeil.train.loop import fit

    monkeypatch.setenv("NODEIL_REPO_ROOT", str(tmp_path))
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.delenv("NODEIL_PARENT_RUN", raising=False)
    w = torch.nn.Parameter(torch.tensor([3.0]))
    model = torch.nn.Module()
    model.w = w
    seen_during_fit: list[int] = []
    with tracking.start_run("peg_insertion", "bc", {"a": 1}, "hash") as run:
        client = MlflowClient(tracking.tracking_uri())

        def loss_fn(gen):
            seen_during_fit.append(len(client.get_metric_history(run.run_id, "live/toy/val_loss")))
            return (model.w ** 2)

        fit("toy", model, loss_fn, lambda: model.w.detach() ** 2, OptimConfig(optimizer="adam", lr=0.1, iterations=6,
                                                                                val_every=2, lr_schedule="constant"), 0)
    # iterations 0..5, validation after 2, 4 and 6: the 3rd and 5th loss calls see 1 and 2 points
    assert seen_during_fit == [0, 0, 1, 1, 2, 2]
    history = client.get_metric_history(run.run_id, "live/toy/val_loss")
    assert [m.step for m in sorted(history, key=lambda m: m.step)] == [2, 4, 6]
    vals = [m.value for m in sorted(history, key=lambda m: m.step)]
    assert vals == sorted(vals, reverse=True)  # the loss falls, as logged
