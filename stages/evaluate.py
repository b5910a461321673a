"""evaluate: closed-loop MPC on every split's test episodes for every method; per-episode records."""

from pathlib import Path

from nodeil.evaluate.rollout import RolloutOptions
from nodeil.evaluate.run import finish_rollouts, record_rollouts, submit_evaluation
from nodeil.experiments.videos import render_video_job
from nodeil.methods import artifact_map, load_policy
from nodeil.pipeline.pool import JobPool
from nodeil.pipeline.stage import begin, training_data
from nodeil.tasks import get_task


def main() -> None:
    ctx = begin("evaluate")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, bounds, splits = training_data(ctx, task)
    out = ctx.art("evaluate")
    artifacts = artifact_map(ctx.task_artifacts, p.evaluate.methods)  # what each method's record loads
    test_seeds = {s["split"]: [demos[i].seed for i in s["test"]][: p.evaluate.episodes_per_split or None]
                  for s in splits}
    opts = RolloutOptions.from_params(p, demos)
    for method in p.evaluate.methods:  # a broken checkpoint fails here, not after the other methods' episodes
        load_policy(method, artifacts, task, splits[0]["split"])
    with JobPool(p.evaluate.workers) as pool:  # every (method, split) job queued at once on one pool
        video_job = None
        if p.evaluate.video_episodes:  # first in the queue: one worker renders while the other evaluates
            video_job = pool.submit(render_video_job, task.name, p.evaluate.methods[0],
                                    {k: str(v) for k, v in artifacts.items()},
                                    test_seeds[0][: p.evaluate.video_episodes], opts, str(out))
        pending = {m: submit_evaluation(pool, task.name, m, artifacts, test_seeds, opts, seed=p.base.seed)
                   for m in p.evaluate.methods}
        results = {m: job.result() for m, job in pending.items()}
        videos = [Path(v) for v in video_job.result()] if video_job is not None else []
    episodes_csv, summary = record_rollouts(ctx, results)
    finish_rollouts(ctx, episodes_csv, summary, summary, videos)


if __name__ == "__main__":
    main()
