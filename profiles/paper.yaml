# Paper profile: the NODE-IL paper's full protocol (Table I, Sec. IV-D). Switch to it with
# `python -m nodeil.pipeline.profile paper` (back: `python -m nodeil.pipeline.profile default`). Its file, profiles/paper.yaml,
# holds only what differs from profiles/default.yaml: every other value, the paper's too where the default
# shares it, is the default's (tests/test_config.py::test_paper_profile_is_the_papers_protocol checks them).
base:
  n_splits: 5            # paper: 5
expert:
  check_episodes: 20
demos:
  max_attempts: 400
  action_noise: 0.0
  workers: 1
maniskill:
  max_demos: 0           # every demo
inputs:
  goal: paper            # every method's goal g: the object's / target's pose
dynamics:
  rollout_horizon: 1
  solver: {method: dopri5, adjoint: true}
  optim: {lr_schedule: step, lr_decay_every: 2500, iterations: 10000, grad_clip: 0.0, val_every: 250}
control:
  hidden: 640
  horizon: 10
  first_state_weight: 0.0
  hidden_state_parts: []
  input_noise: 0.0
  action_weight: 0.0
  action_weight_per_task: {}
  iterations_per_task: {}
  gripper_weight: 0.0
  switch_oversample_per_task: {}
  action_frame: absolute
  solver: {method: dopri5, adjoint: true}
  optim: {lr_schedule: step, lr_decay_every: 2500, iterations: 10000, grad_clip: 0.0, val_every: 250}
evaluate:
  switch_signal: first_action
  stall_steps: 0
  max_tcp_step: 0.0
  episodes_per_split: 0  # every test episode
validate:
  fresh_episodes: 10
fresh:
  episodes_per_split: 20
ladder:
  splits: 5
videos:
  max_frames: 300
ablate:
  noise_sigmas: [0.1, 0.2, 0.3, 0.4, 0.5]
  splits: 5
  episodes_per_split: 0  # = evaluate.episodes_per_split (all)
sweep:                   # Fig. 5
  train_demos: [10, 20, 30, 50, 70]
  splits: 5
  episodes_per_split: 0
bc:                      # ManiSkill's BC baseline (examples/baselines/bc): MLP 3 x 256, Adam 3e-4, batch 1024, 1M iterations
  hidden: 256
  action_frame: absolute
  hidden_state_parts: []
  input_noise: 0.0
  switch_oversample: 1
  optim: {lr: 0.0003, lr_schedule: constant, batch_size: 1024, iterations: 1000000, grad_clip: 0.0, val_every: 10000}
bco:                     # Torabi et al. 2018; the NODE-IL paper states no BCO budgets: these are ours
  explore_steps: 20000
  alpha: 5
  alpha_steps: 1000      # = Torabi's alpha (post/pre-demonstration interactions) of 0.05 per iteration
  inverse_hidden: 256
  inverse_optim: {lr: 0.0003, lr_schedule: constant, batch_size: 1024, iterations: 10000, grad_clip: 0.0, val_every: 500}
  policy:
    hidden: 256
    action_frame: absolute
    hidden_state_parts: []
    input_noise: 0.0
    switch_oversample: 1
    optim: {lr: 0.0003, lr_schedule: constant, batch_size: 1024, iterations: 10000, grad_clip: 0.0, val_every: 500}
gail:                    # paper: ManiSkill2's GAIL with SAC; its budget is not stated (1M steps per split: ours)
  algo: sac
  total_timesteps: 1000000
  gen_train_timesteps: 1000
  batch_size: 256
  max_episode_steps: 200
  action_frame: absolute
  hidden: 256
  workers: 5             # one process per split
gp_il:
  n_points: 500          # transitions per (split, skill) GP (exact GP, O(n^3)); ours
  iterations: 200        # Adam steps on the marginal likelihood; ours
  control_iterations: 0  # 0 = control.optim.iterations (10k, Table I): the same budget as NODE-IL
  table4_horizon: 10     # = control.horizon
  table4_windows: 0      # all held-out windows
  timing_iterations: 20
curves:                  # baselines' learning curves (ours; the paper reports none)
  factors: [0.25, 0.5, 1.0, 2.0]
  episodes: 30
  rise_tolerance: 0.05
