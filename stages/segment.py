"""segment: split every demo into skills (paper Sec. IV-B) and draw the seeded train/test splits."""

import numpy as np

from nodeil.data.demos import load_demos
from nodeil.data.segment import make_splits, segment_demo
from nodeil.pipeline.io import write_json
from nodeil.pipeline.stage import begin
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task


def main() -> None:
    ctx = begin("segment")
    p, task = ctx.params, get_task(ctx.task_name)
    demos = load_demos(ctx.art("demos"), task)
    out = ctx.art("segment")
    with start_run(ctx.task_name, "segment", ctx.flat, ctx.hash) as run:
        bounds = []
        for i, d in enumerate(demos):
            try:
                bounds.append(segment_demo(task, d.states, d.actions, p.segment.gripper_settle_tol,
                                           p.segment.distance_threshold, p.segment.min_segment_steps))
            except ValueError as e:
                raise SystemExit(f"segment: demo traj_{i} (seed {d.seed}) in {ctx.art('demos')}/trajectory.h5: "
                                 f"{e}") from None
        splits = make_splits(len(demos), p.base.n_splits, p.base.train_fraction, p.base.val_fraction, p.base.seed)
        lengths = np.array([[b - a for a, b in bb] for bb in bounds])
        summary = {f"{name}_steps_mean": float(lengths[:, k].mean()) for k, name in enumerate(task.skills)}
        summary.update({f"{name}_steps_min": int(lengths[:, k].min()) for k, name in enumerate(task.skills)})
        write_json(out / "segments.json", {"skills": list(task.skills), "rule": task.segmentation_rule,
                                           "bounds": bounds, "seeds": [d.seed for d in demos]})
        write_json(out / "splits.json", splits)
        write_json(ctx.metrics_path("segment"), summary)
        run.log_metrics(summary)
        run.log_artifact(out / "segments.json")
        run.log_artifact(out / "splits.json")
    ctx.done([out / "segments.json", out / "splits.json"])


if __name__ == "__main__":
    main()
