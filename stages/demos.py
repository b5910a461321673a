"""demos: collect N expert demonstrations per task in ManiSkill's trajectory format."""

from nodeil.data.demos import save_demos
from nodeil.experts.collect import collect
from nodeil.pipeline.io import ensure_free_space, read_json, write_json
from nodeil.pipeline.stage import begin
from nodeil.pipeline.tracking import start_run
from nodeil.report.snapshots import render_demo_snapshots
from nodeil.tasks import get_task
from nodeil.tasks.base import ACTION_DIM


def main() -> None:
    ctx = begin("demos")
    p, task = ctx.params, get_task(ctx.task_name)
    d = p.demos.for_task(task.name)  # the task's own DART noise (demos.*_noise_per_task)
    expert = read_json(ctx.art("expert") / "expert.json", "expert summary")
    out = ctx.art("demos")
    # a full disk fails now, not after every episode is collected (minutes): float32 obs + actions
    # per step at the step limit, twice over (the file and its temporary, where they share a disk)
    ensure_free_space(out.parent, 2 * 4 * p.demos.n_demos * p.demos.max_episode_steps
                      * (task.state_dim + ACTION_DIM + 3),
                      "the demos stage")
    with start_run(ctx.task_name, "demos", ctx.flat, ctx.hash) as run:
        episodes, stats = collect(task, p.expert.source, p.demos.n_demos, p.demos.max_attempts,
                                  p.demos.max_episode_steps, seed_base=1000 + 100_000 * p.base.seed,
                                  rl_model_path=ctx.art("expert") / "rl_policy.pt",
                                  rl_control_mode=p.expert.rl.control_mode, min_success_rate=p.expert.min_success_rate,
                                  action_noise=d.action_noise, rotation_noise=d.rotation_noise,
                                  tail_steps=p.demos.tail_steps if task.has_release_skill else 0,
                                  workers=p.demos.workers)
        save_demos(out, task, episodes, task.env_id, p.demos.max_episode_steps, p.expert.source)
        stats["mean_length"] = sum(len(e.actions) for e in episodes) / len(episodes)
        stats["expert_check_success_rate"] = expert["success_rate"]
        snaps = [ctx.metrics_path("demos").with_name(f"snapshot_{w}.png") for w in ("initial", "final")]
        stats["snapshot_replay_success"] = float(render_demo_snapshots(task, episodes[0].seed, episodes[0].actions,
                                                                       *snaps))
        run.log_metrics(stats)
        write_json(ctx.metrics_path("demos"), stats)
        run.log_artifact(out / "trajectory.json")
        for snap in snaps:
            run.log_artifact(snap)
    ctx.done([out, ctx.metrics_path("demos"), *snaps])


if __name__ == "__main__":
    main()
