"""The smoke DAG (its own build: tests/smoke_dag.py) under faults and extensions: a broken checkpoint,
queued experiments, SIGKILL mid-stage, the stages' jobs on a Dask cluster, a sixth method."""

import json
import os
import shutil
import subprocess
import sys

import pytest
from smoke_dag import REPO
from smoke_dag import run as _run

from nodeil.pipeline.profile import apply_overlay

pytestmark = pytest.mark.pipeline  # pytest -m "not pipeline" runs everything else


def test_a_broken_checkpoint_fails_evaluate_before_any_episode(repo):
    root, env, _ = repo
    ck = root / "artifacts/peg_insertion/control/control_node.pt"
    good = ck.read_bytes()
    ck.write_bytes(b"\0" * len(good))
    try:
        r = subprocess.run([sys.executable, "-m", "stages.evaluate", "--task", "peg_insertion"], cwd=root, env=env,
                           capture_output=True, text=True)
    finally:
        ck.write_bytes(good)
    assert r.returncode != 0 and "control_node.pt" in r.stderr
    assert "node_il split" not in r.stderr and "bc split" not in r.stderr  # no progress bar of any episode started


def test_queued_experiments_land_in_the_repo_store_tagged(repo):
    """Two `dvc exp run --queue` experiments on two workers at once: every run lands in <repo>/mlflow.db
    (the default store, found from inside DVC's temp copies), tagged with its experiment name."""
    import time

    import mlflow

    root, env, _ = repo
    env = {k: v for k, v in env.items() if k != "MLFLOW_TRACKING_URI"}  # exercise the default store path
    for sigma in (0.05, 0.3):
        _run(f"dvc exp run --queue -n sigma{sigma} -S 'ablate.noise_sigmas=[{sigma}]'", root, env)
    _run("dvc queue start -j 2", root, env)
    deadline = time.time() + 900
    while time.time() < deadline:
        status = _run("dvc queue status", root, env)
        if "Queued" not in status and "Running" not in status:
            break
        time.sleep(5)
    assert status.count("Success") == 2, status
    client = mlflow.tracking.MlflowClient(f"sqlite:///{root / 'mlflow.db'}")
    exp = client.get_experiment_by_name("nodeil")
    runs = client.search_runs([exp.experiment_id], "tags.stage = 'ablate'", max_results=1000)
    tagged = {r.data.tags.get("dvc_exp_name") for r in runs} - {""}
    assert tagged == {"sigma0.05", "sigma0.3"}, tagged
    # each experiment's stage runs are nested under one parent run named after it
    parents = {r.data.tags.get("mlflow.parentRunId") for r in runs if r.data.tags.get("dvc_exp_name")}
    assert len(parents) == 2 and None not in parents, parents
    names = {client.get_run(pid).data.tags.get("nodeil_parent") for pid in parents}
    assert names == {"dvc exp sigma0.05", "dvc exp sigma0.3"}, names


def test_sigkill_mid_stage_then_repro_completes_with_identical_results(repo):
    """SIGKILL the control stage mid-training: nothing half-written is left in place, and the
    next `dvc repro` reruns it (and only what follows) to the same numbers."""
    import signal
    import time

    root, env, _ = repo
    path = root / "metrics/peg_insertion/control.json"
    before = json.loads(path.read_text())
    params = (root / "params.yaml").read_text()
    slow = params.replace("iterations: 6, grad_clip: 1.0, val_every: 3}\nevaluate",
                          "iterations: 400, grad_clip: 1.0, val_every: 3}\nevaluate")
    assert slow != params
    (root / "params.yaml").write_text(slow)
    try:
        proc = subprocess.Popen("exec dvc repro control@peg_insertion", cwd=root, env=env, shell=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        ckpt = root / "artifacts/peg_insertion/.control.resume.pt"
        deadline = time.time() + 120
        while not ckpt.exists() and time.time() < deadline:  # wait until training is under way
            time.sleep(0.2)
        assert ckpt.exists()
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        assert not (root / "artifacts/peg_insertion/control/control_node.pt").exists() or \
            json.loads(path.read_text()) == before  # DVC removed the stale output, or it is untouched
    finally:
        (root / "params.yaml").write_text(params)
    out = _run("dvc repro", root, env)
    assert "Running stage 'control@peg_insertion'" in out or "is cached" in out
    after = json.loads(path.read_text())
    for k in ("val_loss_best", "val_first_action_pos_mm"):
        assert after[k] == before[k]


def test_fits_evaluate_and_sweep_on_a_dask_cluster_write_the_same_bytes(repo, tmp_path):
    """NODEIL_SCHEDULER set (docs/cluster.md): a forced rerun of the fits, evaluate and sweep sends every
    job to a real Dask cluster on 127.0.0.1 (two single-thread workers importing the scratch repo's
    code): each fit step whole as one job (nodeil.pipeline.stage.run_fit; GAIL's per-split pool inline
    in it), evaluate's and the sweep's rollouts and refits as theirs. They write the bytes the stages'
    own processes and the process pool wrote: the metrics, the episode tables, and dvc.lock (the hash
    of every output: the checkpoints, the rollout videos, the sweep's refitted models). The variable is
    no param: nothing else reruns."""
    from dask_cluster import local_cluster

    root, env, _ = repo
    fits = ["dynamics", "control", "bc", "gail", "gp_il"]
    files = [*(f"metrics/peg_insertion/{f}.json" for f in fits), "metrics/peg_insertion/evaluate.json",
             "metrics/peg_insertion/evaluate_episodes.csv", "metrics/peg_insertion/sweep.json",
             "metrics/peg_insertion/sweep_episodes.csv", "dvc.lock"]
    before = {f: (root / f).read_bytes() for f in files}
    stages = ("dynamics@peg_insertion control@peg_insertion baseline@peg_insertion-bc baseline@peg_insertion-gail "
              "gp_il@peg_insertion evaluate@peg_insertion sweep@peg_insertion")
    with local_cluster(tmp_path / "dask", pythonpath=str(root)) as cluster:
        out = _run(f"dvc repro -f -s {stages}", root, {**env, "NODEIL_SCHEDULER": cluster.address})
        ran = cluster.task_prefixes()
    assert out.count("Running stage") == 7, out[-2000:]
    assert {"fit_job", "evaluate_one_split", "render_video_job", "train_and_evaluate"} <= ran, ran  # on the cluster
    assert [f for f in files if (root / f).read_bytes() != before[f]] == []
    assert "Running stage" not in _run("dvc repro", root, env)  # switching executors invalidated nothing


def test_a_new_method_is_its_module_and_its_params_section(repo):
    """A sixth method (tests/toy_method.py: nearest-neighbour replay) is one new module in
    nodeil/methods/ and params.yaml edits (its section, its name in the method lists), nothing else:
    dvc repro fits it in the baseline matrix and it appears in evaluate, the sweep and the report,
    without rerunning any other method's fit."""
    root, env, _ = repo
    before = json.loads((root / "metrics/peg_insertion/evaluate.json").read_text())
    # the built repo is committed whole: the new method must add exactly two entries to git status
    git_status = "git status --porcelain --untracked-files=all"
    status_before = set(_run(git_status, root, env).splitlines())
    shutil.copyfile(REPO / "tests" / "toy_method.py", root / "nodeil/methods/nearest.py")
    params = (root / "params.yaml").read_text()
    lists = "[node_il, bc, gail, bco, gp_il, nearest]"
    edited = (apply_overlay(params, f"baseline: {{methods: [bc, bco, gail, nearest]}}\nevaluate: {{methods: {lists}}}\n"
                                    f"sweep: {{methods: {lists}}}\n")
              + "nearest: {neighbours: 1}\n")
    assert edited.count("nearest") == 4, edited
    (root / "params.yaml").write_text(edited)
    after = set(_run(git_status, root, env).splitlines())
    assert " M params.yaml" in after and after - status_before <= {" M params.yaml", "?? nodeil/methods/nearest.py"}, \
        sorted(after - status_before)
    assert "?? nodeil/methods/nearest.py" in after - status_before, sorted(after - status_before)
    assert "baseline@peg_insertion-nearest" in _run("dvc stage list", root, env)
    out = _run("dvc repro", root, env)
    ran = {line.split("'")[1] for line in out.splitlines() if line.startswith("Running stage")}
    assert "baseline@peg_insertion-nearest" in ran, out[-3000:]
    assert not ran & {"baseline@peg_insertion-bc", "baseline@peg_insertion-bco", "baseline@peg_insertion-gail",
                      "gp_il@peg_insertion", "dynamics@peg_insertion", "control@peg_insertion"}, ran
    assert (root / "artifacts/peg_insertion/methods/nearest/nearest.npz").exists()
    fit = json.loads((root / "metrics/peg_insertion/nearest.json").read_text())
    assert fit["loo_target_mse"] >= 0
    after = json.loads((root / "metrics/peg_insertion/evaluate.json").read_text())
    assert set(after) == set(before) | {"nearest"} and 0 <= after["nearest"]["success_rate_mean"] <= 1
    assert {m: after[m] for m in before} == before  # the other methods' episodes are unchanged
    sweep = json.loads((root / "metrics/peg_insertion/sweep.json").read_text())
    assert "nearest" in sweep["points"]
    table = (root / "reports/table2_success.md").read_text()
    assert "1-NN" in table and table.index("GP-IL") < table.index("1-NN") < table.index("NODE-IL"), table
    summary = json.loads((root / "summary.json").read_text())
    assert summary["peg"]["nearest"] == round(after["nearest"]["success_rate_mean"], 4)
