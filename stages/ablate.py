"""ablate: the studied method (NODE-IL) under Gaussian observation noise, and without its dynamics
model (Table V, Fig. 6).

The method is the record with ``studied=True`` (``nodeil.methods.studied``): the paper's ablations
are of its method alone. "w/o Dynamic-NODE" (its record's ``without_dynamics``) trains the same
Control-NODE with the same data and budget, but its loss compares the predicted action sequence with
the demonstrated one (no dynamics model in the loop).
"""

import pandas as pd

from nodeil.evaluate.rollout import RolloutOptions
from nodeil.evaluate.run import submit_evaluation, summarize
from nodeil.methods import artifact_map, method_inputs, studied
from nodeil.pipeline.io import atomic_path, write_json
from nodeil.pipeline.pool import JobPool
from nodeil.pipeline.stage import begin, training_data
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task


def main() -> None:
    ctx = begin("ablate")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, bounds, splits = training_data(ctx, task)
    out = ctx.art("ablate")
    cap = p.ablate.episodes_per_split or p.evaluate.episodes_per_split or None
    test_seeds = {s["split"]: [demos[i].seed for i in s["test"]][:cap] for s in splits[: p.ablate.splits]}
    opts = RolloutOptions.from_params(p, demos)
    method = studied()
    full = artifact_map(ctx.task_artifacts, [method.name])
    variants = [(f"noise_sigma={s:g}", full, s) for s in p.ablate.noise_sigmas]
    summary, rows = {}, []
    with JobPool(p.evaluate.workers) as pool:
        # w/o Dynamic-NODE trains on one worker while the noise variants evaluate on the other
        wo = out / "control_wo_dynamics.pt"
        # only the ablated splits: members are (split, skill) in order, so the first splits keep their indices
        training = None
        if p.ablate.without_dynamics and method.without_dynamics is not None:
            wo_task, view = method_inputs(p, task, method.without_dynamics_reads)
            training = pool.submit(method.without_dynamics, wo_task, demos, bounds, splits[: p.ablate.splits], view,
                                   p.base.seed, wo)
        pending = {name: submit_evaluation(pool, task.name, method.name, arts, test_seeds, opts, sigma=sigma,
                                           seed=p.base.seed + 1) for name, arts, sigma in variants}
        if training is not None:
            wo_arts = training.result()
            variants.insert(0, ("w/o Dynamic-NODE", wo_arts, 0.0))
            pending["w/o Dynamic-NODE"] = submit_evaluation(pool, task.name, method.name, wo_arts, test_seeds,
                                                            opts, seed=p.base.seed + 1)
        results = {name: pending[name].result() for name, _, _ in variants}
    for name, _, sigma in variants:
        per_split = results[name]
        summary[name] = {**summarize(per_split), "noise_sigma": sigma}
        rows += [{"variant": name, "split": k, **r.to_dict()} for k, recs in per_split.items() for r in recs]
        with start_run(task.name, "ablate", ctx.flat, ctx.hash, extra_tags={"variant": name}) as run:
            run.log_metrics(summary[name])
    episodes_csv = ctx.metrics_path("ablate").with_name("ablate_episodes.csv")
    with atomic_path(episodes_csv) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False)
    write_json(ctx.metrics_path("ablate"), summary)
    ctx.done([episodes_csv, ctx.metrics_path("ablate")])


if __name__ == "__main__":  # spawned evaluation workers re-import this module
    main()
