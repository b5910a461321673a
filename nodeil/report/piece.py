"""One stage's piece of a report, for one task: ``python -m nodeil.report.piece TASK STAGE OUT_DIR``.

``scripts/reproduce.sh --only STAGE`` runs one stage (and what it needs) at the reproduction
protocol; this writes that stage's table and figure from ``metrics/`` beside the copied metrics.
Stages without a piece of their own get the copied metrics alone.
"""

from __future__ import annotations

import sys
from pathlib import Path

from nodeil.report.figures import fig_curves, fig_ladder
from nodeil.report.tables import (
    CURVES_NOTE,
    METHOD_LABELS,
    TASK_LABELS,
    _write,
    curve_rows,
    ladder_note,
    ladder_rows,
    ladder_successes,
    load_metrics,
)


def write_curves_section(metrics: dict, tasks: list[str], out: Path) -> str:
    """The learning curves' table (``curves.{md,csv}``, when any task has curves) and figure
    (``fig_curves.png``) under ``out``; the table's markdown ("" without curves). The report stage
    and a reproduction piece both write their curves through this."""
    rows = curve_rows(metrics, tasks)
    md = (_write(rows, out, "curves", "Baselines' learning curves (stage curves)", CURVES_NOTE
                 + " ![curves](fig_curves.png)") if len(rows) else "")
    fig_curves({t: metrics.get(t, {}).get("curves") for t in tasks}, TASK_LABELS, METHOD_LABELS, out / "fig_curves.png")
    return md


def write_ladder_section(metrics: dict, tasks: list[str], out: Path) -> str:
    """The departure ladder's table (``ladder.{md,csv}``) and figure (``fig_ladder.png``) under ``out``
    for the tasks that have a ladder; its markdown ("" when none has). Used by the report stage and by
    a reproduction piece alike."""
    laddered = [t for t in tasks if ladder_successes(metrics, t)]
    if not laddered:
        return ""
    md = _write(ladder_rows(metrics, laddered), out, "ladder", "The departure ladder (validation rollouts)",
                ladder_note(metrics, laddered)) + "\n![The departure ladder](fig_ladder.png)\n"
    fig_ladder({t: {r: (s.rate, *s.interval) for r, s in ladder_successes(metrics, t).items()} for t in laddered},
               TASK_LABELS, out / "fig_ladder.png")
    return md


def write_piece(task: str, stage: str, out: Path, metrics_dir: Path = Path("metrics")) -> list[Path]:
    metrics = load_metrics(metrics_dir)
    if stage == "ladder" and write_ladder_section(metrics, [task], out):
        return [out / "ladder.md", out / "ladder.csv", out / "fig_ladder.png"]
    if stage != "curves" or "curves" not in metrics.get(task, {}):
        return []
    write_curves_section(metrics, [task], out)
    return [out / "curves.md", out / "curves.csv", out / "fig_curves.png"]


if __name__ == "__main__":
    if len(sys.argv) != 4:
        raise SystemExit(__doc__.splitlines()[0])
    write_piece(sys.argv[1], sys.argv[2], Path(sys.argv[3]))
