"""maniskill: the demos as ManiSkill trajectories (ManiSkill's recorder), checked with its replay tool."""

from nodeil.experiments.maniskill import TRAJECTORY, export_demos, replay
from nodeil.pipeline.io import write_json
from nodeil.pipeline.stage import begin
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task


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
            # reuses across episodes), then by env states. Neither is exact, so both rates are
            # reported, not required: by env states the tool (mani_skill 3.0.1,
            # trajectory/replay_trajectory.py) restores env_states[t] *after* step t, one record
            # behind the action, so its final success is a step simulated from the state two records
            # before the end. Beaker Filling's demos end on the first step at which its 32 spheres
            # come to rest, and on this machine's demos that lag failed 1 of 3 (2026-12-21; 3 of 3
            # on the 2026-12-18 machine's). What must hold exactly holds in export_demos: each
            # recorded episode reproduces its demo's states and actions bit for bit (or the stage fails,
            # ExportMismatchError); a tool that replays nothing fails below.
            for mode, extra in (("actions", []), ("env_states", ["--use-env-states"])):
                replayed, ok = replay(out / TRAJECTORY, n, extra)
                summary[f"replay_{mode}_success"] = ok / max(replayed, 1)
                summary[f"replay_{mode}_episodes"] = float(replayed)
                if replayed == 0:
                    raise SystemExit(f"maniskill: ManiSkill's replay tool replayed no episode of {out / TRAJECTORY} "
                                     f"by {mode}; the export is broken")
                if ok < replayed:
                    print(f"maniskill: ManiSkill's replay tool reproduced {ok} of {replayed} episodes by {mode} "
                          f"(reported, not required: see stages/maniskill.py)", flush=True)
        write_json(ctx.metrics_path("maniskill"), summary)
        run.log_metrics(summary)
        run.log_artifact(out / TRAJECTORY.replace(".h5", ".json"))
    ctx.done([out, ctx.metrics_path("maniskill")])


if __name__ == "__main__":  # spawned workers re-import this module
    main()
