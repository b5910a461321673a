"""The departure ladder's table and the report's sentence on the Dynamic-NODE claim, from
hand-built per-episode records (the oracle: counted by hand)."""

from __future__ import annotations

import pandas as pd
import pytest

from nodeil.report.tables import dynamics_claim, ladder_rows, ladder_successes


def _metrics(default_k: int, without_k: int, n: int = 20) -> dict:
    seeds = {"0": list(range(n // 2)), "1": list(range(n // 2))}
    val = pd.DataFrame([{"method": "node_il", "split": int(k), "seed": s,
                         "success": float(i + int(k) * n // 2 < default_k)}
                        for k, ss in seeds.items() for i, s in enumerate(ss)])
    val = pd.concat([val, val.assign(method="bc")])  # another method's rows are not the default's
    lad = pd.DataFrame([{"rung": "without_dynamics", "split": int(k), "seed": s,
                         "success": float(i + int(k) * n // 2 < without_k)} for k, ss in seeds.items()
                        for i, s in enumerate(ss)])
    return {"peg_insertion": {"validate_episodes": val, "ladder_episodes": lad,
                              "ladder": {"seeds": seeds, "without_dynamics": {"changes": {"dynamics": "none"}},
                                         "not_run": {"dopri5 + adjoint": "too slow"}}}}


def test_ladder_counts_the_default_on_the_ladders_own_seeds():
    s = ladder_successes(_metrics(18, 20), "peg_insertion")
    assert (s["default"].k, s["default"].n, s["without_dynamics"].k, s["without_dynamics"].n) == (18, 20, 20, 20)
    rows = ladder_rows(_metrics(18, 20), ["peg_insertion"])
    # solver_paper, run on no task for its cost, keeps a row of "not run" (COSTLY_RUNGS); other unrun rungs: note only
    assert list(rows.iloc[:, 0]) == ["default", "without_dynamics", "solver_paper"]
    assert rows.iloc[2, 1] == "not run"
    assert rows.iloc[0, 1].startswith("0.90 [") and rows.iloc[1, 1].endswith("n=20")  # tied: no arrow
    assert "↓" in ladder_rows(_metrics(20, 5), ["peg_insertion"]).iloc[1, 1]


@pytest.mark.parametrize("default_k, without_k, verdict", [
    (19, 20, "is not borne out here"),   # 0.95 against 1.00: tied
    (20, 4, "holds here"),               # without the Dynamic-NODE far below
    (4, 20, "is contradicted here"),     # without it far above
])
def test_dynamics_claim_says_which_way_it_went(default_k, without_k, verdict):
    text = dynamics_claim(_metrics(default_k, without_k), ["peg_insertion"], [])
    assert verdict in text and f"({without_k}/20)" in text and f"({default_k}/20)" in text


def test_a_rung_on_other_episodes_than_the_default_is_refused():
    m = _metrics(18, 20)
    m["peg_insertion"]["ladder_episodes"] = m["peg_insertion"]["ladder_episodes"].iloc[:-1]
    with pytest.raises(ValueError, match="rerun the ladder stage"):
        ladder_successes(m, "peg_insertion")


def test_a_ladder_piece_writes_the_same_table_as_the_report(tmp_path):
    from nodeil.report.piece import write_ladder_section

    metrics = _metrics(18, 20)
    md = write_ladder_section(metrics, ["peg_insertion", "hanging"], tmp_path)  # hanging: no ladder, left out
    table = pd.read_csv(tmp_path / "ladder.csv")
    assert list(table.columns) == ["Rung (back to the paper's value)", "Peg Insertion"]
    assert list(table.iloc[:, 1]) == list(ladder_rows(metrics, ["peg_insertion"]).iloc[:, 1])
    assert (tmp_path / "fig_ladder.png").stat().st_size > 0 and "fig_ladder.png" in md
    assert write_ladder_section(metrics, ["hanging"], tmp_path / "none") == ""


def _piece(root, name: str, rungs: dict[str, int], default_k: int = 18, n: int = 20):
    """A reproduce.sh piece on disk: reproduction/peg_insertion/<name>/metrics/ with ``rungs``: {rung: successes}."""
    import json

    m = _metrics(default_k, 0, n)["peg_insertion"]
    eps = pd.concat([m["ladder_episodes"].assign(rung=r, success=[float(i < k) for i in range(n)])
                     for r, k in rungs.items()])
    d = root / "peg_insertion" / name / "metrics"
    d.mkdir(parents=True)
    ladder = {"seeds": m["ladder"]["seeds"], "not_run": {}, **{r: {"changes": {"control.x": r}} for r in rungs}}
    (d / "ladder.json").write_text(json.dumps(ladder))
    eps.to_csv(d / "ladder_episodes.csv", index=False)
    m["validate_episodes"].to_csv(d / "validate_episodes.csv", index=False)


def test_a_tasks_ladder_pieces_merge_and_a_later_run_of_a_rung_counts(tmp_path):
    from nodeil.report.reproduction import merged_ladder, write

    _piece(tmp_path, "ladder", {"without_dynamics": 20, "paper_pure": 0})
    _piece(tmp_path, "ladder-goal", {"goal_paper": 10, "paper_pure": 5})
    s = ladder_successes({"peg_insertion": merged_ladder(tmp_path / "peg_insertion")}, "peg_insertion")
    assert {r: (c.k, c.n) for r, c in s.items()} == {"default": (18, 20), "without_dynamics": (20, 20),
                                                     "paper_pure": (5, 20), "goal_paper": (10, 20)}
    assert "Peg Insertion" in write(tmp_path) and (tmp_path / "fig_ladder.png").is_file()
    # a third piece reruns the rung again: its run counts, the first's and the second's are both dropped
    _piece(tmp_path, "ladder-segmentation", {"segmentation_paper": 12, "paper_pure": 2})
    s = ladder_successes({"peg_insertion": merged_ladder(tmp_path / "peg_insertion")}, "peg_insertion")
    assert (s["paper_pure"].k, s["paper_pure"].n) == (2, 20)
    assert (s["segmentation_paper"].k, s["goal_paper"].k) == (12, 10)


def test_a_piece_whose_default_moved_is_refused_by_name(tmp_path):
    from nodeil.report.reproduction import merged_ladder

    _piece(tmp_path, "ladder", {"without_dynamics": 20})
    _piece(tmp_path, "ladder-goal", {"goal_paper": 10}, default_k=17)
    with pytest.raises(ValueError, match="ladder-goal.*outcomes differ"):
        merged_ladder(tmp_path / "peg_insertion")


def test_the_note_labels_a_rung_that_changed_other_things_on_another_task():
    from nodeil.report.tables import ladder_note

    peg = _metrics(18, 20)["peg_insertion"]
    kits = {**peg, "ladder": {**peg["ladder"], "without_dynamics": {"changes": {"dynamics": "none", "control.x": 1}},
                              "not_run": {}}}
    note = ladder_note({"peg_insertion": peg, "kits_assembling": kits}, ["peg_insertion", "kits_assembling"])
    assert "without_dynamics: Peg Insertion: dynamics=none / Kits Assembling: dynamics=none, control.x=1" in note
    assert "dopri5 + adjoint (Peg Insertion: too slow)" in note  # not run on one task only: labelled
    same = ladder_note({"peg_insertion": peg, "kits_assembling": peg}, ["peg_insertion", "kits_assembling"])
    assert "Rungs: without_dynamics: dynamics=none." in same and "dopri5 + adjoint (too slow)" in same
    # three tasks, two texts: each text once, with the tasks that have it
    three = ladder_note({"peg_insertion": peg, "kits_assembling": kits, "hanging": peg},
                        ["peg_insertion", "kits_assembling", "hanging"])
    assert ("without_dynamics: Peg Insertion, Hanging: dynamics=none / Kits Assembling: dynamics=none, control.x=1"
            in three), three


def test_a_rung_that_changes_nothing_on_a_task_shows_the_defaults_cell_and_a_stale_reason_is_dropped():
    from nodeil.report.tables import ladder_note

    peg = _metrics(18, 20)["peg_insertion"]
    stale = {"extra state-rule skills": "needs a segment param first"}
    peg = {**peg, "ladder": {**peg["ladder"], "not_run": stale}}
    seg = peg["ladder_episodes"].assign(rung="segmentation_paper")
    with_seg = {**peg, "ladder_episodes": pd.concat([peg["ladder_episodes"], seg])}
    # Beaker Filling has no state-rule skills: segmentation_paper is its default's own policy
    metrics = {"peg_insertion": peg, "beaker_filling": peg, "excavating": with_seg}
    tasks = list(metrics)
    rows = ladder_rows(metrics, tasks).set_index("Rung (back to the paper's value)")
    assert rows.loc["segmentation_paper", "Beaker Filling"] == rows.loc["default", "Beaker Filling"] + " (= default)"
    assert rows.loc["segmentation_paper", "Peg Insertion"] == "not run"  # insert merged into the carry: must run
    note = ladder_note(metrics, tasks)
    assert "segmentation_paper on Beaker Filling: = default" in note
    # the stale reason stays where the rung is still to run, and only there
    assert "extra state-rule skills (Peg Insertion: needs a segment param first)" in note


def test_the_committed_reruns_of_a_rung_that_changes_nothing_match_the_default_episode_for_episode():
    """The oracle behind "= default": where the ladder did roll segmentation_paper out on a task without
    state-rule skills (Excavating, Hanging at the reproduction protocol), every episode is the default's."""
    from pathlib import Path

    from nodeil.report.reproduction import merged_ladder
    from nodeil.report.tables import _same_as_default

    root = Path(__file__).resolve().parents[1] / "reproduction"
    checked = 0
    for task in ("excavating", "hanging"):
        if not (root / task / "ladder").is_dir():
            continue
        assert _same_as_default("segmentation_paper", task)
        m = merged_ladder(root / task)
        rung = m["ladder_episodes"][m["ladder_episodes"].rung == "segmentation_paper"]
        default = m["validate_episodes"][m["validate_episodes"].method == "node_il"]
        both = rung.merge(default, on=["split", "seed"], suffixes=("_rung", "_default"))
        assert len(both) == len(rung) > 0
        for col in ("success", "length", "translation_error_m"):
            assert (both[f"{col}_rung"] == both[f"{col}_default"]).all(), (task, col)
        checked += 1
    assert checked, "no committed ladder piece of Excavating or Hanging to check against"
    assert not _same_as_default("segmentation_paper", "peg_insertion")
    assert not _same_as_default("without_dynamics", "excavating")


def test_the_note_names_every_rung_no_task_ran_and_a_costly_rung_once_run_shows_its_cells():
    from nodeil.experiments.ladder import RUNGS
    from nodeil.report.tables import COSTLY_RUNGS, ladder_note

    metrics = _metrics(18, 20)
    note = ladder_note(metrics, ["peg_insertion"])
    assert f"solver_paper ({COSTLY_RUNGS['solver_paper']})" in note
    unrun = [r for r in RUNGS if r not in ("without_dynamics", "solver_paper")]
    assert f"{', '.join(unrun)} (no task's ladder ran them here" in note
    # a profile that ran the rung (a bigger machine): its measured cells, and no cost reason
    peg = metrics["peg_insertion"]
    ran = peg["ladder_episodes"].assign(rung="solver_paper", success=0.0)
    metrics = {"peg_insertion": {**peg, "ladder_episodes": pd.concat([peg["ladder_episodes"], ran])}}
    rows = ladder_rows(metrics, ["peg_insertion"]).set_index("Rung (back to the paper's value)")
    cell = rows.loc["solver_paper", "Peg Insertion"]
    assert cell.startswith("0.00 [0.00, ") and cell.endswith("↓")  # 0/20 against the default's 18/20
    assert COSTLY_RUNGS["solver_paper"] not in ladder_note(metrics, ["peg_insertion"])
