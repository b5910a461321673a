"""The whole DAG on the smoke profile in a scratch copy of the repo: every stage runs and writes
what it declares, MLflow holds the runs, reruns are no-ops and deterministic, and editing a
control param invalidates exactly control and what follows it."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from nodeil.pipeline.profile import apply_overlay, switch

pytestmark = pytest.mark.pipeline  # pytest -m "not pipeline" runs everything else

REPO = Path(__file__).resolve().parents[1]
IGNORE = shutil.ignore_patterns(".venv", ".reproduction", "artifacts", "metrics", "mlflow.db", ".git", "cache", "tmp",
                                "reports", "__pycache__", "*.egg-info", ".pytest_cache", ".mypy_cache", ".ruff_cache",
                                "dvc.lock")


def _run(cmd, cwd, env):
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
    _run("git init -q && git add -A && git -c user.email=t@t -c user.name=t commit -qm init", root, env)
    out = _run("dvc repro", root, env)
    _run("git add -A && git -c user.email=t@t -c user.name=t commit -qm built && git tag built", root, env)
    shutil.copyfile(root / "mlflow.db", root.parent / "mlflow.db.built")
    return root, env, out


@pytest.fixture
def repo(built):
    """The built repo as the smoke DAG left it, whatever the test before did (no test depends on
    another's order): tracked files back to the ``built`` commit, untracked files (a new method's
    module) removed, the MLflow store copied back, and every DVC output checked out from the cache
    as dvc.lock names it."""
    root, env, _ = built
    _run("git reset -q --hard built && git clean -fdq", root, env)
    for sidecar in ("mlflow.db-journal", "mlflow.db-wal", "mlflow.db-shm"):
        (root / sidecar).unlink(missing_ok=True)
    shutil.copyfile(root.parent / "mlflow.db.built", root / "mlflow.db")
    _run("dvc checkout -f -q", root, env)
    return built


def test_every_stage_wrote_its_outputs(repo):
    root, _, out = repo
    for stage in ("expert", "demos", "maniskill", "segment", "dynamics", "control", "bc", "bco", "gail", "gp_il",
                  "evaluate", "validate", "fresh", "videos", "ablate", "skill_eval", "curves", "sweep"):
        assert f"[{stage}:peg_insertion] wrote" in out
        assert (root / "metrics" / "peg_insertion" / f"{stage}.json").exists()
    assert (root / "artifacts/peg_insertion/demos/trajectory.h5").exists()
    # the baselines are one matrix stage (task x baseline.methods), their models under methods/
    for m in ("bc", "bco", "gail"):
        assert f"Running stage 'baseline@peg_insertion-{m}'" in out
    assert {d.name for d in (root / "artifacts/peg_insertion/methods").iterdir()} == {"bc", "bco", "gail", "gp_il"}
    # the demos as a ManiSkill trajectory file that ManiSkill's replay tool replays
    ms = json.loads((root / "metrics/peg_insertion/maniskill.json").read_text())
    assert (ms["reproduced_bit_for_bit"] == 1.0 and ms["replay_env_states_success"] == 1.0
            and ms["replay_env_states_episodes"] == 1)
    assert (root / "artifacts/peg_insertion/control/control_node.pt").exists()
    assert list((root / "artifacts/peg_insertion/evaluate").glob("rollout_split0_seed*.mp4"))
    # every method on film: its first success and first failure of the evaluate stage, where it had each
    vids = json.loads((root / "metrics/peg_insertion/videos.json").read_text())
    import pandas as pd

    evaluated = pd.read_csv(root / "metrics/peg_insertion/evaluate_episodes.csv")
    for m in ("node_il", "bc", "gail", "bco", "gp_il"):
        had = {"success" if s else "failure" for s in evaluated[evaluated.method == m].success >= 0.5}
        assert set(vids[m]) == had, (m, vids[m], had)
        for rec in vids[m].values():
            assert (root / "artifacts/peg_insertion/videos" / rec["video"]).stat().st_size > 0
            assert rec["video"].startswith(f"{m}_{'success' if rec['filmed_success'] else 'failure'}_")
    assert vids["videos"] == sum(len(vids[m]) for m in ("node_il", "bc", "gail", "bco", "gp_il"))
    assert (root / "reports/videos_peg_insertion.png").exists()
    ev = json.loads((root / "metrics/peg_insertion/evaluate.json").read_text())["node_il"]
    assert ev["n_splits"] == 2 and ev["episodes_per_split"] == 2 and 0 <= ev["success_rate_mean"] <= 1
    every = json.loads((root / "metrics/peg_insertion/evaluate.json").read_text())
    assert {"node_il", "bc", "gail", "bco", "gp_il"} <= set(every)
    # every episode has an outcome label, and the labels add up to the episodes evaluated
    assert sum(v for k, v in ev.items() if k.startswith("outcome_")) == ev["n_splits"] * ev["episodes_per_split"]
    se = json.loads((root / "metrics/peg_insertion/skill_eval.json").read_text())
    assert se["skills"] == ["reach", "grasp", "reach_target", "insert"] and 0 <= se["node_il"]["skill3_success"] <= 1
    ab = json.loads((root / "metrics/peg_insertion/ablate.json").read_text())
    assert set(ab) == {"w/o Dynamic-NODE", "noise_sigma=0.2"}
    t2 = (root / "reports/table2_success.md").read_text()
    assert "NODE-IL (ours)" in t2 and "0.88 ± 0.02" in t2
    # every evaluated policy is a registered MLflow model that acts as the policy does
    reg = json.loads((root / "registry/peg_insertion.json").read_text())
    assert set(reg) == set(every) and all(set(v) == {"0", "1"} for v in reg.values())
    assert all(m["roundtrip_max_abs_diff"] == 0.0 and m["alias"].endswith(f"@split{k}")
               and m["artifact_path"] == "policy"
               for v in reg.values() for k, m in v.items())
    sw = json.loads((root / "metrics/peg_insertion/sweep.json").read_text())
    # every swept method, and NODE-IL w/o Dynamic-NODE (sweep.without_dynamics) on the same subsets
    assert sw["full_train"] == 2 and set(sw["points"]) == {"node_il", "bc", "gail", "bco", "gp_il",
                                                           "node_il_wo_dynamics"}
    assert sw["points"]["node_il_wo_dynamics"]["1"]["n_splits"] == 1
    assert sw["points"]["node_il"]["1"]["n_train"] == 1
    assert sw["points"]["node_il"]["1"]["n_splits"] == 1 and sw["points"]["node_il"]["1"]["episodes_per_split"] == 1
    # the baselines' learning curves: every method, every factor, with its budget (the x-axis)
    cv = json.loads((root / "metrics/peg_insertion/curves.json").read_text())
    assert set(cv["methods"]) == {"bc", "bco", "gail", "gp_il"} and cv["episodes"] == 1
    assert [q["budget"] for q in cv["methods"]["bc"]["points"]] == [20, 40]  # smoke: bc 20 iterations x [1, 2]
    assert all(isinstance(r["budget_limited"], bool) for r in cv["methods"].values())

    rows = pd.read_csv(root / "metrics/peg_insertion/curves.csv")
    assert len(rows) == 8 and {"method", "factor", "budget", "success_rate", "objective"} <= set(rows.columns)
    assert "budget-limited" in t2
    for f in ("README.md", "table3_translation_error.csv", "fig_curves.png", "table5_ablation.csv", "fig3_tasks.png",
              "fig4_errors.png", "fig5_data_efficiency.png", "fig5_data_efficiency.md", "fig6_noise.png",
              "table4_dynamics.md", "failures.md", "skills.md"):
        assert (root / "reports" / f).exists(), f
    assert "profile `smoke`" in (root / "reports/README.md").read_text()
    summary = json.loads((root / "summary.json").read_text())  # dvc exp show's short columns
    assert summary == {"peg": {m: round(every[m]["success_rate_mean"], 4) for m in every}}
    # no temporary leftovers from the atomic writes
    assert not [p for p in root.rglob(".*.tmp")]


def test_forced_rerun_leaves_every_tracked_file_byte_identical(repo):
    """`dvc repro -f` reruns every stage on the same inputs: `git status` stays clean (timings went
    to timings/, run ids and model versions to MLflow), and the timings are there. A clean status
    means every metrics file (evaluate's included) is byte-identical and so is dvc.lock, i.e. every
    stage's outputs hash the same: the expert's output holds no timings, so rerunning it alone
    invalidates nothing downstream."""
    from nodeil.pipeline.timings import is_timing

    root, env, _ = repo
    ev = json.loads((root / "metrics/peg_insertion/evaluate.json").read_text())
    assert not any(is_timing(k) for k in ev) and not any(is_timing(k) for k in ev["node_il"])
    assert "plan_ms" not in (root / "metrics/peg_insertion/evaluate_episodes.csv").read_text().split("\n", 1)[0]
    timing = json.loads((root / "timings/peg_insertion/evaluate.json").read_text())
    assert timing["wall_seconds"] > 0 and timing["node_il"]["plan_ms_mean"] > 0
    assert "plan_ms" in (root / "timings/peg_insertion/evaluate_episodes.csv").read_text().split("\n", 1)[0]
    out = _run("dvc repro -f", root, env)
    assert out.count("Running stage") >= 16, out[-2000:]
    status = _run("git status --porcelain", root, env)
    assert status == "", f"tracked files changed on a forced rerun:\n{status}\n" + _run("git diff --stat", root, env)
    _run("python -m nodeil.pipeline.timings", root, env)
    assert re.search(r"\|\s*peg_insertion\s*\|\s*evaluate\s*\|", (root / "timings/README.md").read_text())


def test_mlflow_has_a_run_per_stage_and_finds_evaluate_runs_by_tag(repo):
    import mlflow

    root, env, _ = repo
    client = mlflow.tracking.MlflowClient(env["MLFLOW_TRACKING_URI"])
    exp = client.get_experiment_by_name("nodeil")
    runs = client.search_runs([exp.experiment_id], max_results=1000)
    names = {r.info.run_name for r in runs}
    for stage in ("expert", "demos", "segment", "dynamics", "control"):
        assert f"peg_insertion__{stage}" in names
    assert {"peg_insertion__evaluate__node_il__split0", "peg_insertion__evaluate__node_il__split1",
            "all__report"} <= names
    split0 = client.search_runs([exp.experiment_id], "tags.stage = 'evaluate' and tags.split = '0'")
    # (sets: an MLflow store may hold runs of the same names from reruns)
    assert sorted({r.info.run_name for r in split0}) == [f"peg_insertion__evaluate__{m}__split0"
                                                         for m in ("bc", "bco", "gail", "gp_il", "node_il")]
    split0 = client.search_runs([exp.experiment_id], "tags.stage = 'evaluate' and tags.split = '0' and "
                                "tags.method = 'node_il'")
    assert {r.info.run_name for r in split0} == {"peg_insertion__evaluate__node_il__split0"}
    r = split0[0]
    assert {"git_commit", "git_dirty", "params_hash", "dvc_stage"} <= set(r.data.tags)
    assert r.data.tags["mlflow.source.git.commit"] == r.data.tags["git_commit"]  # where MLflow's UI shows it
    assert "success_rate" in r.data.metrics and "evaluate.workers" in r.data.params
    dyn = next(x for x in runs if x.info.run_name == "peg_insertion__dynamics")
    assert len(client.get_metric_history(dyn.info.run_id, "dynamics_val_loss")) >= 2  # a curve, not a point
    cv = next(x for x in runs if x.info.run_name == "peg_insertion__curves__bc")
    assert [m.step for m in client.get_metric_history(cv.info.run_id, "val_success_rate")] == [20, 40]
    assert "loss.png" in [a.path for a in client.list_artifacts(dyn.info.run_id)]


def test_second_repro_does_nothing_and_control_edit_reruns_only_downstream(repo):
    root, env, _ = repo
    out = _run("dvc repro", root, env)
    assert "Running stage" not in out
    params = (root / "params.yaml").read_text()
    (root / "params.yaml").write_text(params.replace("first_state_weight: 100.0", "first_state_weight: 50.0"))
    try:
        status = _run("dvc status", root, env)
        assert "control@peg_insertion:" in status and "dynamics@peg_insertion:" not in status, status
        out = _run("dvc repro", root, env)
        ran = {line.split("'")[1] for line in out.splitlines() if line.startswith("Running stage")}
        # every stage that reads the control section (GP-IL trains its Control-NODE with it, the sweep
        # retrains NODE-IL) or the control checkpoint (register logs it as an MLflow model), and nothing
        # upstream or beside it (dynamics, bc, ...); videos films the policies evaluate tested
        assert ran == {"params_check", "control@peg_insertion", "gp_il@peg_insertion", "evaluate@peg_insertion",
                       "validate@peg_insertion", "fresh@peg_insertion", "ladder@peg_insertion", "ablate@peg_insertion",
                       "skill_eval@peg_insertion", "curves@peg_insertion", "sweep@peg_insertion",
                       "register@peg_insertion", "videos@peg_insertion", "report"}, out
    finally:
        (root / "params.yaml").write_text(params)
        back = _run("dvc repro", root, env)
    # back to the original params: every stage that reran comes back from DVC's run cache without
    # running, but register and report, the two with a plain uncached output (dvc.yaml's header)
    reran = {line.split("'")[1] for line in back.splitlines() if line.startswith("Running stage")}
    # ... and params_check, whose persistent output keeps it out of DVC's run cache (it takes seconds)
    assert reran - {"params_check"} == {"register@peg_insertion", "report"}, back
    assert "Stage 'evaluate@peg_insertion' is cached" in back and "Stage 'videos@peg_insertion' is cached" in back, back


def test_a_misspelt_key_stops_repro_before_any_output_is_deleted(repo):
    """DVC deletes a stage's outputs before its command runs: with the check inside the stage, a
    misspelt key failed cleanly but left metrics/<task>/expert.json deleted. params_check runs first."""
    root, env, _ = repo
    params = (root / "params.yaml").read_text()
    (root / "params.yaml").write_text(params.replace("check_episodes: 1", "check_episode: 1", 1))
    try:
        r = subprocess.run("dvc repro", cwd=root, env=env, shell=True, capture_output=True, text=True)
        lanes = subprocess.run([sys.executable, "-m", "nodeil.pipeline.lanes"], cwd=root, env=env, capture_output=True,
                               text=True)
    finally:
        (root / "params.yaml").write_text(params)
    assert r.returncode != 0 and "expert.'check_episode'" in r.stdout + r.stderr, r.stdout[-2000:] + r.stderr[-2000:]
    assert lanes.returncode == 2 and "expert.'check_episode'" in lanes.stderr, lanes.stderr[-2000:]
    assert "Running stage 'expert" not in r.stdout
    assert _run("git status --porcelain", root, env) == ""
    assert (root / "metrics/peg_insertion/expert.json").exists()
    # the failed check left its output in place (persist): nothing is out of date but the check itself
    status = _run("dvc status", root, env)
    assert "@peg_insertion" not in status, status


def test_adding_a_task_reruns_only_that_tasks_stages(repo):
    """base.tasks += one task: dvc status lists that task's stages (and the report, which covers
    every task) and no stage of the task already there."""
    root, env, _ = repo
    params = (root / "params.yaml").read_text()
    assert "tasks: [peg_insertion]" in params
    (root / "params.yaml").write_text(params.replace("tasks: [peg_insertion]", "tasks: [peg_insertion, excavating]", 1))
    try:
        status = _run("dvc status", root, env)
    finally:
        (root / "params.yaml").write_text(params)
    assert "@peg_insertion" not in status, status
    assert "expert@excavating" in status and "evaluate@excavating" in status, status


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
