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
