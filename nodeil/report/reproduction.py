"""The reproduction protocol's pieces, gathered: ``python -m nodeil.report.reproduction [ROOT]``.

``scripts/reproduce.sh --only STAGE [--tag T] <task>`` leaves one directory per task and stage under
``reproduction/<task>/<stage>[-<tag>]/metrics/``, each from its own run (tasks in different sessions,
rungs added after a task's ladder ran). This reads every ladder piece of every task and writes
``reproduction/ladder.{md,csv}`` and ``reproduction/fig_ladder.png``: the departure ladder of all
the tasks run so far, through the report stage's own table and figure code.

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
from nodeil.report.piece import write_ladder_section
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
    pieces = sorted(p for p in task_dir.glob("ladder*") if (p / "metrics" / "ladder.json").is_file())
    pieces.sort(key=lambda p: p.name != "ladder")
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


def write(root: Path = Path("reproduction")) -> str:
    order = list(TASK_LABELS) + [t for t in task_names() if t not in TASK_LABELS]  # the paper's task order
    metrics = {t: m for t in order if (m := merged_ladder(root / t))}
    md = write_ladder_section(metrics, list(metrics), root)
    if md:  # the method's claim, in one sentence with its intervals, under the table
        claim = dynamics_claim(metrics, list(metrics), [])
        with atomic_path(root / "ladder.md") as tmp:
            tmp.write_text((root / "ladder.md").read_text() + "\n" + claim + "\n")
        md += "\n" + claim + "\n"
    return md


if __name__ == "__main__":
    md = write(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("reproduction"))
    print(md or "no ladder pieces under reproduction/")
