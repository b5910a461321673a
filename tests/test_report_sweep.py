"""Sweep subsets, episode-record extras and the report's ranking comparison, on constructed inputs."""

import numpy as np

from nodeil.data.segment import make_splits
from nodeil.evaluate.rollout import EpisodeRecord, aggregate
from nodeil.evaluate.run import summarize
from nodeil.experiments.sweep import points, subsample_train
from nodeil.report.tables import ranking_notes


def test_sweep_subsets_are_nested_seeded_and_keep_val_and_test():
    splits = make_splits(40, 3, 0.7, 0.15, seed=0)
    small, large = subsample_train(splits, 5, 2, seed=0), subsample_train(splits, 12, 2, seed=0)
    assert len(small) == len(large) == 2
    for few, more, orig in zip(small, large, splits):
        assert len(few["train"]) == 5 and len(more["train"]) == 12
        assert set(few["train"]) <= set(more["train"]) <= set(orig["train"])
        assert few["test"] == orig["test"] and few["val"] == orig["val"]
    assert subsample_train(splits, 5, 2, seed=0) == small
    assert subsample_train(splits, 5, 2, seed=1) != small
    assert points([5, 12, 30, 5], full_train=24) == [5, 12]


def _rec(success, extra):
    return EpisodeRecord(seed=1, success=success, translation_error_m=0.1, rotation_error_deg=2.0, length=10,
                         final_skill=1, plan_ms=1.0, extra=extra)


def test_episode_record_extras_round_trip_and_aggregate():
    r = _rec(1.0, {"lifted_particles": 7.0})
    d = r.to_dict()
    assert d["extra_lifted_particles"] == 7.0 and "extra" not in d
    assert EpisodeRecord.from_dict(d) == r
    agg = aggregate([r, _rec(0.0, {"lifted_particles": 3.0})])
    assert agg["success_rate"] == 0.5 and agg["extra_lifted_particles"] == 5.0
    s = summarize({0: [r], 1: [_rec(0.0, {"lifted_particles": 3.0})]})
    assert s["extra_lifted_particles_mean"] == 5.0 and s["extra_lifted_particles_std"] == 2.0
    assert np.isclose(s["success_rate_std"], 0.5)


def test_ranking_notes_name_only_tasks_where_the_order_differs():
    """Without per-episode records (hand-built metrics) a method is a point at its mean."""
    ev = {"node_il": {"success_rate_mean": 0.1}, "gp_il": {"success_rate_mean": 0.5}}
    same = {"node_il": {"success_rate_mean": 0.9}, "gp_il": {"success_rate_mean": 0.5}}
    notes = ranking_notes({"peg_insertion": {"evaluate": ev}, "kits_assembling": {"evaluate": same}},
                          ["peg_insertion", "kits_assembling"])
    assert notes == ["Peg Insertion: ours GP-IL 0.50, NODE-IL 0.10; paper NODE-IL 0.88 > GP-IL 0.47. Reversed (our "
                     "intervals apart, the paper's order the other way): GP-IL > NODE-IL."]


class _HoldPolicy:
    """Commands the TCP pose the episode started at (a policy that holds still)."""

    def __init__(self, task, u):
        self.task, self.u = task, u

    def act(self, x, skill):
        return self.u

    def plan(self, x, skill):
        return self.u[None]

    def state_std(self, skill):
        return np.ones(self.task.state_dim)


def test_a_diverged_simulation_ends_the_episode_as_a_flagged_failure(peg):
    """Real Peg Insertion env; from step 5 on the state read-out reports a blown-up simulation
    (what Hanging once produced: 1e6 m, then NaN). The rollout must stop there, report a failure
    with the errors of the last sane state, and flag it, instead of sending NaN to the controller."""
    from nodeil.evaluate.rollout import RolloutOptions, rollout

    env = peg.make_env("pd_ee_pose", 50)
    try:
        env.reset(seed=3)
        policy = _HoldPolicy(peg, peg.tcp_action_from_state(peg.state(env), 1.0))
        calls = {"n": 0}
        real_state = peg.state

        def exploding_state(e):
            calls["n"] += 1
            x = real_state(e)
            return x * 1e6 if calls["n"] >= 5 else x

        opts = RolloutOptions(max_steps=20, settle_tol=2e-4, threshold=0.02)
        sane = rollout(peg, env, policy, 3, opts)
        assert "sim_diverged" not in sane.extra and sane.length == 20
        peg.state = exploding_state  # type: ignore[method-assign]
        try:
            rec = rollout(peg, env, policy, 3, opts)
        finally:
            del peg.state
        assert rec.success == 0.0 and rec.extra["sim_diverged"] == 1.0 and rec.length == 5
        assert np.isfinite(rec.translation_error_m) and rec.translation_error_m < 1.0
        assert aggregate([sane, rec])["extra_sim_diverged"] == 0.5
    finally:
        env.close()


def test_the_summary_holds_each_tasks_table2_success_under_short_names():
    from nodeil.report.tables import summary_metrics

    metrics = {"peg_insertion": {"evaluate": {"node_il": {"success_rate_mean": 0.93333333},
                                              "bc": {"success_rate_mean": 0.0},
                                              "wall_seconds": 12.0}},
               "kits_assembling": {}}
    assert summary_metrics(metrics, ["peg_insertion", "kits_assembling"]) == {
        "peg": {"node_il": 0.9333, "bc": 0.0}, "kits": {}}


def _summary(k: int, n_splits: int, per_split: int) -> dict:
    return {"success_rate_mean": k / (n_splits * per_split), "success_rate_std": 0.0, "n_splits": n_splits,
            "episodes_per_split": per_split}


def _run_dir(d, files: dict, episodes: dict, wall: str) -> None:
    """A reproduce.sh run on disk: ``d``/metrics/ with JSON ``files`` and episode CSVs, and its wall_time.txt."""
    import json

    import pandas as pd

    (d / "metrics").mkdir(parents=True)
    for stem, data in files.items():
        (d / "metrics" / f"{stem}.json").write_text(json.dumps(data))
    for stem, rows in episodes.items():
        pd.DataFrame(rows).to_csv(d / "metrics" / f"{stem}.csv", index=False)
    (d / "wall_time.txt").write_text(wall + "\n")


def test_reproduction_figure5_joins_the_sweep_piece_and_the_whole_run_on_the_same_test_episodes(tmp_path):
    """The oracle: counted by hand. Two splits of 10 test episodes; at 10 demos NODE-IL 5/20, w/o the
    Dynamic-NODE 15/20; at the full train set (30) the whole run's evaluate 18/20 and ablate 16/20."""
    import pandas as pd

    from nodeil.report.reproduction import merged_sweep, write

    tests = [(k, 100 * k + i) for k in (0, 1) for i in range(10)]
    sweep_rows = [{"method": m, "n_train": 10, "split": k, "seed": s, "success": 0.0} for m in ("node_il", "bc")
                  for k, s in tests]
    task = tmp_path / "peg_insertion"
    _run_dir(task / "sweep", {"sweep": {"full_train": 30, "points": {
        "node_il": {"10": _summary(5, 2, 10)}, "node_il_wo_dynamics": {"10": _summary(15, 2, 10)},
        "bc": {"10": _summary(0, 2, 10)}}}}, {"sweep_episodes": sweep_rows}, "sweep piece, code of commit aaa")
    _run_dir(task, {"evaluate": {"node_il": _summary(18, 2, 10), "bc": _summary(2, 2, 10)},
                    "ablate": {"w/o Dynamic-NODE": _summary(16, 2, 10)}},
             {"evaluate_episodes": [{"method": "node_il", "split": k, "seed": s, "success": 1.0} for k, s in tests],
              "validate_episodes": [{"method": "node_il", "split": 0, "seed": 7, "success": 1.0}]},
             "whole run, code of commit bbb")
    metrics, notes = merged_sweep(task)
    assert set(metrics) == {"sweep", "evaluate", "ablate"}
    assert "commit aaa" in notes[0] and "commit bbb" in notes[1]
    md = write(tmp_path)
    table = pd.read_csv(tmp_path / "fig5_data_efficiency.csv")
    cell = dict(zip(zip(table["Method"], table["train demos"]), table["Peg Insertion"]))
    assert cell["NODE-IL", 10].startswith("0.25 [") and cell["NODE-IL", 10].endswith("n=20")
    assert cell["NODE-IL", 30].startswith("0.90 [") and cell["BC", 30].startswith("0.10 [")
    assert cell["NODE-IL w/o Dynamic-NODE", 10].startswith("0.75 [")
    assert cell["NODE-IL w/o Dynamic-NODE", 30].startswith("0.80 [")
    assert "at 10 train demos (1 task(s)) w/o Dynamic-NODE 0.75 [" in md and "(15/20) is above NODE-IL's 0.25" in md
    assert (tmp_path / "fig5_data_efficiency.png").stat().st_size > 0

    # a whole run on other test episodes (another machine's demos, older splits): its point is not drawn
    other = pd.DataFrame([{"method": "node_il", "split": k, "seed": s + 1, "success": 1.0} for k, s in tests])
    other.to_csv(task / "metrics" / "evaluate_episodes.csv", index=False)
    metrics, notes = merged_sweep(task)
    assert set(metrics) == {"sweep"} and "other test episodes" in notes[1]
    # a whole run older than the validate stage (its baselines saw the state alone): not drawn either
    (task / "metrics" / "validate_episodes.csv").unlink()
    metrics, notes = merged_sweep(task)
    assert set(metrics) == {"sweep"} and "predates the validate stage" in notes[1]
    assert merged_sweep(tmp_path / "hanging") == ({}, [])


def test_a_tasks_sweep_split_over_sessions_merges_its_pieces_and_a_rerun_point_counts_from_the_later_piece(tmp_path):
    """The oracle: counted by hand. sweep/ holds 10 demos (NODE-IL 5/20), sweep-b/ 20 demos (12/20) and a
    rerun of NODE-IL at 10 (8/20): the merged sweep has 10 -> 8/20 and 20 -> 12/20 and BC's 10 from
    sweep/; a piece on another full train set or other test episodes is refused by name."""
    import json

    import pandas as pd
    import pytest

    from nodeil.report.reproduction import merged_sweep

    tests = [(k, 100 * k + i) for k in (0, 1) for i in range(10)]

    def rows(method, n, wins):
        return [{"method": method, "n_train": n, "split": k, "seed": s, "success": float(i < wins)}
                for i, (k, s) in enumerate(tests)]

    task = tmp_path / "hanging"
    _run_dir(task / "sweep", {"sweep": {"full_train": 30, "points": {
        "node_il": {"10": _summary(5, 2, 10)}, "bc": {"10": _summary(1, 2, 10)}}}},
        {"sweep_episodes": rows("node_il", 10, 5) + rows("bc", 10, 1)}, "sweep piece, code of commit aaa")
    _run_dir(task / "sweep-b", {"sweep": {"full_train": 30, "points": {
        "node_il": {"20": _summary(12, 2, 10), "10": _summary(8, 2, 10)}}}},
        {"sweep_episodes": rows("node_il", 20, 12) + rows("node_il", 10, 8)}, "sweep piece b, code of commit ccc")
    metrics, notes = merged_sweep(task)
    points = metrics["sweep"]["points"]
    assert list(points["node_il"]) == ["10", "20"]
    assert points["node_il"]["10"]["success_rate_mean"] == 8 / 20
    assert points["node_il"]["20"]["success_rate_mean"] == 12 / 20
    assert points["bc"]["10"]["success_rate_mean"] == 1 / 20
    assert "at 10 train demos, sweep piece, code of commit aaa" in notes[0]
    assert "at 10, 20 train demos, sweep piece b, code of commit ccc" in notes[1]
    assert "No whole run" in notes[2]

    (task / "sweep-c" / "metrics").mkdir(parents=True)
    (task / "sweep-c" / "metrics" / "sweep.json").write_text(json.dumps({"full_train": 60, "points": {}}))
    with pytest.raises(ValueError, match="sweep-c: its full train set is 60 demos"):
        merged_sweep(task)
    (task / "sweep-c" / "metrics" / "sweep.json").write_text(json.dumps({"full_train": 30, "points": {}}))
    shifted = [{**r, "seed": r["seed"] + 1} for r in rows("node_il", 30, 20)]
    pd.DataFrame(shifted).to_csv(task / "sweep-c" / "metrics" / "sweep_episodes.csv", index=False)
    with pytest.raises(ValueError, match="sweep-c: it rolled out other test episodes"):
        merged_sweep(task)


def test_a_sweep_piece_writes_figure5_from_its_own_points(tmp_path):
    import json

    import pandas as pd

    from nodeil.report.piece import write_piece

    (tmp_path / "metrics" / "peg_insertion").mkdir(parents=True)
    (tmp_path / "metrics" / "peg_insertion" / "sweep.json").write_text(json.dumps({"full_train": 30, "points": {
        "node_il": {"10": _summary(5, 2, 10), "20": _summary(12, 2, 10)}}}))
    written = write_piece("peg_insertion", "sweep", tmp_path / "out", tmp_path / "metrics")
    assert [p.name for p in written] == ["fig5_data_efficiency.md", "fig5_data_efficiency.csv",
                                         "fig5_data_efficiency.png"]
    table = pd.read_csv(tmp_path / "out" / "fig5_data_efficiency.csv")
    assert list(table["train demos"]) == [10, 20] and table["Peg Insertion"][1].startswith("0.60 [")
