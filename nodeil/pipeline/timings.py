"""Timings live apart from results: ``timings/<task>/``, untracked, mirroring ``metrics/<task>/``.

A rerun with the same inputs must leave every tracked file byte-identical (two ``dvc repro -f``
runs, then ``git status`` clean), and ``dvc metrics show`` / ``dvc exp show`` should list quality
numbers, not hundreds of wall times. Yet every stage measures its speed, and those numbers differ
on every run. So the stages keep writing what they measured into their metrics files and MLflow,
and ``StageContext.done`` (nodeil.pipeline.stage) hands the files the stage wrote under ``metrics/`` to
``separate``: every entry whose key names a timing (``is_timing``: ``*seconds*``, ``*per_second``,
``*_ms*``, ``*_s``, ``wall_*``) moves to the same path under ``timings/``, and the stage's wall time is added
to ``timings/<task>/<stage>.json``. What stays in ``metrics/`` is a function of the inputs alone.

    python -m nodeil.pipeline.timings            # timings/README.md: stage wall times, Table IV's train and
                                        # step times, env throughput, from the last run of each stage
    python -m nodeil.pipeline.timings snapshot   # nodeil/pipeline/stage_seconds.json: the lanes' schedule
                                                 # on a fresh clone

``timings/`` is in .gitignore and is no DVC output: nothing a stage reads depends on it, the
lanes (nodeil.pipeline.lanes) only order stages by it.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import re
from pathlib import Path
from typing import Any

from nodeil.pipeline.io import atomic_path, write_json

METRICS_DIR = Path("metrics")
TIMINGS_DIR = Path("timings")
#: committed stage durations (seconds) from a timed default run: the lanes' schedule where this
#: checkout has no timings/ yet (a fresh clone); refreshed by ``python -m nodeil.pipeline.timings snapshot``
STAGE_SECONDS = Path(__file__).with_name("stage_seconds.json")
#: columns that identify a row of an episodes / curve CSV, kept beside its timing columns
ID_COLUMNS = ("method", "variant", "n_train", "factor", "budget", "split", "seed")

_TIMING = re.compile(r"seconds|per_second|(^|_)ms(_|$)")


def is_timing(key: str) -> bool:
    """A key that names a duration or a rate (the last dotted part: ``gp.train_seconds``)."""
    leaf = key.rsplit(".", 1)[-1]
    return bool(_TIMING.search(leaf)) or leaf.startswith("wall_") or leaf.endswith("_s")


def split(obj: Any) -> tuple[Any, Any]:
    """``(quality, timing)`` of a JSON-like value. ``timing`` keeps the nesting of every dict that
    held a timing key (lists: item by item, None where an item held none); None if there is none."""
    if isinstance(obj, dict):
        quality, timing = {}, {}
        for k, v in obj.items():
            if isinstance(k, str) and is_timing(k):
                timing[k] = v
                continue
            quality[k], t = split(v)
            if t is not None:
                timing[k] = t
        return quality, (timing or None)
    if isinstance(obj, list):
        parts = [split(v) for v in obj]
        timings = [t for _, t in parts]
        return [q for q, _ in parts], (timings if any(t is not None for t in timings) else None)
    return obj, None


def _split_csv(text: str) -> tuple[str, str | None]:
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return text, None
    header = rows[0]
    timed = [i for i, c in enumerate(header) if is_timing(c)]
    if not timed:
        return text, None
    kept = [i for i in range(len(header)) if i not in timed]
    ids = [i for i, c in enumerate(header) if c in ID_COLUMNS]

    def write(cols: list[int]) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        for r in rows:
            w.writerow([r[i] for i in cols if i < len(r)])
        return buf.getvalue()

    return write(kept), write(ids + timed)


def timing_path(metrics_file: Path) -> Path | None:
    """``metrics/<task>/<name>`` -> ``timings/<task>/<name>``; None for a file outside metrics/."""
    try:
        rel = Path(metrics_file).resolve().relative_to((Path.cwd() / METRICS_DIR).resolve())
    except ValueError:
        return None
    return TIMINGS_DIR / rel


def separate(files: list[Path], stage_file: Path | None = None, wall_seconds: float | None = None) -> None:
    """Move the timing entries of each metrics JSON / CSV in ``files`` to its path under timings/.

    ``stage_file`` (the stage's own metrics file) also gets ``wall_seconds`` in its timings file,
    written even when the stage wrote no metrics file. Each file is rewritten atomically, the
    timings first, so an interruption loses nothing."""
    for f in dict.fromkeys(Path(p) for p in files):
        target = timing_path(f)
        if target is None or not f.is_file() or f.suffix not in (".json", ".csv"):
            continue
        if f.suffix == ".json":
            quality, timing = split(json.loads(f.read_text()))
            if timing is None:
                continue
            write_json(target, timing)  # first: interrupted here, the metrics file still holds everything
            write_json(f, quality)
        else:
            quality_csv, timing_csv = _split_csv(f.read_text())
            if timing_csv is None:
                continue
            for path, text in ((target, timing_csv), (f, quality_csv)):
                path.parent.mkdir(parents=True, exist_ok=True)
                with atomic_path(path) as tmp:
                    tmp.write_text(text)
    if stage_file is not None and wall_seconds is not None:
        target = timing_path(stage_file)
        if target is not None:
            write_json(target, {**_read_json(target), "wall_seconds": wall_seconds})


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def load(root: Path = TIMINGS_DIR) -> dict[str, dict[str, Any]]:
    """``{task: {file stem: timing tree}}`` of every JSON under ``timings/``."""
    out: dict[str, dict[str, Any]] = {}
    for f in sorted(root.glob("*/*.json")):
        out.setdefault(f.parent.name, {})[f.stem] = _read_json(f)
    return out


def split_stage_name(name: str) -> tuple[str, str, str | None]:
    """(stage, task, method) of a dvc stage name: ``evaluate@peg_insertion`` (a per-task stage) or
    ``baseline@peg_insertion-bc`` (the task x method matrix; task names hold no '-'). A stage
    without an item (the report) has task ''."""
    stage, _, item = name.partition("@")
    task, _, method = item.partition("-")
    return stage, task, method or None


def stage_name(file_stem: str, task: str) -> str:
    """The dvc stage whose timings file is timings/<task>/<file_stem>.json: a matrix instance's file is
    named after its method (as its metrics file is), every other stage's after the stage."""
    from nodeil.methods import matrix_methods

    if file_stem in matrix_methods():
        return f"baseline@{task}-{file_stem}"
    return f"{file_stem}@{task}"


def stage_seconds(stages: list[str], root: Path = TIMINGS_DIR) -> dict[str, float]:
    """Each stage's (``stage@task``, ``baseline@task-method``) last wall time: from timings/, else
    from the committed snapshot."""
    committed = _read_json(STAGE_SECONDS)
    out = {}
    for name in stages:
        stage, task, method = split_stage_name(name)
        seconds = _read_json(root / task / f"{method or stage}.json").get("wall_seconds", committed.get(name))
        if isinstance(seconds, (int, float)):
            out[name] = float(seconds)
    return out


def snapshot(root: Path = TIMINGS_DIR, path: Path = STAGE_SECONDS) -> dict[str, float]:
    """Write every stage's wall time under ``root`` to ``path`` (sorted, rounded to 0.1 s)."""
    times = {stage_name(stage, task): round(float(t["wall_seconds"]), 1) for task, stages in load(root).items()
             for stage, t in stages.items() if isinstance(t.get("wall_seconds"), (int, float))}
    write_json(path, dict(sorted(times.items())))
    return times


def report(root: Path = TIMINGS_DIR, metrics_dir: Path = METRICS_DIR) -> Path:
    """``timings/README.md``: per-stage wall times, Table IV with its timing columns, env throughput."""
    from nodeil.report.tables import load_metrics, table4_rows, timing_rows

    timings = load(root)
    tasks = _task_order(list(timings))
    lines = ["# Timings of the last run of each stage (untracked; `python -m nodeil.pipeline.timings`)", "",
             "Stages may have run side by side (scripts/run.sh: two lanes), so a stage's time includes the other "
             "lane's load and the total is more than the run's wall time. Quote ratios measured side by side "
             "(benchmarks/), not these seconds: the machines are shared.", ""]
    stages = timing_rows(timings, tasks)
    root.mkdir(exist_ok=True)
    if len(stages):
        lines += ["## Per-stage wall time (s)", "", stages.to_markdown(index=False), ""]
        with atomic_path(root / "stage_times.csv") as tmp:  # benchmarks/bench_node.py's queue projection
            stages.to_csv(tmp, index=False)
    metrics = load_metrics(metrics_dir)  # the report stage's reader: Table IV's rows as the report builds them
    for t in tasks:
        if "table4" in metrics.get(t, {}) and "table4" in timings[t]:
            metrics[t]["table4"] = {**metrics[t]["table4"], **timings[t]["table4"]}
    t4 = table4_rows(metrics, tasks, with_times=True)
    if len(t4):
        lines += ["## Table IV with training and per-step inference times", "",
                  "Both dynamics models timed side by side in one process (the gp_il stage; Dynamic-NODE's "
                  "training time = its measured per-iteration time x its iterations).", "",
                  t4[["Task", "Dynamics", "train (s)", "step (ms)"]].to_markdown(index=False), ""]
    rates = [{"task": t, "stage": s, "key": k, "value": round(float(v), 2)}
             for t in tasks for s, tree in timings[t].items()
             for k, v in tree.items() if k.endswith("per_second") and isinstance(v, (int, float))]
    if rates:
        import pandas as pd

        lines += ["## Throughput", "", pd.DataFrame(rates).to_markdown(index=False), ""]
    out = root / "README.md"
    with atomic_path(out) as tmp:
        tmp.write_text("\n".join(lines))
    return out


def _task_order(tasks: list[str]) -> list[str]:
    """params.yaml's base.tasks order (the report's), then any other task, then "all" (the report stage)."""
    from nodeil.config import read_yaml

    try:
        order = list(read_yaml("params.yaml")["base"]["tasks"])
    except (OSError, KeyError, TypeError, ValueError):  # a ParamsError is a ValueError
        order = []
    rest = sorted(t for t in tasks if t not in order and t != "all")
    return [t for t in order if t in tasks] + rest + (["all"] if "all" in tasks else [])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m nodeil.pipeline.timings", description=__doc__.splitlines()[0])
    ap.add_argument("action", nargs="?", choices=["report", "snapshot"], default="report")
    args = ap.parse_args(argv)
    if args.action == "snapshot":
        times = snapshot()
        print(f"wrote {STAGE_SECONDS} ({len(times)} stages)")
    else:
        print(f"wrote {report()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
