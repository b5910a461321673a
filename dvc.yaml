# expert -> demos -> segment -> dynamics -> control -> evaluate -> ablate -> report, per task in
# base.tasks. Each stage declares exactly the params sections it reads (nodeil.stage.begin logs
# the same sections to MLflow), so editing control.* re-runs control, evaluate, ablate, report.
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
      params:
      - base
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
      - nodeil/tasks
      - nodeil/data/demos.py
      - artifacts/${item}/expert
      params:
      - base
      - expert
      - demos
      outs:
      - artifacts/${item}/demos
      metrics:
      - metrics/${item}/demos.json:
          cache: false
  segment:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.segment --task ${item}
      deps:
      - stages/segment.py
      - nodeil/data
      - artifacts/${item}/demos
      params:
      - base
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
      - nodeil/models
      - nodeil/train
      - nodeil/methods/node_il.py
      - nodeil/data
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      params:
      - base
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
      - nodeil/models
      - nodeil/train
      - nodeil/methods/node_il.py
      - nodeil/data
      - artifacts/${item}/demos
      - artifacts/${item}/segment
      - artifacts/${item}/dynamics
      params:
      - base
      - control
      outs:
      - artifacts/${item}/control
      metrics:
      - metrics/${item}/control.json:
          cache: false
  evaluate:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.evaluate --task ${item}
      deps:
      - stages/evaluate.py
      - nodeil/evaluate
      - nodeil/methods
      - nodeil/tasks
      - artifacts/${item}/segment
      - artifacts/${item}/control
      - artifacts/${item}/dynamics
      params:
      - base
      - segment
      - evaluate
      outs:
      - artifacts/${item}/evaluate
      - metrics/${item}/evaluate_episodes.csv:
          cache: false
      metrics:
      - metrics/${item}/evaluate.json:
          cache: false
  ablate:
    foreach: ${base.tasks}
    do:
      cmd: python -m stages.ablate --task ${item}
      deps:
      - stages/ablate.py
      - nodeil/evaluate
      - nodeil/methods
      - nodeil/tasks
      - artifacts/${item}/segment
      - artifacts/${item}/control
      params:
      - base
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
  report:
    cmd: python -m stages.report
    deps:
    - stages/report.py
    - nodeil/report
    - metrics
    params:
    - base
    - demos.n_demos
    - dynamics.optim.iterations
    - control.optim.iterations
    - control.solver
    outs:
    - reports:
        cache: false
