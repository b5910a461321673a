"""The report's intervals and what it says with them: Wilson intervals against known values, the
tied-aware ranking, Table V on the same episodes, and the tables of fresh and validation rollouts."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from nodeil.report.intervals import Z95, wilson_interval
from nodeil.report.tables import (
    SAME_EPISODES,
    ablation_contradictions,
    ablation_rows,
    bootstrap_mean_interval,
    contradiction_section,
    fresh_rows,
    ladder_successes,
    load_metrics,
    ranking_notes,
    same_episodes,
    same_episodes_success,
    table_rows,
    validation_rows,
)


@pytest.mark.parametrize("k, n, lo, hi", [(28, 30, 0.7868, 0.9816), (5, 10, 0.2366, 0.7634), (0, 10, 0.0, 0.2775),
                                          (10, 10, 0.7225, 1.0), (1, 1, 0.2065, 1.0)])
def test_wilson_interval_matches_known_values(k, n, lo, hi):
    assert wilson_interval(k, n) == pytest.approx((lo, hi), abs=1e-4)


@pytest.mark.parametrize("k, n", [(3, 17), (28, 30), (1, 200)])
def test_wilson_bounds_are_the_roots_of_the_score_equation(k, n):
    """The Wilson interval is {p : (k/n - p)^2 <= z^2 p (1 - p) / n}: each bound solves it with equality."""
    for p in wilson_interval(k, n):
        assert (k / n - p) ** 2 == pytest.approx(Z95**2 * p * (1 - p) / n, abs=1e-12)


def test_wilson_interval_edges_are_exact_and_bad_counts_raise():
    assert wilson_interval(0, 30)[0] == 0.0 and wilson_interval(30, 30)[1] == 1.0
    with pytest.raises(ValueError, match="needs episodes"):
        wilson_interval(0, 0)
    with pytest.raises(ValueError):
        wilson_interval(4, 3)


def test_bootstrap_interval_is_seeded_and_brackets_the_mean():
    x = np.random.default_rng(1).lognormal(-4, 1.5, 30)
    lo, hi = bootstrap_mean_interval(x)
    assert bootstrap_mean_interval(x) == (lo, hi) and lo < x.mean() < hi and lo > 0
    assert bootstrap_mean_interval(np.full(5, 0.25)) == (0.25, 0.25)
    with pytest.raises(ValueError):
        bootstrap_mean_interval(np.array([]))


def _episodes(method: str, successes: list[int], splits: int = 3, col: str = "method") -> pd.DataFrame:
    """Per-episode records of one method: ``successes`` dealt over ``splits`` splits, seed 1000 + index."""
    per = len(successes) // splits
    return pd.DataFrame({col: method, "split": [i // per for i in range(len(successes))],
                         "seed": [1000 + i % per for i in range(len(successes))],
                         "success": [float(s) for s in successes],
                         "translation_error_m": 0.01, "rotation_error_deg": 2.0})


def _evaluate(counts: dict[str, tuple[int, int]]) -> dict:
    """A task's evaluate metrics from {method: (k, n)}: evaluate.json's means and the episodes CSV."""
    eps = pd.concat([_episodes(m, [1] * k + [0] * (n - k)) for m, (k, n) in counts.items()], ignore_index=True)
    return {"evaluate": {m: {"success_rate_mean": k / n, "success_rate_std": 0.0} for m, (k, n) in counts.items()},
            "evaluate_episodes": eps}


def test_overlapping_intervals_tie_in_the_ranking():
    # 28/30 [0.79, 0.98] against 30/30 [0.89, 1.00]: tied, where the paper ranks NODE-IL 0.88 above GP-IL 0.47
    tied = _evaluate({"node_il": (28, 30), "gp_il": (30, 30)})
    apart = _evaluate({"node_il": (28, 30), "gp_il": (10, 30)})  # the paper's order, intervals apart
    notes = ranking_notes({"peg_insertion": tied, "kits_assembling": apart}, ["peg_insertion", "kits_assembling"])
    assert notes == ["Peg Insertion: ours GP-IL 1.00 [0.89, 1.00] (30/30), NODE-IL 0.93 [0.79, 0.98] (28/30); "
                     "paper NODE-IL 0.88 > GP-IL 0.47. Tied by our intervals where the paper ranks: NODE-IL > GP-IL."]
    # the same means as the printed table (1.00 > 0.93) would have called this a reversal
    reversed_ = ranking_notes({"peg_insertion": _evaluate({"node_il": (2, 30), "gp_il": (30, 30)})}, ["peg_insertion"])
    assert reversed_[0].endswith("Reversed (our intervals apart, the paper's order the other way): GP-IL > NODE-IL.")


def test_table2_cells_carry_the_interval_and_n():
    metrics = {"peg_insertion": _evaluate({"node_il": (28, 30), "bc": (0, 30)})}
    df = table_rows(metrics, "success_rate", "table2_success", ["peg_insertion"], 2).set_index("Model")
    assert df.loc["NODE-IL (ours)", "Peg Insertion"] == "0.93 ± 0.00 [0.79, 0.98] n=30"
    assert df.loc["BC (ours)", "Peg Insertion"] == "0.00 ± 0.00 [0.00, 0.11] n=30"
    assert df.loc["NODE-IL (paper)", "Peg Insertion"] == "0.88 ± 0.02"


def _ablated(node_successes: list[int]) -> dict:
    """A task evaluated on 3 splits x 4 episodes and ablated on the first 2 episodes of splits 0 and 1."""
    ev = _evaluate({"node_il": (12, 12)})
    ev["evaluate_episodes"] = _episodes("node_il", node_successes)
    ab = pd.concat([_episodes(v, [1, 1, 1, 1], splits=2, col="variant")
                    for v in ("w/o Dynamic-NODE", "noise_sigma=0.2")])
    ab["seed"] = ab["seed"] % 2 + 1000  # seeds 1000, 1001 of splits 0 and 1: the evaluate seeds' subset
    ab = ab[ab["seed"].isin([1000, 1001])]
    return {**ev, "ablate_episodes": ab,
            "ablate": {"w/o Dynamic-NODE": {"noise_sigma": 0.0}, "noise_sigma=0.2": {"noise_sigma": 0.2}, "wall": 1.0}}


def test_table5_compares_every_row_on_the_same_episodes():
    # NODE-IL fails two of the evaluate episodes the ablation did not run (split 2) and one it did
    node = [1, 1, 1, 1, 1, 0, 1, 1, 0, 0, 1, 1]
    metrics = {"peg_insertion": _ablated(node)}
    assert sorted(zip(*[same_episodes(metrics, "peg_insertion")[c] for c in ("split", "seed")])) == [
        (0, 1000), (0, 1001), (1, 1000), (1, 1001)]
    df = ablation_rows(metrics, ["peg_insertion"])
    assert list(df["Method"]) == [SAME_EPISODES, "w/o Dynamic-NODE", "noise_sigma=0.2"]
    assert set(df["n"]) == {4} and set(df["splits"]) == {2}
    assert df["R_S ours"].iloc[0] == "0.75 ± 0.25 [0.30, 0.95]"  # 3 of the 4 shared episodes, not 9 of 12
    assert same_episodes_success(metrics, "peg_insertion") == {"success_rate_mean": 0.75, "success_rate_std": 0.25}
    assert list(df["R_S paper"]) == ["0.88 ± 0.02", "0.84 ± 0.03", "0.64 ± 0.04"]


def test_table5_fails_loudly_without_nodeil_on_an_ablation_episode():
    metrics = {"peg_insertion": _ablated([1] * 12)}
    ev = metrics["peg_insertion"]["evaluate_episodes"]
    metrics["peg_insertion"]["evaluate_episodes"] = ev[~((ev.split == 1) & (ev.seed == 1001))]
    with pytest.raises(ValueError, match=r"no NODE-IL episode for the ablation's \(split, seed\) \[\(1, 1001\)\]"):
        ablation_rows(metrics, ["peg_insertion"])


def test_a_variant_not_below_nodeil_is_said_against_the_paper():
    metrics = {"peg_insertion": _ablated([1] * 12)}  # every variant 4/4, NODE-IL 4/4: the paper has both below
    notes = ablation_contradictions(metrics, ["peg_insertion"])
    assert notes[0] == ("Peg Insertion: without the Dynamic-NODE, 1.00 [0.51, 1.00] (4/4) against NODE-IL's "
                        "1.00 [0.51, 1.00] (4/4) on the same episodes — tied (95 % Wilson intervals overlap), where "
                        "the paper has 0.84 < 0.88: our run does not show that the Dynamic-NODE helps.")
    assert "observation noise σ=0.2 lowers success" in notes[1] and len(notes) == 2
    section = contradiction_section(metrics, ["peg_insertion"], ["peg_insertion"])
    assert section.startswith("## Where our results contradict the paper") and notes[0] in section


def test_fresh_and_validation_tables_tolerate_absent_stages():
    fresh_eps = _episodes("node_il", [1, 1, 0, 1, 1, 1])
    metrics = {"peg_insertion": {**_evaluate({"node_il": (28, 30)}),
                                 "fresh": {"node_il": {"success_rate_mean": 5 / 6}, "seeds": {"0": [1, 2]}},
                                 "fresh_episodes": fresh_eps,
                                 "validate": {"node_il": {"success_rate_mean": 0.75}, "seeds": {"0": [9]}, "note": {}},
                                 "validate_episodes": _episodes("node_il", [1, 0, 1, 1]).assign(
                                     source=["val_demo", "val_demo", "fresh_val", "fresh_val"])},
               "kits_assembling": _evaluate({"node_il": (30, 30)})}
    tasks = ["peg_insertion", "kits_assembling"]
    fresh = fresh_rows(metrics, tasks).set_index("Model")
    assert fresh.loc["NODE-IL (fresh seeds)", "Peg Insertion"] == "0.83 [0.44, 0.97] n=6"
    assert fresh.loc["NODE-IL (test seeds, Table II)", "Peg Insertion"] == "0.93 [0.79, 0.98] n=30"
    assert fresh.loc["NODE-IL (fresh seeds)", "Kits Assembling"] == "not run"
    val = validation_rows(metrics, tasks)
    assert list(val["Method"]) == ["NODE-IL", "—"]  # "seeds" and "note" are no methods
    assert val.iloc[0]["validation demos"] == "0.50 [0.09, 0.91] n=2"
    assert val.iloc[0]["fresh validation seeds"] == "1.00 [0.34, 1.00] n=2"
    assert val.iloc[1]["all validation episodes"] == "not run"


def test_load_metrics_reads_the_rollout_stages_episodes(tmp_path):
    (tmp_path / "peg_insertion").mkdir()
    (tmp_path / "peg_insertion" / "evaluate.json").write_text(json.dumps({"node_il": {"success_rate_mean": 0.5}}))
    _episodes("node_il", [1, 0, 1]).to_csv(tmp_path / "peg_insertion" / "evaluate_episodes.csv", index=False)
    _episodes("node_il", [1, 0, 1]).to_csv(tmp_path / "peg_insertion" / "sweep_episodes.csv", index=False)
    m = load_metrics(tmp_path)["peg_insertion"]
    assert set(m) == {"evaluate", "evaluate_episodes"} and list(m["evaluate_episodes"]["success"]) == [1.0, 0.0, 1.0]
    assert math.isclose(m["evaluate"]["node_il"]["success_rate_mean"], 0.5)


def test_load_metrics_skips_a_rollout_stage_that_had_nothing_to_roll_out(tmp_path):
    # ladder.rungs: [] (a whole reproduction run that leaves the ladder to its piece) writes a ladder.json
    # and an episodes CSV with no row, as pandas writes an empty frame; the report failed reading it
    (tmp_path / "peg_insertion").mkdir()
    (tmp_path / "peg_insertion" / "ladder.json").write_text(json.dumps({"default": {}, "seeds": {"0": [5]}}))
    pd.DataFrame([]).to_csv(tmp_path / "peg_insertion" / "ladder_episodes.csv", index=False)
    _episodes("node_il", [1, 0], splits=1).to_csv(tmp_path / "peg_insertion" / "validate_episodes.csv", index=False)
    m = load_metrics(tmp_path)
    assert "ladder_episodes" not in m["peg_insertion"] and "validate_episodes" in m["peg_insertion"]
    assert ladder_successes(m, "peg_insertion") == {}
