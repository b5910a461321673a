"""The report's figures draw what they should: their data, checked against hand-built inputs."""

import math

import pandas as pd

from nodeil.report.figures import (
    FIG4_FLOOR,
    fig4_data,
    fig4_errors,
    fig5_data,
    fig5_data_efficiency,
    fig5_table,
    fig6_data,
    fig6_noise,
)
from nodeil.report.intervals import wilson_interval
from nodeil.report.tables import METHOD_LABELS, dynamics_by_demos_sentence, paper_tables


def test_figure4_is_the_papers_three_high_precision_tasks():
    from nodeil.tasks import get_task, task_names

    # the report passes these (stages/report.py: hp); the paper's Figure 4 shows exactly these three
    assert sorted(t for t in task_names() if get_task(t).high_precision) == ["beaker_filling", "kits_assembling",
                                                                             "peg_insertion"]


def test_figure4_data_orders_methods_clips_zeros_and_draws(tmp_path):
    episodes = {"peg_insertion": pd.DataFrame({"method": ["gail", "node_il", "node_il", "toy"],
                                               "translation_error_m": [0.2, 0.0, 0.01, 0.5],
                                               "rotation_error_deg": [30.0, 1.0, 2.0, 90.0]})}
    d = fig4_data(episodes, METHOD_LABELS)
    t = d[d.quantity == "translation_error_m"]
    # METHOD_LABELS order (bc, gail, bco, gp_il, node_il), then unknown methods sorted
    assert list(dict.fromkeys(t.method)) == ["gail", "node_il", "toy"]
    assert list(t.label) == ["GAIL", "NODE-IL", "NODE-IL", "toy"]
    assert list(t.value) == [0.2, FIG4_FLOOR, 0.01, 0.5]  # 0 drawn at the floor of the log axis
    assert len(d[d.quantity == "rotation_error_deg"]) == 4
    fig4_errors(episodes, tmp_path / "f4.png", {"peg_insertion": "Peg Insertion"}, METHOD_LABELS)
    assert (tmp_path / "f4.png").stat().st_size > 1000


def _point(mean, std=0.0):
    return {"success_rate_mean": mean, "success_rate_std": std}


def test_figure5_data_has_sweep_full_train_and_paper_points(tmp_path):
    metrics = {"peg_insertion": {"sweep": {"full_train": 60, "points": {"node_il": {"5": _point(0.25, 0.1)},
                                                                        "bc": {"5": _point(0.0)}}},
                                 "evaluate": {"node_il": _point(0.9, 0.05), "bc": _point(0.1)}}}
    paper = paper_tables()["table2_success"]
    d = fig5_data(metrics, ["peg_insertion"], METHOD_LABELS, paper)
    node = d[d.method == "node_il"].set_index("source")
    assert node.loc["sweep", "n_train"] == 5 and node.loc["sweep", "success"] == 0.25
    assert node.loc["evaluate", "n_train"] == 60 and node.loc["evaluate", "success"] == 0.9
    assert node.loc["paper", "n_train"] == 60 and node.loc["paper", "success"] == paper["NODE-IL"]["peg_insertion"][0]
    assert d[(d.method == "bc") & (d.source == "paper")].success.tolist() == [paper["BC"]["peg_insertion"][0]]
    fig5_data_efficiency(metrics, ["peg_insertion"], {}, tmp_path / "f5.png", METHOD_LABELS, paper)
    assert (tmp_path / "f5.png").stat().st_size > 1000


def test_figure6_data_has_no_stray_point_and_the_papers_curves(tmp_path):
    ablate = {"peg_insertion": {"noise_sigma=0.1": {"noise_sigma": 0.1, **_point(0.8, 0.1)},
                                "noise_sigma=0.2": {"noise_sigma": 0.2, **_point(0.6, 0.1)},
                                "w/o Dynamic-NODE": _point(0.7)},
              "beaker_filling": {}}  # evaluated, not ablated: no curve at all
    base = {"peg_insertion": _point(0.93, 0.05), "beaker_filling": _point(0.93, 0.05)}
    paper = paper_tables()["table5_ablation"]
    d = fig6_data(ablate, base, paper)
    assert set(d.task) == {"peg_insertion"}
    ours = d[d.source == "ours"]
    assert list(zip(ours.sigma, ours.success)) == [(0.0, 0.93), (0.1, 0.8), (0.2, 0.6)]
    theirs = d[d.source == "paper"]
    assert list(theirs.sigma) == [0.0, 0.1, 0.2]
    assert list(theirs.success) == [paper["NODE-IL"]["peg_insertion"]["R_S"][0],
                                    paper["noise sigma=0.1"]["peg_insertion"]["R_S"][0],
                                    paper["noise sigma=0.2"]["peg_insertion"]["R_S"][0]]
    assert all(math.isnan(s) for s in theirs["std"])
    fig6_noise(ablate, base, paper, tmp_path / "f6.png")
    assert (tmp_path / "f6.png").stat().st_size > 1000


def _counted(mean, n_splits, per_split):
    return {**_point(mean), "n_splits": n_splits, "episodes_per_split": per_split}


def test_figure5_points_carry_wilson_intervals_and_the_without_dynamics_curve(tmp_path):
    """Each point's k of n episodes and its Wilson interval; NODE-IL w/o Dynamic-NODE's full-train point
    is the ablate stage's variant (not evaluate's), and the table and the sentence say what the data say."""
    metrics = {"peg_insertion": {
        "sweep": {"full_train": 60, "points": {"node_il": {"10": _counted(0.5, 2, 10)},
                                               "node_il_wo_dynamics": {"10": _counted(0.25, 2, 10)}}},
        "evaluate": {"node_il": _counted(0.9, 3, 10)},
        "ablate": {"w/o Dynamic-NODE": _counted(0.8, 2, 5)}}}
    d = fig5_data(metrics, ["peg_insertion"], METHOD_LABELS, {})
    node = d[d.method == "node_il"].set_index("source")
    assert (node.loc["sweep", "k"], node.loc["sweep", "n"]) == (10, 20)
    assert (node.loc["sweep", "lo"], node.loc["sweep", "hi"]) == wilson_interval(10, 20)
    assert (node.loc["evaluate", "k"], node.loc["evaluate", "n"]) == (27, 30)
    wo = d[d.method == "node_il_wo_dynamics"].set_index("source")
    assert (wo.loc["sweep", "k"], wo.loc["sweep", "n"]) == (5, 20)
    assert (wo.loc["evaluate", "n_train"], wo.loc["evaluate", "k"], wo.loc["evaluate", "n"]) == (60, 8, 10)
    table = fig5_table(d, {"peg_insertion": "Peg"}, METHOD_LABELS).set_index(["Method", "train demos"])
    lo, hi = wilson_interval(5, 20)
    assert table.loc[("NODE-IL w/o Dynamic-NODE", 10), "Peg"] == f"0.25 [{lo:.2f}, {hi:.2f}] n=20"
    # 5/20 [0.11, 0.47] against 10/20 [0.30, 0.70]: the intervals overlap, so "tied"; 8/10 against 27/30 too
    sentence = dynamics_by_demos_sentence(d)
    assert "at 10 train demos (1 task(s)) w/o Dynamic-NODE 0.25" in sentence and "tied with NODE-IL's 0.50" in sentence
    assert "at 60 train demos" not in sentence  # the full-train points are on different episodes: not compared
    # without the variant the sentence says it was not run (never a comparison out of nothing)
    assert "no NODE-IL w/o Dynamic-NODE point" in dynamics_by_demos_sentence(d[d.method == "node_il"])
    fig5_data_efficiency(metrics, ["peg_insertion"], {}, tmp_path / "f5.png", METHOD_LABELS, {})
    assert (tmp_path / "f5.png").stat().st_size > 1000


def test_figure5_table_says_not_run_where_a_task_lacks_a_point():
    """w/o Dynamic-NODE's full-train point comes from the ablate stage, which runs on some tasks only."""
    sweep = {"full_train": 60, "points": {"node_il_wo_dynamics": {"5": _counted(0.5, 1, 4)}}}
    metrics = {"peg_insertion": {"sweep": sweep, "ablate": {"w/o Dynamic-NODE": _counted(1.0, 2, 5)}},
               "hanging": {"sweep": sweep}}
    d = fig5_data(metrics, ["peg_insertion", "hanging"], METHOD_LABELS, {})
    table = fig5_table(d, {"peg_insertion": "Peg", "hanging": "Hanging"},
                       METHOD_LABELS).set_index(["Method", "train demos"])
    assert table.loc[("NODE-IL w/o Dynamic-NODE", 60), "Hanging"] == "not run"
    assert table.loc[("NODE-IL w/o Dynamic-NODE", 60), "Peg"].startswith("1.00 [")


def test_the_dynamics_sentence_names_a_task_that_goes_against_the_pool():
    """Pooled over two tasks the variants can tie while one task has w/o Dynamic-NODE clearly above: the
    sentence says so task by task (counted by hand: 20/20 against 5/20 is apart, 10/20 against 11/20 not)."""
    rows = [("kits_assembling", "node_il", 10, 5), ("kits_assembling", "node_il_wo_dynamics", 10, 20),
            ("peg_insertion", "node_il", 10, 11), ("peg_insertion", "node_il_wo_dynamics", 10, 10)]
    d = pd.DataFrame([{"task": t, "method": m, "source": "sweep", "n_train": n, "k": k, "n": 20}
                      for t, m, n, k in rows])
    sentence = dynamics_by_demos_sentence(d)
    assert ("Task by task (intervals apart): Kits Assembling: w/o Dynamic-NODE above NODE-IL at 10 train demos; "
            "tied at every point on Peg Insertion.") in sentence
    assert "Task by task" not in dynamics_by_demos_sentence(d[d.task == "peg_insertion"])  # one task: the pool is it
