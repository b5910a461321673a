"""nodeil.pipeline.timings: timings leave the tracked metrics files for timings/, and nothing is lost on the way."""

import csv
import io
import json
import re
from pathlib import Path

import pytest

from nodeil.pipeline import timings

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("key, timing", [
    ("wall_seconds", True), ("train_seconds", True), ("gp.train_seconds", True), ("seconds", True),
    ("dynamic_node.train_seconds_per_iteration", True), ("env_steps_per_second", True), ("plan_ms", True),
    ("plan_ms_mean", True), ("gp.step_ms", True), ("wall_time", True),
    ("val_multi_step_mse", False), ("success_rate_mean", False), ("env_steps_per_split", False),
    ("outcome_timed_out_in_carry", False), ("episodes_per_split", False), ("msd", False), ("plan_s", True),
    ("n_points", False),
])
def test_is_timing(key, timing):
    assert timings.is_timing(key) is timing


def _merge(quality, timing):
    """The inverse of split: the oracle that split loses nothing."""
    if timing is None:
        return quality
    if isinstance(quality, dict):
        return {**{k: _merge(v, timing.get(k)) for k, v in quality.items()},
                **{k: v for k, v in timing.items() if k not in quality}}
    if isinstance(quality, list):
        return [_merge(q, t) for q, t in zip(quality, timing)]
    return quality


def test_split_moves_every_timing_and_loses_nothing():
    record = {"success_rate_mean": 0.9, "wall_seconds": 12.5,
              "bc": {"plan_ms_mean": 0.8, "success_rate_mean": 0.1, "nested": {"train_seconds": 3.0, "n": 4}},
              "points": [{"budget": 10, "train_seconds": 1.0}, {"budget": 20}], "plain": [1, 2]}
    quality, timing = timings.split(record)
    assert quality == {"success_rate_mean": 0.9, "bc": {"success_rate_mean": 0.1, "nested": {"n": 4}},
                       "points": [{"budget": 10}, {"budget": 20}], "plain": [1, 2]}
    assert timing == {"wall_seconds": 12.5, "bc": {"plan_ms_mean": 0.8, "nested": {"train_seconds": 3.0}},
                      "points": [{"train_seconds": 1.0}, None]}
    assert _merge(quality, timing) == record
    assert timings.split({"a": 1}) == ({"a": 1}, None)


def _rows(text):
    return list(csv.reader(io.StringIO(text)))


def test_separate_rewrites_metrics_files_and_mirrors_timings(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    m = Path("metrics/peg")
    m.mkdir(parents=True)
    (m / "evaluate.json").write_text(json.dumps({"bc": {"success_rate_mean": 0.5, "plan_ms_mean": 1.5}}))
    (m / "episodes.csv").write_text('method,split,seed,success,plan_ms,failure\n'
                                    'bc,0,7,1.0,0.9,"a, quoted"\nbc,0,8,0.0,1.1,stalled\n')
    (m / "quality_only.json").write_text('{"n": 1}')
    before_quality_only = (m / "quality_only.json").read_bytes()
    timings.separate([m / "evaluate.json", m / "episodes.csv", m / "quality_only.json", Path("reports")],
                     stage_file=m / "evaluate.json", wall_seconds=42.0)
    assert json.loads((m / "evaluate.json").read_text()) == {"bc": {"success_rate_mean": 0.5}}
    assert json.loads(Path("timings/peg/evaluate.json").read_text()) == {"bc": {"plan_ms_mean": 1.5},
                                                                         "wall_seconds": 42.0}
    assert _rows((m / "episodes.csv").read_text()) == [["method", "split", "seed", "success", "failure"],
                                                       ["bc", "0", "7", "1.0", "a, quoted"],
                                                       ["bc", "0", "8", "0.0", "stalled"]]
    assert _rows(Path("timings/peg/episodes.csv").read_text()) == [["method", "split", "seed", "plan_ms"],
                                                                   ["bc", "0", "7", "0.9"], ["bc", "0", "8", "1.1"]]
    assert (m / "quality_only.json").read_bytes() == before_quality_only
    assert not Path("timings/peg/quality_only.json").exists()
    # a second pass finds nothing to move: results and timings stay as they are
    snapshot = {p: p.read_bytes() for p in [*m.iterdir(), *Path("timings/peg").iterdir()]}
    timings.separate([m / "evaluate.json", m / "episodes.csv"])
    assert {p: p.read_bytes() for p in snapshot} == snapshot
    assert not list(tmp_path.rglob(".*.tmp"))


def test_stage_seconds_prefer_this_checkout_then_the_committed_snapshot(tmp_path, monkeypatch):
    snap = tmp_path / "stage_seconds.json"
    snap.write_text(json.dumps({"demos@peg": 100.0, "control@peg": 300.0}))
    monkeypatch.setattr(timings, "STAGE_SECONDS", snap)
    (tmp_path / "timings/peg").mkdir(parents=True)
    (tmp_path / "timings/peg/demos.json").write_text('{"wall_seconds": 80.5}')
    (tmp_path / "timings/peg/gail.json").write_text('{"wall_seconds": 12.0}')  # baseline@peg-gail's
    got = timings.stage_seconds(["demos@peg", "control@peg", "sweep@peg", "baseline@peg-gail"], tmp_path / "timings")
    assert got == {"demos@peg": 80.5, "control@peg": 300.0, "baseline@peg-gail": 12.0}
    assert timings.split_stage_name("baseline@peg_insertion-bc") == ("baseline", "peg_insertion", "bc")
    assert timings.split_stage_name("evaluate@peg_insertion") == ("evaluate", "peg_insertion", None)
    assert timings.split_stage_name("report") == ("report", "", None)


def test_snapshot_and_report(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for task, stage, s in (("peg_insertion", "demos", 80.04), ("peg_insertion", "control", 250.0),
                           ("hanging", "demos", 9.0),
                           ("hanging", "bco", 20.0)):  # a baseline matrix instance's file is named after its method
        timings.separate([], stage_file=Path(f"metrics/{task}/{stage}.json"), wall_seconds=s)
    got = timings.snapshot(path=tmp_path / "snap.json")
    assert got == {"control@peg_insertion": 250.0, "demos@hanging": 9.0, "demos@peg_insertion": 80.0,
                   "baseline@hanging-bco": 20.0}
    assert list(json.loads((tmp_path / "snap.json").read_text())) == sorted(got)
    text = timings.report().read_text()
    assert "Per-stage wall time" in text and re.search(r"\|\s*peg_insertion\s*\|\s*control\s*\|", text)
    assert Path("timings/stage_times.csv").read_text().splitlines()[-1] == "all,total,359.0"


def test_committed_stage_snapshot_covers_every_default_stage():
    """The lanes' schedule on a fresh clone: every per-task stage of dvc.yaml has a committed duration."""
    import yaml

    snap = json.loads(timings.STAGE_SECONDS.read_text())
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    missing = []
    def values(ref: str) -> list[str]:  # ${base.tasks}, ${ablate.tasks}, ${baseline.methods}
        section, key = ref.strip("${}").split(".")
        return params[section][key]

    for stage, body in stages.items():
        if "foreach" in body:
            names = [f"{stage}@{t}" for t in values(body["foreach"])]
        elif "matrix" in body:  # baseline@<task>-<method>
            names = [f"{stage}@{t}-{m}" for t in values(body["matrix"]["task"])
                     for m in values(body["matrix"]["method"])]
        else:
            continue
        missing += [n for n in names if n not in snap]
    assert not missing, (f"nodeil/pipeline/stage_seconds.json lacks {missing}: "
                         "run `python -m nodeil.pipeline.timings snapshot`")


def test_tracked_metrics_hold_no_timings():
    """What git tracks under metrics/ is a function of the inputs alone."""
    offenders = []
    for f in sorted((REPO / "metrics").glob("*/*.json")):
        if timings.split(json.loads(f.read_text()))[1] is not None:
            offenders.append(str(f.relative_to(REPO)))
    for f in sorted((REPO / "metrics").glob("*/*.csv")):
        header = f.read_text().split("\n", 1)[0].split(",")
        if any(timings.is_timing(c) for c in header):
            offenders.append(str(f.relative_to(REPO)))
    assert not offenders, offenders
