"""The baselines' learning curves: budget scaling, the budget-limited rule, the curves record, and Table II's marks."""

from __future__ import annotations

import dataclasses

import pytest

from nodeil.experiments.curves import budget_limited, budget_verdict, summarize_curve
from nodeil.methods import budget, budget_methods, get_method, scaled_params, task_budgets
from nodeil.registries import load_params
from nodeil.report.tables import BUDGET_MARK, budget_note, ranking_notes, table_rows


@pytest.fixture(scope="module")
def p():
    return load_params("params.yaml")


def test_scaling_multiplies_exactly_the_budget_keys(p):
    for method in budget_methods():
        keys = get_method(method).budget.keys
        q = scaled_params(p, method, 2.0, "peg_insertion")
        for other in ("bc", "bco", "gail", "gp_il", "control", "dynamics"):
            if other != method:
                assert getattr(q, other) == getattr(p, other), (method, other)
        before, after = dataclasses.asdict(getattr(p, method)), dataclasses.asdict(getattr(q, method))
        changed = {k for k in before if before[k] != after[k]}
        assert changed == {k.split(".")[0] for k in keys}, method
    assert scaled_params(p, "bc", 2.0, "peg_insertion").bc.optim.iterations == 2 * p.bc.optim.iterations
    assert scaled_params(p, "bc", 1.0, "peg_insertion") == p  # factor 1 is the profile itself
    b = scaled_params(p, "bco", 0.5, "peg_insertion").bco
    assert (b.explore_steps, b.alpha_steps) == (p.bco.explore_steps // 2, p.bco.alpha_steps // 2)


def test_task_budgets_scale_only_the_named_task_and_apply_once(p):
    """budgets.factor_per_task scales a method's budget keys for its task alone (as a curve factor
    would), and empties the table, so a fit that applies it again gets the same params."""
    q = dataclasses.replace(p, budgets=dataclasses.replace(p.budgets,
                                                           factor_per_task={"excavating": {"bco": 4.0, "gail": 8.0}}))
    exc = task_budgets(q, "excavating")
    assert exc.bco.explore_steps == 4 * p.bco.explore_steps and exc.bco.alpha_steps == 4 * p.bco.alpha_steps
    assert exc.gail.total_timesteps == 8 * p.gail.total_timesteps
    assert exc.bc == p.bc and exc.gp_il == p.gp_il and exc.budgets.factor_per_task == {}
    assert task_budgets(exc, "excavating") == exc
    assert exc == dataclasses.replace(scaled_params(scaled_params(p, "bco", 4.0, "excavating"), "gail", 8.0,
                                                    "excavating"))
    other = task_budgets(q, "peg_insertion")
    assert other == dataclasses.replace(p, budgets=other.budgets) and other.bco == p.bco
    assert task_budgets(p, "excavating") == p  # the default profile's empty table changes nothing


def test_task_budget_errors_name_the_key_and_the_allowed_values(p):
    from nodeil.config import ParamsError, to_dict
    from nodeil.registries import check_names, params_from_dict

    def with_table(table):
        return {**to_dict(p), "budgets": {"factor_per_task": table}}

    with pytest.raises(ParamsError, match=r"budgets\.factor_per_task\.excavating\.bco: -1\.0 is out of range"):
        params_from_dict(with_table({"excavating": {"bco": -1.0}}))
    with pytest.raises(ParamsError, match="unknown task 'excavator'; allowed tasks: .*excavating"):
        check_names(params_from_dict(with_table({"excavator": {"bco": 2.0}})))
    with pytest.raises(ParamsError, match="'node_il' has no budget to scale; allowed: bc, bco, gail, gp_il"):
        check_names(params_from_dict(with_table({"excavating": {"node_il": 2.0}})))


def test_gail_budgets_are_whole_adversarial_rounds(p):
    g = p.gail
    for factor in (0.3, 0.5, 1.0, 1.7, 2.0):
        steps = scaled_params(p, "gail", factor, "peg_insertion").gail.total_timesteps
        assert steps % g.gen_train_timesteps == 0 and steps >= g.gen_train_timesteps
    assert scaled_params(p, "gail", 2.0, "peg_insertion").gail.total_timesteps == 2 * g.total_timesteps


def test_gp_il_zero_iterations_resolve_to_the_control_budget_of_the_task(p):
    q = dataclasses.replace(p, gp_il=dataclasses.replace(p.gp_il, control_iterations=0))
    assert budget(q, "gp_il", "hanging") == p.control.iterations_per_task["hanging"]
    assert budget(q, "gp_il", "peg_insertion") == p.control.optim.iterations
    assert (scaled_params(q, "gp_il", 0.5, "hanging").gp_il.control_iterations
            == p.control.iterations_per_task["hanging"] // 2)
    assert scaled_params(p, "gp_il", 2.0, "peg_insertion").gp_il.n_points == 2 * p.gp_il.n_points


def test_scaling_an_unknown_method_names_the_allowed_ones(p):
    with pytest.raises(KeyError, match="allowed: bc, bco, gail, gp_il"):
        scaled_params(p, "node_il", 2.0, "peg_insertion")


@pytest.mark.parametrize("factors,success,verdict", [
    ([0.5, 1.0, 2.0], [0.2, 0.4, 0.8], "rising"),       # still rising past the profile's budget
    ([0.5, 1.0, 2.0], [0.2, 0.8, 0.8], "flat"),         # flat from 1x on
    ([0.5, 1.0, 2.0], [0.2, 0.8, 0.6], "flat"),         # falls past 1x (overfitting): not for want of budget
    ([1.0, 2.0, 4.0], [0.5, 0.55, 0.7], "rising"),      # a later point rises by more than the tolerance
    ([1.0, 2.0], [0.5, 0.6], "flat"),                   # exactly the tolerance is flat
    ([1.0, 2.0, 4.0], [0.7, 0.8, 0.8], "flat"),         # ... also where the float difference is 0.10000000000000009
    ([1.0, 2.0, 4.0], [0.8, 0.9, 0.9], "flat"),         # ... or 0.09999999999999998 (one more episode in ten)
    ([0.5, 1.0, 2.0], [0.0, 0.0, 0.0], "no success"),   # zero everywhere: the curve has not started
    ([0.5, 1.0, 2.0], [0.1, 0.0, 0.1], "no success"),   # one episode here and there is not a start
    ([0.25, 0.5, 1.0], [0.0, 0.1, 0.2], "untested"),    # nothing above 1x: nothing says the curve flattened
])
def test_budget_verdict_rule(factors, success, verdict):
    assert budget_verdict(factors, success, 0.1) == verdict
    assert budget_limited(factors, success, 0.1) is (verdict != "flat")


def test_budget_limited_needs_the_profile_budget():
    with pytest.raises(ValueError, match="lack the profile's own budget"):
        budget_limited([0.5, 2.0], [0.1, 0.2], 0.1)


def _record(limited_bc: bool) -> dict:
    bc = summarize_curve("bc", [0.5, 1.0, 2.0], [750, 1500, 3000], [0.2, 0.4, 0.8 if limited_bc else 0.4],
                         [{"val_loss_best": 0.3, "train_seconds": 1.0}] * 3, 0.1)
    gail = summarize_curve("gail", [1.0, 2.0, 0.5], [768, 1536, 384], [0.3, 0.3, 0.2],
                           [{"final_disc_loss": 0.6}] * 3, 0.1)
    return {"episodes": 5, "rise_tolerance": 0.1, "methods": {"bc": bc, "gail": gail}}


def test_curve_record_is_sorted_by_budget_and_carries_the_flag():
    rec = _record(True)["methods"]
    assert [q["budget"] for q in rec["gail"]["points"]] == [384, 768, 1536]
    assert rec["bc"]["budget_limited"] and not rec["gail"]["budget_limited"]
    assert rec["bc"]["profile_budget"] == 1500 and rec["bc"]["profile_success_rate"] == 0.4
    assert rec["bc"]["best_success_rate"] == 0.8 and rec["bc"]["points"][0]["objective"] == 0.3


def test_table2_marks_budget_limited_cells_only():
    ev = {"node_il": {"success_rate_mean": 0.9, "success_rate_std": 0.0},
          "bc": {"success_rate_mean": 0.5, "success_rate_std": 0.1},
          "gail": {"success_rate_mean": 0.0, "success_rate_std": 0.0}}
    metrics = {"peg_insertion": {"evaluate": ev, "curves": _record(True)},
               "kits_assembling": {"evaluate": ev, "curves": _record(False)}}
    df = table_rows(metrics, "success_rate", "table2_success", ["peg_insertion", "kits_assembling"], 2,
                    mark_budget=True)
    row = df[df.Model == "BC (ours)"].iloc[0]
    assert row["Peg Insertion"].endswith(BUDGET_MARK) and not row["Kits Assembling"].endswith(BUDGET_MARK)
    assert not df[df.Model == "GAIL (ours)"].iloc[0]["Peg Insertion"].endswith(BUDGET_MARK)
    assert not df[df.Model == "NODE-IL (ours)"].iloc[0]["Peg Insertion"].endswith(BUDGET_MARK)
    note = budget_note(metrics, ["peg_insertion", "kits_assembling", "hanging"])
    assert "Still rising (a larger budget gained more than 0.1): BC on Peg Insertion." in note
    assert "No curve measured on: Hanging." in note
    assert "GAIL on Peg Insertion" in note.split("Flat at the profile's budget (not marked):")[1]


def test_ranking_notes_say_when_a_gap_could_be_budget():
    ev = {"node_il": {"success_rate_mean": 0.3}, "bc": {"success_rate_mean": 0.1}, "gp_il": {"success_rate_mean": 0.5}}
    curves = {"episodes": 5, "rise_tolerance": 0.1, "methods": {"bc": _record(True)["methods"]["bc"]}}
    notes = ranking_notes({"peg_insertion": {"evaluate": ev, "curves": curves}}, ["peg_insertion"])
    assert len(notes) == 1 and notes[0].endswith("Budget-limited (†), so their gap may be budget: BC.")


def test_a_reproduction_piece_writes_the_reports_curves_section(tmp_path):
    """``python -m nodeil.report.piece TASK curves OUT`` (scripts/reproduce.sh --only curves) writes
    the same table and figure as the report stage, through one function; other stages get none."""
    from nodeil.report.piece import write_piece

    wrote = write_piece("excavating", "curves", tmp_path)  # the committed default metrics
    assert [p.name for p in wrote] == ["curves.md", "curves.csv", "fig_curves.png"] and all(p.exists() for p in wrote)
    md = (tmp_path / "curves.md").read_text()
    assert "Excavating" in md and "Peg Insertion" not in md and "![curves](fig_curves.png)" in md
    assert (tmp_path / "fig_curves.png").read_bytes()[:4] == b"\x89PNG"
    assert write_piece("excavating", "evaluate", tmp_path / "none") == []
