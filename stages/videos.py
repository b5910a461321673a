"""videos: every method's rollouts on film, a success and a failure each, and a contact sheet."""

import pandas as pd

from nodeil.evaluate.rollout import RolloutOptions
from nodeil.experiments.videos import contact_sheet, film_job, pick_episodes, stride_for, summary
from nodeil.methods import artifact_map
from nodeil.methods import labels as method_labels
from nodeil.pipeline.io import write_json
from nodeil.pipeline.pool import JobPool
from nodeil.pipeline.stage import begin, training_data
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task


def main() -> None:
    ctx = begin("videos")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, _, _ = training_data(ctx, task)
    out = ctx.art("videos")
    out.mkdir(parents=True, exist_ok=True)
    episodes = pd.read_csv(ctx.metrics_path("evaluate").with_name("evaluate_episodes.csv"))
    picks = pick_episodes(episodes, p.videos.methods)
    opts = RolloutOptions.from_params(p, demos)
    stride = stride_for(opts.max_steps, p.videos.max_frames)
    artifacts = {k: str(v) for k, v in artifact_map(ctx.task_artifacts, p.videos.methods).items()}
    with JobPool(p.evaluate.workers) as pool:  # the longest (failures: up to the step limit) first
        jobs = [pool.submit(film_job, task.name, pk["method"], artifacts, pk, opts, stride, p.videos.sheet_frames,
                            str(out))
                for pk in sorted(picks, key=lambda pk: -pk["evaluate_length"])]
        records = [j.result() for j in jobs]
    order = {(pk["method"], pk["outcome"]): i for i, pk in enumerate(picks)}
    records.sort(key=lambda r: order[(r["method"], r["outcome"])])
    sheet = ctx.metrics_path("videos").with_suffix(".png")
    contact_sheet(records, f"{task.name}: every method's test rollouts, a success and a failure each where evaluate "
                           f"had both (filmed every {'step' if stride == 1 else f'{stride} steps'}, first to last "
                           "state; under each, a close-up of the target)", sheet, method_labels())
    metrics = {"stride": stride, **summary(records)}
    write_json(ctx.metrics_path("videos"), metrics)
    for r in records:
        print(f"[videos:{task.name}] {r['method']} {r['outcome']}: split {r['split']} seed {r['seed']} -> {r['video']} "
              f"(filmed {'success' if r['filmed_success'] else 'failure'} in {r['filmed_length']} steps; evaluate: "
              f"{'success' if r['evaluate_success'] else 'failure'} in {r['evaluate_length']})")
    with start_run(task.name, "videos", ctx.flat, ctx.hash) as run:
        run.log_metrics({"videos": metrics["videos"], "differs_from_evaluate": metrics["differs_from_evaluate"]})
        run.log_artifact(sheet)
        for r in records:
            run.log_artifact(out / r["video"])
    ctx.done([out, ctx.metrics_path("videos"), sheet])


if __name__ == "__main__":  # spawned workers re-import this module
    main()
