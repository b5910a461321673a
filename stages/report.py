"""report: regenerate reports/ from the metrics files alone (ours beside the paper's numbers).

No timings: they live in timings/ (nodeil.pipeline.timings), so the same metrics give the same reports, byte
for byte."""

from pathlib import Path

from nodeil.pipeline.io import atomic_path, write_json
from nodeil.pipeline.stage import begin
from nodeil.pipeline.tracking import start_run
from nodeil.report.figures import fig4_errors, fig6_noise
from nodeil.report.piece import PAPER_FIG5_CLAIM, write_curves_section, write_ladder_section, write_sweep_section
from nodeil.report.snapshots import fig3_grid
from nodeil.report.tables import (
    ABLATION_NOTE,
    BOOTSTRAP,
    FAILURE_NOTE,
    METHOD_LABELS,
    PM,
    SKILL_NOTE,
    TASK_LABELS,
    VALIDATION_NOTE,
    WILSON,
    _write,
    ablation_rows,
    budget_note,
    contradiction_section,
    failure_rows,
    fresh_note,
    fresh_rows,
    load_metrics,
    paper_tables,
    same_episodes_success,
    skill_rows,
    summary_metrics,
    table4_rows,
    table_rows,
    validation_rows,
)
from nodeil.tasks import get_task

#: the report's one metrics file, at the top level so that `dvc exp show`'s columns stay short
SUMMARY = Path("summary.json")


def main() -> None:
    ctx = begin("report")
    p = ctx.params
    out = Path("reports")
    out.mkdir(exist_ok=True)
    metrics = load_metrics(Path("metrics"))
    tasks = p.base.tasks
    hp = [t for t in tasks if get_task(t).high_precision]
    ablated = [t for t in hp if "ablate" in metrics.get(t, {})]
    md = []
    md.append(_write(table_rows(metrics, "success_rate", "table2_success", tasks, 2, mark_budget=True), out,
                     "table2_success", "Table II — success rate", f"{PM}. {WILSON}. {budget_note(metrics, tasks)}"))
    md.append(_write(fresh_rows(metrics, tasks), out, "table2_fresh", "Table II on fresh seeds",
                     fresh_note(metrics, tasks)))
    md.append(_write(validation_rows(metrics, tasks), out, "validation", "Validation rollouts (NODE-IL; what chose the "
                     "departures)", VALIDATION_NOTE))
    md.append(_write(failure_rows(metrics, tasks), out, "failures", "How the test episodes ended", FAILURE_NOTE))
    curves_md = write_curves_section(metrics, tasks, out)  # curves.{md,csv}, fig_curves.png
    if curves_md:
        md.append(curves_md)
    skills = skill_rows(metrics, tasks)
    if len(skills):
        md.append(_write(skills, out, "skills", "Skill-only success", SKILL_NOTE))
    md.append(_write(table_rows(metrics, "translation_error_m", "table3_translation_error_m", hp, 3), out,
                     "table3_translation_error", "Table III — translation error (m), high-precision tasks",
                     f"{PM}. {BOOTSTRAP}."))
    t4 = table4_rows(metrics, tasks)
    if len(t4):
        md.append(_write(t4, out, "table4_dynamics", "Table IV — Dynamic-NODE vs GP dynamics", PM + ". Open-loop: "
                         "each model rolls the recorded actions of the held-out test demos over 8-step windows. "
                         "Closed-loop: the evaluate stage. Training and per-step inference times, measured side by "
                         "side in one process, are in timings/README.md (`python -m nodeil.pipeline.timings`): "
                         "timings differ on every run, so no tracked file holds them."))
    md.append(_write(ablation_rows(metrics, ablated), out, "table5_ablation", "Table V — ablation", ABLATION_NOTE))
    ladder_md = write_ladder_section(metrics, tasks, out)
    if ladder_md:
        md.append(ladder_md)
    episodes = {t: metrics[t]["evaluate_episodes"] for t in hp}  # Fig. 4: as the paper's
    fig3_grid({t: (Path("metrics") / t / "snapshot_initial.png", Path("metrics") / t / "snapshot_final.png")
               for t in tasks},
              TASK_LABELS, out / "fig3_tasks.png")
    fig5_md = write_sweep_section(
        metrics, tasks, out,
        f"Rate over all episodes [95 % Wilson interval] and n. Points below the full train set retrain on "
        f"{p.sweep.splits} split(s) and roll out {p.sweep.episodes_per_split or 'all'} test episode(s) "
        "per split; the full train set's point is the evaluate stage (NODE-IL w/o Dynamic-NODE: the "
        "ablate stage). " + PAPER_FIG5_CLAIM)
    fig4_errors(episodes, out / "fig4_errors.png", TASK_LABELS, METHOD_LABELS)
    fig6_noise({t: metrics[t]["ablate"] for t in ablated}, {t: same_episodes_success(metrics, t) for t in ablated},
               paper_tables()["table5_ablation"], out / "fig6_noise.png", TASK_LABELS)
    sheets = []  # each task's contact sheet of its videos stage (metrics/<task>/videos.png)
    for t in tasks:
        src = Path("metrics") / t / "videos.png"
        if src.exists():
            with atomic_path(out / f"videos_{t}.png") as tmp:
                tmp.write_bytes(src.read_bytes())
            v = metrics.get(t, {}).get("videos", {})
            sheets.append(f"![{TASK_LABELS.get(t, t)}: rollout videos](videos_{t}.png)\n\n{TASK_LABELS.get(t, t)}: "
                          f"{v.get('videos', 0)} videos in `artifacts/{t}/videos/`, "
                          f"{v.get('differs_from_evaluate', 0)} of them ending otherwise than the evaluate stage's "
                          "episode of the same seed (a video re-runs its episode on a fresh env).\n")
    geometry = "Peg Insertion uses the paper's geometry (25 mm peg face, 34 mm hole) via NodeilPegInsertionSide-v1."
    readme = (f"# Results — profile `{p.base.profile}`\n\nGenerated by `dvc repro` (stage `report`) from `metrics/` "
              f"only; nothing here is typed by hand. Profile `{p.base.profile}`: {p.demos.n_demos} demos per task, "
              f"{p.base.n_splits} random splits with train fraction {p.base.train_fraction}, dynamics "
              f"{p.dynamics.optim.iterations} / control {p.control.optim.iterations} iterations, solver "
              f"{p.control.solver.method} (adjoint: {p.control.solver.adjoint}).\n\n± is the {PM}; [ ] a 95 % interval "
              "over all n episodes: Wilson for success rates, a percentile bootstrap of the mean for errors "
              f"(definitions under each table). {geometry} Observation noise σ is in units of each state dimension's "
              "training std.\n\n" + contradiction_section(metrics, tasks, ablated)
              + "\n## Tables and figures\n\n![Figure 3](fig3_tasks.png)\n\n" + "\n".join(md)
              + "\n![Figure 4](fig4_errors.png)\n\n" + fig5_md
              + "\n![Figure 6](fig6_noise.png)\n\n"
              + "![Baselines' learning curves](fig_curves.png)\n"
              + ("\n## Rollout videos: a success and a failure of every method (stage videos)\n\n" + "\n".join(sheets)
                 if sheets else ""))
    with atomic_path(out / "README.md") as tmp:
        tmp.write_text(readme)
    write_json(SUMMARY, summary_metrics(metrics, tasks))
    with start_run("all", "report", ctx.flat, ctx.hash) as run:
        for f in ("README.md", "table2_success.csv", "table2_fresh.csv", "fig5_data_efficiency.csv", "fig3_tasks.png",
                  "fig4_errors.png",
                  "fig5_data_efficiency.png", "fig6_noise.png", "fig_curves.png"):
            run.log_artifact(out / f)
    ctx.done([out, SUMMARY])


if __name__ == "__main__":
    main()
