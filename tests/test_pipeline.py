"""The whole DAG on the smoke profile in a scratch copy of the repo: every stage runs and writes
what it declares, MLflow holds the runs, reruns are no-ops and deterministic, and editing a
control param invalidates exactly control and what follows it. Faults, the experiment queue, the
cluster and a new method: tests/test_pipeline_faults.py (its own built DAG, on the other pytest worker)."""

import json
import re
import subprocess
import sys

import pytest
from smoke_dag import run as _run

pytestmark = pytest.mark.pipeline  # pytest -m "not pipeline" runs everything else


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
