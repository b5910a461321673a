"""One stage's piece of a report, for one task: ``python -m nodeil.report.piece TASK STAGE OUT_DIR``.

``scripts/reproduce.sh --only STAGE`` runs one stage (and what it needs) at the reproduction
protocol; this writes that stage's table and figure from ``metrics/`` beside the copied metrics.
Stages without a piece of their own get the copied metrics alone.
"""

from __future__ import annotations

import sys
from pathlib import Path

from nodeil.report.figures import fig_curves
from nodeil.report.tables import CURVES_NOTE, METHOD_LABELS, TASK_LABELS, _write, curve_rows, load_metrics


def write_piece(task: str, stage: str, out: Path, metrics_dir: Path = Path("metrics")) -> list[Path]:
    metrics = load_metrics(metrics_dir)
    if stage != "curves" or "curves" not in metrics.get(task, {}):
        return []
    _write(curve_rows(metrics, [task]), out, "curves", "Baselines' learning curves (stage curves)",
           CURVES_NOTE + " ![curves](fig_curves.png)")
    fig_curves({task: metrics[task]["curves"]}, TASK_LABELS, METHOD_LABELS, out / "fig_curves.png")
    return [out / "curves.md", out / "curves.csv", out / "fig_curves.png"]


if __name__ == "__main__":
    if len(sys.argv) != 4:
        raise SystemExit(__doc__.splitlines()[0])
    write_piece(sys.argv[1], sys.argv[2], Path(sys.argv[3]))
