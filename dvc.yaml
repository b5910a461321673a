# params_check -> expert -> demos -> segment -> dynamics -> control -> evaluate -> ablate -> report,
# per task in base.tasks (docs/pipeline.md draws the whole graph: baselines, validate, fresh, ladder,
# curves, sweep, videos, register, maniskill). Each stage declares the params keys it reads
# (nodeil.pipeline.stage.begin reads this list and logs / hashes the same keys to MLflow), so editing control.*
# reruns every stage that reads control or its checkpoint (tests/test_pipeline.py lists them); per-task
# stages declare base.seed (never base.tasks / torch_threads / profile). Written by hand; the keys of
# the stages that fit methods follow the method records (tests/test_structure.py compares them).
# Run cache: DVC saves a run in its run cache, and restores it without running when the same deps
# and params come back (a reverted edit, a repeated `dvc exp run`), only if every output it does not
# cache is a metric or a plot (dvc/stage/__init__.py, no_cache_outs). So the git-tracked files of a
# stage (metrics/: JSON metrics, per-episode CSVs, PNGs) are declared under metrics: or plots:, with
# their `dvc plots show` properties. Only register and report keep a plain uncached out
# (registry/<task>.json, reports/) and rerun, in seconds; tests/test_structure.py checks this.
stages:
  # First of all: params.yaml checked (schema + registries) before DVC deletes any stage's outputs;
  # every stage depends on its output, whose bytes never change (nodeil.registries.check_command)
  params_check:
    cmd: python -m nodeil.registries check
    deps:
    - nodeil/config.py
    - nodeil/registries.py
    - nodeil/experiments/ladder.py  # the rung names
    - nodeil/methods  # the method sections and names
    - nodeil/tasks    # the task names
    params:
    - params.yaml:    # the whole file: any edit reruns the check (seconds), nothing downstream
    outs:
    # persist: DVC leaves it in place while the check runs, so a failed check (a bad key) does not
    # leave every stage "changed" in dvc status until the next good run (it reruns in seconds
    # instead of coming back from the run cache, which persistent outputs are kept out of)
    - artifacts/params_check.txt:
        persist: true
  expert:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.expert --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/expert.py
      - nodeil/experts
      - nodeil/tasks
      - nodeil/envs
      params:
      - base.seed
      - expert
      - demos
      outs:
      - artifacts/${item}/expert
      metrics:
      - metrics/${item}/expert.json:
          cache: false
  demos:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.demos --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/demos.py
      - nodeil/experts
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/tasks
      - nodeil/envs
      - nodeil/data/demos.py
      - nodeil/report/snapshots.py
      - artifacts/${item}/expert
      params:
      - base.seed
      - expert
      - demos
      outs:
      - artifacts/${item}/demos
      plots:  # (git-tracked files are plots or metrics, never plain outs: see "Run cache" above)
      - metrics/${item}/snapshot_initial.png:
          cache: false
      - metrics/${item}/snapshot_final.png:
          cache: false
      metrics:
      - metrics/${item}/demos.json:
          cache: false
  maniskill:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.maniskill --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/maniskill.py
      - nodeil/experiments/maniskill.py
      - nodeil/experts
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/tasks
      - nodeil/envs
      - nodeil/data/demos.py
      - artifacts/${item}/demos
      params:
      - demos.max_episode_steps
      - demos.action_noise
      - demos.tail_steps
      - demos.workers
      - maniskill
      outs:
      - artifacts/${item}/maniskill
      metrics:
      - metrics/${item}/maniskill.json:
          cache: false
  segment:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.segment --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/segment.py
      - nodeil/data
      - nodeil/tasks    # skills, goals and the skill entry / exit rules (Task)
      - artifacts/${item}/demos
      params:
      - base.seed
      - base.n_splits
      - base.train_fraction
      - base.val_fraction
      - segment
      outs:
      - artifacts/${item}/segment
      metrics:
      - metrics/${item}/segment.json:
          cache: false
  # The fit steps of the method records that list steps of their own (Method.steps in
  # nodeil/methods/<method>.py), one per-task stage each, named as the step: NODE-IL's dynamics then
  # control (the paper's pipeline: the Dynamic-NODE, then the Control-NODE through it), GP-IL's gp_il.
  # Each declares base.seed and the keys its step reads (FitStep.reads, plus budgets for a method
  # with a learning-curve budget); tests/test_structure.py compares these lists with the records.
  dynamics:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.fit --task ${item} --step dynamics
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/fit.py
      - nodeil/tasks
      - nodeil/models
      - nodeil/train
      - nodeil/methods/__init__.py  # the method registry (the step, its params view)
      - nodeil/methods/node_il.py
      - nodeil/methods/base.py
      - nodeil/data
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      params:
      - base.seed
      - dynamics
      - control.action_frame
      outs:
      - artifacts/${item}/dynamics
      metrics:
      - metrics/${item}/dynamics.json:
          cache: false
  control:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.fit --task ${item} --step control
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/fit.py
      - nodeil/tasks
      - nodeil/models
      - nodeil/train
      - nodeil/methods/__init__.py  # the method registry (the step, its params view)
      - nodeil/methods/node_il.py
      - nodeil/methods/base.py
      - nodeil/data
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      - artifacts/${item}/dynamics
      params:
      - base.seed
      - inputs
      - control
      outs:
      - artifacts/${item}/control
      metrics:
      - metrics/${item}/control.json:
          cache: false
  # Baselines: one instance per (task, method of baseline.methods), baseline@<task>-<method>; each
  # fits one model per split on the segment stage's train splits through the method registry
  # (nodeil/methods/<method>.py; bco and gail interact with the simulator: nodeil/tasks, nodeil/envs).
  # Its params: the method's own section (${item.method}) and the other keys any matrix method's
  # record reads (bco and gail: the segment stage's two skill-tracking rules), checked against the records
  baseline:
    matrix:
      task: ${base.tasks}
      method: ${baseline.methods}
    cmd: python -m stages.fit --task ${item.task} --step ${item.method}
    deps:
    - artifacts/params_check.txt  # params.yaml checked first
    - stages/fit.py
    - nodeil/methods/__init__.py  # the method registry (fit_method, budgets.factor_per_task)
    - nodeil/methods/base.py
    - nodeil/methods/${item.method}.py
    - nodeil/methods/bc.py  # the MLP policy BCO and GAIL build on
    - nodeil/methods/regress.py
    - nodeil/methods/policy_env.py
    - nodeil/pipeline/pool.py  # GAIL's worker processes
    - nodeil/models
    - nodeil/train
    - nodeil/data
    - nodeil/tasks
    - nodeil/envs
    - artifacts/${item.task}/demos
    - artifacts/${item.task}/segment
    params:
    - base.seed
    - inputs
    - segment.gripper_settle_tol
    - segment.distance_threshold
    - ${item.method}
    - budgets
    outs:
    - artifacts/${item.task}/methods/${item.method}
    metrics:
    - metrics/${item.task}/${item.method}.json:
        cache: false
  gp_il:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.fit --task ${item} --step gp_il
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/fit.py
      - nodeil/methods/__init__.py  # budgets.factor_per_task
      - nodeil/methods/base.py
      - nodeil/tasks
      - nodeil/models
      - nodeil/train
      - nodeil/methods/node_il.py
      - nodeil/methods/gp_il.py
      - nodeil/data
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      - artifacts/${item}/dynamics
      params:
      - base.seed
      - inputs
      - gp_il
      - control
      - budgets
      outs:
      - artifacts/${item}/methods/gp_il
      metrics:
      - metrics/${item}/gp_il.json:
          cache: false
      - metrics/${item}/table4.json:
          cache: false
  evaluate:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.evaluate --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/evaluate.py
      - nodeil/evaluate
      - nodeil/experiments/videos.py  # the stage's rollout video
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/methods
      - nodeil/tasks
      - nodeil/envs
      - artifacts/${item}/segment
      - artifacts/${item}/control
      - artifacts/${item}/dynamics
      - artifacts/${item}/methods  # every baseline's model (nodeil.methods.artifact_map)
      params:
      - base.seed
      - segment
      - evaluate
      outs:
      - artifacts/${item}/evaluate
      plots:
      - metrics/${item}/evaluate_episodes.csv:
          cache: false
          title: "${item}: translation error of every test episode, every method (evaluate stage)"
          template: scatter
          x: seed
          y: translation_error_m
          y_label: translation error (m)
      metrics:
      - metrics/${item}/evaluate.json:
          cache: false
  validate:  # every tuned choice is made on these rollouts: validation demos + fresh seeds, never a test seed
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.validate --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/validate.py
      - nodeil/evaluate
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/methods
      - nodeil/experts  # the feedback expert picks the fresh seeds it solves
      - nodeil/tasks
      - nodeil/envs
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      - artifacts/${item}/control
      - artifacts/${item}/dynamics
      - artifacts/${item}/methods  # every baseline's model (nodeil.methods.artifact_map)
      params:
      - base.seed
      - demos.max_episode_steps
      - demos.tail_steps
      - segment
      - evaluate
      - validate
      plots:
      - metrics/${item}/validate_episodes.csv:
          cache: false
          title: "${item}: translation error of every validation episode (validate stage; never a test seed)"
          template: scatter
          x: seed
          y: translation_error_m
          y_label: translation error (m)
      metrics:
      - metrics/${item}/validate.json:
          cache: false
  fresh:  # Table II beyond the demo seeds: reported beside it, never used for a choice
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.fresh --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/fresh.py
      - nodeil/evaluate
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/methods
      - nodeil/experts  # the feedback expert picks the fresh seeds it solves
      - nodeil/tasks
      - nodeil/envs
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      - artifacts/${item}/control
      - artifacts/${item}/dynamics
      - artifacts/${item}/methods  # every baseline's model (nodeil.methods.artifact_map)
      params:
      - base.seed
      - demos.max_episode_steps
      - demos.tail_steps
      - segment
      - evaluate
      - fresh
      plots:
      - metrics/${item}/fresh_episodes.csv:
          cache: false
          title: "${item}: translation error of every fresh-seed episode, every method (fresh stage)"
          template: scatter
          x: seed
          y: translation_error_m
          y_label: translation error (m)
      metrics:
      - metrics/${item}/fresh.json:
          cache: false
  ladder:  # the departure ladder (nodeil.experiments.ladder): each departure back to the paper's value, on validate's seeds
    foreach: ${ladder.tasks}
    do:
      cmd: python -m stages.ladder --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/ladder.py
      - nodeil/experiments/ladder.py
      - nodeil/evaluate
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/methods
      - nodeil/models
      - nodeil/train
      - nodeil/data
      - nodeil/tasks
      - nodeil/envs
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      - artifacts/${item}/dynamics
      - artifacts/${item}/control
      - metrics/${item}/validate.json  # the seeds, and the default's row
      - metrics/${item}/validate_episodes.csv
      params:
      - base.seed
      - segment
      - inputs
      - dynamics
      - control
      - evaluate
      - ladder
      outs:
      - artifacts/${item}/ladder
      plots:
      - metrics/${item}/ladder_episodes.csv:
          cache: false
          title: "${item}: translation error of every ladder episode, every rung (validation seeds)"
          template: scatter
          x: seed
          y: translation_error_m
          y_label: translation error (m)
      metrics:
      - metrics/${item}/ladder.json:
          cache: false
  videos:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.videos --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/videos.py
      - nodeil/experiments/videos.py
      - nodeil/experiments/closeup.py  # the close-up camera
      - nodeil/evaluate
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/methods
      - nodeil/tasks
      - nodeil/envs
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      - artifacts/${item}/control
      - artifacts/${item}/dynamics
      - artifacts/${item}/methods  # every baseline's model (nodeil.methods.artifact_map)
      - metrics/${item}/evaluate_episodes.csv
      params:
      - base.seed
      - segment
      - evaluate
      - videos
      outs:
      - artifacts/${item}/videos
      plots:  # the contact sheet
      - metrics/${item}/videos.png:
          cache: false
      metrics:
      - metrics/${item}/videos.json:
          cache: false
  ablate:
    foreach: ${ablate.tasks}
    do:
      cmd: python -m stages.ablate --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/ablate.py
      - nodeil/evaluate
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/methods
      - nodeil/tasks
      - nodeil/envs
      - artifacts/${item}/segment
      - artifacts/${item}/control
      params:
      - base.seed
      - segment
      - inputs
      - control
      - evaluate
      - ablate
      outs:
      - artifacts/${item}/ablate
      plots:
      - metrics/${item}/ablate_episodes.csv:
          cache: false
          title: "${item}: translation error of every ablation episode, every variant (ablate stage)"
          template: scatter
          x: seed
          y: translation_error_m
          y_label: translation error (m)
      metrics:
      - metrics/${item}/ablate.json:
          cache: false
  skill_eval:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.skill_eval --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/skill_eval.py
      - nodeil/evaluate
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/methods
      - nodeil/experts
      - nodeil/tasks
      - nodeil/envs
      - artifacts/${item}/segment
      - artifacts/${item}/control
      - artifacts/${item}/dynamics
      params:
      - base.seed
      - segment
      - evaluate
      metrics:
      - metrics/${item}/skill_eval.json:
          cache: false
  curves:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.curves --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/curves.py
      - nodeil/experiments/curves.py
      - nodeil/evaluate
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/methods
      - nodeil/models
      - nodeil/train
      - nodeil/data
      - nodeil/tasks
      - nodeil/envs
      - nodeil/experts  # the feedback expert picks the validation seeds it solves
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      # factor 1 of each curve is the baseline stage's own model (Table II's), rolled out, not refit:
      # the models of curves.methods, named as their params sections are below
      - artifacts/${item}/methods/bc
      - artifacts/${item}/methods/bco
      - artifacts/${item}/methods/gail
      - artifacts/${item}/methods/gp_il
      - metrics/${item}/bc.json
      - metrics/${item}/bco.json
      - metrics/${item}/gail.json
      - metrics/${item}/gp_il.json
      params:
      - base.seed
      - demos.max_episode_steps
      - demos.tail_steps
      - segment
      - evaluate
      - curves
      - inputs
      - control
      - bc
      - bco
      - gail
      - gp_il
      - budgets
      outs:
      - artifacts/${item}/curves
      plots:
      - metrics/${item}/curves.csv:
          cache: false
          title: "${item}: the baselines' validation success against their budget (curves stage)"
          template: scatter
          x: budget
          y: success_rate
          x_label: budget (x the profile's; units in metrics/<task>/curves.json)
          y_label: validation success rate
      metrics:
      - metrics/${item}/curves.json:
          cache: false
  sweep:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.sweep --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/sweep.py
      - nodeil/experiments/sweep.py
      - nodeil/evaluate
      - nodeil/pipeline/pool.py  # the stage's worker processes
      - nodeil/methods
      - nodeil/models
      - nodeil/train
      - nodeil/data
      - nodeil/tasks
      - nodeil/envs
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      params:
      - base.seed
      - segment
      - evaluate
      - sweep
      - inputs
      - dynamics
      - control
      - bc
      - bco
      - gail
      - gp_il
      - budgets
      outs:
      - artifacts/${item}/sweep
      plots:
      - metrics/${item}/sweep_episodes.csv:
          cache: false
          title: "${item}: success of every sweep episode against the train demos (Fig. 5's sweep)"
          template: scatter
          x: n_train
          y: success
          y_label: success (0 / 1)
      metrics:
      - metrics/${item}/sweep.json:
          cache: false
  register:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.register --task ${item}
      deps:
      - artifacts/params_check.txt  # params.yaml checked first
      - stages/register.py
      - nodeil/pipeline/model_store.py
      - nodeil/methods
      - nodeil/models
      - nodeil/tasks
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      - artifacts/${item}/control
      - artifacts/${item}/methods  # every baseline's model (nodeil.methods.artifact_map)
      params:
      - base.seed
      - evaluate.methods
      outs:  # a plain uncached out: DVC never restores this stage from its run cache (it takes seconds)
      - registry/${item}.json:
          cache: false
  report:
    cmd: python -m stages.report
    deps:
    - artifacts/params_check.txt  # params.yaml checked first
    - stages/report.py
    - nodeil/report
    - nodeil/methods/__init__.py  # the methods' labels
    - metrics
    params:
    - base
    - demos.n_demos
    - dynamics.optim.iterations
    - control.optim.iterations
    - control.solver
    - sweep
    outs:  # a plain uncached out: DVC never restores this stage from its run cache (it takes seconds)
    - reports:
        cache: false
    metrics:
    - summary.json:  # {task: {method: Table II success}}; README: dvc exp show recipes
        cache: false
