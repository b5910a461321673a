# expert -> demos -> segment -> dynamics -> control -> evaluate -> ablate -> report (demos -> maniskill,
# the demos as ManiSkill trajectories, on the side), per task in
# base.tasks. Each stage declares the params keys it reads (nodeil.stage.begin reads this list and
# logs / hashes the same keys to MLflow), so editing control.* re-runs control, evaluate, ablate,
# report; per-task stages declare base.seed (never base.tasks / torch_threads / profile).
# Generated layout; edit freely.
stages:
  expert:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.expert --task ${item}
      deps:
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
      - stages/demos.py
      - nodeil/experts
      - nodeil/pool.py  # the stage's worker processes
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
      - stages/maniskill.py
      - nodeil/maniskill.py
      - nodeil/experts
      - nodeil/pool.py  # the stage's worker processes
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
      - stages/segment.py
      - nodeil/data
      - nodeil/tasks    # skills and goals (Task)
      - nodeil/experts  # the skill entry rules (Task.entry_rules name feedback-module predicates)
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
  dynamics:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.dynamics --task ${item}
      deps:
      - stages/dynamics.py
      - nodeil/tasks
      - nodeil/models
      - nodeil/train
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
      cmd: python -m stages.control --task ${item}
      deps:
      - stages/control.py
      - nodeil/tasks
      - nodeil/models
      - nodeil/train
      - nodeil/methods/node_il.py
      - nodeil/methods/base.py
      - nodeil/data
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      - artifacts/${item}/dynamics
      params:
      - base.seed
      - control
      outs:
      - artifacts/${item}/control
      metrics:
      - metrics/${item}/control.json:
          cache: false
  # Baselines: one instance per (task, method of baseline.methods), baseline@<task>-<method>; each
  # fits one model per split on the segment stage's train splits through the method registry
  # (nodeil/methods/<method>.py; bco and gail interact with the simulator: nodeil/tasks, nodeil/envs)
  baseline:
    matrix:
      task: ${base.tasks}
      method: ${baseline.methods}
    cmd: python -m stages.baseline --task ${item.task} --method ${item.method}
    deps:
    - stages/baseline.py
    - nodeil/methods/__init__.py  # the method registry (fit_method, budgets.factor_per_task)
    - nodeil/methods/base.py
    - nodeil/methods/${item.method}.py
    - nodeil/methods/bc.py  # the MLP policy BCO and GAIL build on
    - nodeil/methods/regress.py
    - nodeil/methods/policy_env.py
    - nodeil/pool.py  # GAIL's worker processes
    - nodeil/models
    - nodeil/train
    - nodeil/data
    - nodeil/tasks
    - nodeil/envs
    - artifacts/${item.task}/demos
    - artifacts/${item.task}/segment
    params:
    - base.seed
    - segment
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
      cmd: python -m stages.gp_il --task ${item}
      deps:
      - stages/gp_il.py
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
      - control
      - gp_il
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
      - stages/evaluate.py
      - nodeil/evaluate
      - nodeil/pool.py  # the stage's worker processes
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
      - metrics/${item}/evaluate_episodes.csv:
          cache: false
      metrics:
      - metrics/${item}/evaluate.json:
          cache: false
  videos:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.videos --task ${item}
      deps:
      - stages/videos.py
      - nodeil/videos.py
      - nodeil/evaluate
      - nodeil/pool.py  # the stage's worker processes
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
      - stages/ablate.py
      - nodeil/evaluate
      - nodeil/pool.py  # the stage's worker processes
      - nodeil/methods
      - nodeil/tasks
      - nodeil/envs
      - artifacts/${item}/segment
      - artifacts/${item}/control
      params:
      - base.seed
      - segment
      - control
      - evaluate
      - ablate
      outs:
      - artifacts/${item}/ablate
      - metrics/${item}/ablate_episodes.csv:
          cache: false
      metrics:
      - metrics/${item}/ablate.json:
          cache: false
  skill_eval:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.skill_eval --task ${item}
      deps:
      - stages/skill_eval.py
      - nodeil/evaluate
      - nodeil/pool.py  # the stage's worker processes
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
      - stages/curves.py
      - nodeil/curves.py
      - nodeil/evaluate
      - nodeil/pool.py  # the stage's worker processes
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
      - control
      - bc
      - bco
      - gail
      - gp_il
      - budgets
      outs:
      - artifacts/${item}/curves
      - metrics/${item}/curves.csv:
          cache: false
      metrics:
      - metrics/${item}/curves.json:
          cache: false
  sweep:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.sweep --task ${item}
      deps:
      - stages/sweep.py
      - nodeil/sweep.py
      - nodeil/evaluate
      - nodeil/pool.py  # the stage's worker processes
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
      - dynamics
      - control
      - bc
      - bco
      - gail
      - gp_il
      - budgets
      outs:
      - artifacts/${item}/sweep
      - metrics/${item}/sweep_episodes.csv:
          cache: false
      metrics:
      - metrics/${item}/sweep.json:
          cache: false
  register:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.register --task ${item}
      deps:
      - stages/register.py
      - nodeil/model_store.py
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
      outs:
      - registry/${item}.json:
          cache: false
  report:
    cmd: python -m stages.report
    deps:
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
    outs:
    - reports:
        cache: false
    metrics:
    - summary.json:  # {task: {method: Table II success}}; README: dvc exp show recipes
        cache: false
# `dvc plots show` / `dvc plots diff <rev>` (one series per task file; the report's figures draw
# the same data per method). Adding a task: add its files here (the stages need nothing).
plots:
  - baselines_learning_curves:
      title: Baselines' validation success against their budget (curves stage)
      template: scatter
      x: budget
      x_label: budget (x the profile's; units in metrics/<task>/curves.json)
      y_label: validation success rate
      y:
        metrics/peg_insertion/curves.csv: success_rate
        metrics/kits_assembling/curves.csv: success_rate
        metrics/beaker_filling/curves.csv: success_rate
        metrics/excavating/curves.csv: success_rate
        metrics/hanging/curves.csv: success_rate
  - test_translation_error:
      title: Translation error of every test episode, every method (evaluate stage)
      template: scatter
      x: seed
      y_label: translation error (m)
      y:
        metrics/peg_insertion/evaluate_episodes.csv: translation_error_m
        metrics/kits_assembling/evaluate_episodes.csv: translation_error_m
        metrics/beaker_filling/evaluate_episodes.csv: translation_error_m
        metrics/excavating/evaluate_episodes.csv: translation_error_m
        metrics/hanging/evaluate_episodes.csv: translation_error_m
  - data_efficiency:
      title: Success of every sweep episode against the train demos (Fig. 5's sweep)
      template: scatter
      x: n_train
      y_label: success (0 / 1)
      y:
        metrics/peg_insertion/sweep_episodes.csv: success
        metrics/kits_assembling/sweep_episodes.csv: success
        metrics/beaker_filling/sweep_episodes.csv: success
        metrics/excavating/sweep_episodes.csv: success
        metrics/hanging/sweep_episodes.csv: success
