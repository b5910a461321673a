"""maniskill: the demos as ManiSkill trajectories (ManiSkill's recorder), checked with its replay tool."""

from nodeil.io import write_json
from nodeil.maniskill import TRAJECTORY, export_demos, replay
from nodeil.stage import begin
from nodeil.tasks import get_task
from nodeil.tracking import start_run


def main() -> None:
    ctx = begin("maniskill")
    p, task = ctx.params, get_task(ctx.task_name)
    out = ctx.art("maniskill")
    with start_run(ctx.task_name, "maniskill", ctx.flat, ctx.hash) as run:
        summary = export_demos(task, ctx.art("demos"), out, p.demos.max_episode_steps, p.demos.action_noise,
                               p.demos.tail_steps if task.has_release_skill else 0, workers=p.demos.workers,
                               max_demos=p.maniskill.max_demos or None)
        n = p.maniskill.replay_check
        if n:
            # ManiSkill's tool as a user runs it: by actions (open loop from the seed, on one env it
            # reuses across episodes), then by env states (exact by construction: must all succeed)
            for mode, extra in (("actions", []), ("env_states", ["--use-env-states"])):
                replayed, ok = replay(out / TRAJECTORY, n, extra)
                summary[f"replay_{mode}_success"] = ok / max(replayed, 1)
                summary[f"replay_{mode}_episodes"] = float(replayed)
            if summary["replay_env_states_success"] < 1.0:
                raise SystemExit(f"maniskill: ManiSkill's replay tool replayed only {summary['replay_env_states_success']:.0%} "
                                 f"of {out / TRAJECTORY}'s first {n} episodes by env states; the export is broken")
        write_json(ctx.metrics_path("maniskill"), summary)
        run.log_metrics(summary)
        run.log_artifact(out / TRAJECTORY.replace(".h5", ".json"))
    ctx.done([out, ctx.metrics_path("maniskill")])


if __name__ == "__main__":  # spawned workers re-import this module
    main()
