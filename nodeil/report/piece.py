"""One stage's piece of a report, for one task: ``python -m nodeil.report.piece TASK STAGE OUT_DIR``.

``scripts/reproduce.sh --only STAGE`` runs one stage (and what it needs) at the reproduction
protocol; this writes that stage's table and figure from ``metrics/`` beside the copied metrics.
Stages without a piece of their own get the copied metrics alone.
"""

from __future__ import annotations

import sys
from pathlib import Path

from nodeil.report.figures import fig5_data, fig5_data_efficiency, fig5_table, fig_curves, fig_ladder
from nodeil.report.tables import (
    CURVES_NOTE,
    METHOD_LABELS,
    TASK_LABELS,
    _write,
    curve_rows,
    dynamics_by_demos_sentence,
    ladder_note,
    ladder_rows,
    ladder_successes,
    load_metrics,
    paper_tables,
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


def write_sweep_section(metrics: dict, tasks: list[str], out: Path, note: str) -> str:
    """Figure 5 (``fig5_data_efficiency.png``) and its table (``fig5_data_efficiency.{md,csv}``) under
    ``out``: each task's sweep points, and its full train set's point where ``metrics`` hold the
    evaluate (and ablate) stage's, beside the paper's Table II; ``note`` (what the points ran on) goes
    under the table, then the Dynamic-NODE-by-demos sentence. Returns the figure's and the table's
    markdown. The report stage and a reproduction piece both write Figure 5 through this."""
    paper = paper_tables()["table2_success"]
    fig5_data_efficiency(metrics, tasks, TASK_LABELS, out / "fig5_data_efficiency.png", METHOD_LABELS, paper)
    fig5 = fig5_data(metrics, tasks, METHOD_LABELS, paper)
    return "![Figure 5](fig5_data_efficiency.png)\n\n" + _write(
        fig5_table(fig5, TASK_LABELS, METHOD_LABELS), out, "fig5_data_efficiency",
        "Figure 5 as a table — success against train demos", note + " " + dynamics_by_demos_sentence(fig5))


#: the last sentence of Figure 5's note in the report and in the gathered reproduction figure
PAPER_FIG5_CLAIM = ("The paper prints no Fig. 5 numbers; it claims NODE-IL succeeds at 20 demos where BC, BCO and "
                    "GAIL are at zero.")

#: under a sweep piece's Figure 5: it holds the sweep's points only
SWEEP_PIECE_NOTE = ("Rate over all episodes [95 % Wilson interval] and n. Each point retrains on a random subset of "
                    "every split's train demos and rolls out that split's test episodes (stage sweep); the full "
                    "train set's point is the evaluate stage's, which this piece did not run.")


def write_piece(task: str, stage: str, out: Path, metrics_dir: Path = Path("metrics")) -> list[Path]:
    metrics = load_metrics(metrics_dir)
    if stage == "ladder" and write_ladder_section(metrics, [task], out):
        return [out / "ladder.md", out / "ladder.csv", out / "fig_ladder.png"]
    if stage == "sweep" and "sweep" in metrics.get(task, {}):
        write_sweep_section(metrics, [task], out, SWEEP_PIECE_NOTE)
        return [out / "fig5_data_efficiency.md", out / "fig5_data_efficiency.csv", out / "fig5_data_efficiency.png"]
    if stage != "curves" or "curves" not in metrics.get(task, {}):
        return []
    write_curves_section(metrics, [task], out)
    return [out / "curves.md", out / "curves.csv", out / "fig_curves.png"]


if __name__ == "__main__":
    if len(sys.argv) != 4:
        raise SystemExit(__doc__.splitlines()[0])
    write_piece(sys.argv[1], sys.argv[2], Path(sys.argv[3]))
