"""The reproduction protocol's pieces, gathered: ``python -m nodeil.report.reproduction [ROOT]``.

``scripts/reproduce.sh --only STAGE [--tag T] <task>`` leaves one directory per task and stage under
``reproduction/<task>/<stage>[-<tag>]/metrics/``, each from its own run (tasks in different sessions,
rungs added after a task's ladder ran). This reads every ladder piece of every task and writes
``reproduction/ladder.{md,csv}`` and ``reproduction/fig_ladder.png``: the departure ladder of all
the tasks run so far, through the report stage's own table and figure code. It reads every task's
sweep pieces (``reproduction/<task>/sweep/``, then ``sweep-<tag>/``: a task's sweep split by train demos
over sessions) the same way and writes Figure 5 over the tasks swept so far:
``reproduction/fig5_data_efficiency.{png,md,csv}``.

A sweep piece holds the points below the full train set. The full train set's point is the task's
whole reproduction run (``reproduction/<task>/metrics/``, its evaluate and ablate stages) where that
run rolled NODE-IL out on the sweep's own test episodes and ran the validate stage (code of
2026-12-21 on: every method given the same inputs); otherwise the point is left out, and the note
says so. The note quotes each run's wall_time.txt, which names its code.

A task's later pieces add rungs to its first; the default row is the first piece's (the validate
stage's NODE-IL on the ladder's seeds). A later piece must hold the same seeds, and, when its
validate stage reran on newer code, the same NODE-IL outcomes on them; otherwise its rungs are not
on a like-for-like footing and this refuses them, naming the piece.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pandas as pd

from nodeil.methods import studied
from nodeil.pipeline.io import atomic_path
from nodeil.report.piece import PAPER_FIG5_CLAIM, write_ladder_section, write_sweep_section
from nodeil.report.tables import TASK_LABELS, dynamics_claim, load_metrics
from nodeil.tasks import task_names


def _piece_metrics(piece: Path, task: str) -> dict[str, Any]:
    """One piece's metrics as load_metrics gives them for ``task`` (its files sit flat in metrics/)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / task).symlink_to((piece / "metrics").resolve())
        return load_metrics(Path(tmp)).get(task, {})


def _outcomes(m: dict[str, Any]) -> pd.DataFrame:
    v = m["validate_episodes"]
    return v[v.method == studied().name][["split", "seed", "success"]].reset_index(drop=True)


def merged_ladder(task_dir: Path) -> dict[str, Any]:
    """The task's ladder pieces (``ladder``, then ``ladder-*`` by name) merged into one metrics dict:
    rungs of later pieces added to the first's; {} where the task has no ladder piece."""
    pieces = _pieces(task_dir, "ladder")
    if not pieces:
        return {}
    base = _piece_metrics(pieces[0], task_dir.name)
    ladder, episodes = dict(base["ladder"]), [base["ladder_episodes"]]
    for piece in pieces[1:]:
        m = _piece_metrics(piece, task_dir.name)
        if m["ladder"]["seeds"] != ladder["seeds"]:
            raise ValueError(f"{piece}: its ladder ran on other seeds than {pieces[0]}'s; rerun it on the same splits")
        if not _outcomes(m).equals(_outcomes(base)):
            raise ValueError(f"{piece}: its validate stage's NODE-IL outcomes differ from {pieces[0]}'s on the same "
                             f"seeds (other code or params): its rungs are not comparable with that default")
        # a rung rerun later: the later run counts, whichever earlier piece (or pieces) ran it
        again = set(m["ladder_episodes"].rung)
        episodes = [e[~e.rung.isin(again)] for e in episodes]
        ladder.update({k: v for k, v in m["ladder"].items() if isinstance(v, dict) and "changes" in v})
        ladder["not_run"] = m["ladder"].get("not_run", {})
        episodes.append(m["ladder_episodes"])
    return {"ladder": ladder, "ladder_episodes": pd.concat(episodes, ignore_index=True),
            "validate_episodes": base["validate_episodes"]}


def _run_line(run_dir: Path) -> str:
    """What a run's wall_time.txt says of it (its task, stage, time and code), or that it says nothing."""
    f = run_dir / "wall_time.txt"
    return f.read_text().strip() if f.is_file() else f"{run_dir}: no wall_time.txt"


def _test_pairs(episodes: pd.DataFrame) -> set[tuple[int, int]]:
    rows = episodes[episodes.method == studied().name]
    return set(zip(rows["split"].astype(int), rows["seed"].astype(int)))


def _pieces(task_dir: Path, stage: str) -> list[Path]:
    """The task's pieces of ``stage`` (those holding metrics/<stage>.json): ``<stage>`` first, then
    ``<stage>-*`` by name (run in later sessions: rungs added to a ladder, a sweep split by train demos)."""
    pieces = sorted(p for p in task_dir.glob(f"{stage}*") if (p / "metrics" / f"{stage}.json").is_file())
    return sorted(pieces, key=lambda p: p.name != stage)


def _sweep_demos(sweep: dict[str, Any]) -> str:
    counts = sorted({int(n) for points in sweep["points"].values() for n in points})
    return ", ".join(str(n) for n in counts)


def merged_sweep(task_dir: Path) -> tuple[dict[str, Any], list[str]]:
    """The task's sweep pieces merged (a point a later piece reran counts from that piece), with the
    full train set's point from the task's whole run where that run's NODE-IL episodes are the sweep's
    test episodes: (metrics as load_metrics gives them, the note's sentences on where the points came
    from); ({}, []) where the task has no sweep piece. A piece of another full train set or on other test
    episodes (other demos or splits) is refused, naming the piece."""
    pieces = _pieces(task_dir, "sweep")
    if not pieces:
        return {}, []
    task = task_dir.name
    label = TASK_LABELS.get(task, task)
    sweep: dict[str, Any] = {}
    tests: set[tuple[int, int]] | None = None  # the (split, seed) pairs every point rolls out
    notes = []
    for piece in pieces:
        m = _piece_metrics(piece, task)["sweep"]
        if sweep and m["full_train"] != sweep["full_train"]:
            raise ValueError(f"{piece}: its full train set is {m['full_train']} demos, {pieces[0]}'s "
                             f"{sweep['full_train']}: other demos or splits; rerun it on the same protocol")
        eps = piece / "metrics" / "sweep_episodes.csv"
        if eps.is_file():
            pairs = _test_pairs(pd.read_csv(eps))
            if tests is not None and pairs != tests:
                raise ValueError(f"{piece}: it rolled out other test episodes than {pieces[0]} (other demos or "
                                 "splits): its points are not comparable; rerun it on the same protocol")
            tests = pairs
        sweep.setdefault("full_train", m["full_train"])
        points = sweep.setdefault("points", {})
        for method, by_demos in m["points"].items():
            points.setdefault(method, {}).update(by_demos)
        notes.append(f"{label}: at {_sweep_demos(m)} train demos, {_run_line(piece)}.")
    for points in sweep["points"].values():  # in train-demo order, whichever piece ran a point
        ordered = dict(sorted(points.items(), key=lambda kv: int(kv[0])))
        points.clear()
        points.update(ordered)
    metrics: dict[str, Any] = {"sweep": sweep}
    full = _piece_metrics(task_dir, task) if (task_dir / "metrics").is_dir() else {}
    if "evaluate_episodes" not in full or tests is None:
        notes.append("No whole run of the task: its full train set's point is not drawn.")
    elif "validate_episodes" not in full:
        # a run without the validate stage is older than the reviewer issue's code (2026-12-21), on which
        # every method gets the same inputs: its BC and GP-IL saw the state alone, the sweep's see (x, g)
        notes.append(f"Its whole run ({_run_line(task_dir)}) predates the validate stage, on older code (the baselines "
                     "saw the state alone): its full train set's point is not drawn; `bash scripts/reproduce.sh "
                     f"{task}` reruns it.")
    elif _test_pairs(full["evaluate_episodes"]) != tests:
        notes.append(f"Its whole run ({_run_line(task_dir)}) rolled out other test episodes than the sweep "
                     "(other demos or splits): its full train set's point is not drawn.")
    else:
        metrics.update({k: full[k] for k in ("evaluate", "ablate") if k in full})
        notes.append(f"At the full train set, its whole run: {_run_line(task_dir)}.")
    return metrics, notes


def write(root: Path = Path("reproduction")) -> str:
    order = list(TASK_LABELS) + [t for t in task_names() if t not in TASK_LABELS]  # the paper's task order
    metrics = {t: m for t in order if (m := merged_ladder(root / t))}
    md = write_ladder_section(metrics, list(metrics), root)
    if md:  # the method's claim, in one sentence with its intervals, under the table
        claim = dynamics_claim(metrics, list(metrics), [])
        with atomic_path(root / "ladder.md") as tmp:
            tmp.write_text((root / "ladder.md").read_text() + "\n" + claim + "\n")
        md += "\n" + claim + "\n"
    swept = {t: merged_sweep(root / t) for t in order}
    swept = {t: v for t, v in swept.items() if v[0]}
    if swept:
        full = ", ".join(sorted({str(m["sweep"]["full_train"]) for m, _ in swept.values()}))
        note = ("Rate over all episodes [95 % Wilson interval] and n, at the reproduction protocol: each point below "
                "the full train set retrains on a random subset of every split's train demos and rolls out every "
                "test episode of the split (stage sweep). " + " ".join(s for _, notes in swept.values() for s in notes)
                + f" The paper's Table II (★, 70 train demos) is drawn at our full train set ({full}: of the paper's "
                "70 train demos, 10 are our validation demos). " + PAPER_FIG5_CLAIM)
        md += "\n" + write_sweep_section({t: m for t, (m, _) in swept.items()}, list(swept), root, note)
    return md


if __name__ == "__main__":
    md = write(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("reproduction"))
    print(md or "no ladder or sweep pieces under reproduction/")
