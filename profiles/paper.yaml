# Paper profile: the NODE-IL paper's full protocol (Table I, Sec. IV-D). Switch to it with
# `python -m nodeil.profile paper` (back: `python -m nodeil.profile default`).
base:
  profile: paper
  seed: 0
  tasks: [peg_insertion, kits_assembling, beaker_filling, excavating, hanging]
  n_splits: 5            # paper: 5
  train_fraction: 0.7    # paper: 70 / 30
  val_fraction: 0.15     # of each split's train demos, for checkpoint selection (never the test split)
  torch_threads: 1
expert:
  source: feedback       # feedback (state-feedback expert, u = f(x)) | planner (time-scripted mplib) | rl (SB3)
  check_episodes: 20
  min_success_rate: 0.3
  rl: {algo: sac, total_timesteps: 20000, control_mode: pd_ee_delta_pose, max_episode_steps: 100, learning_starts: 1000}
demos:
  n_demos: 100
  max_attempts: 400
  max_episode_steps: 600
  action_noise: 0.0
  tail_steps: 8          # Kits Assembling's release skill (the paper does not say)
  workers: 1
maniskill:
  replay_check: 3        # demos replayed through ManiSkill's replay tool (by actions, then by env states) in the maniskill stage
  max_demos: 0             # every demo
segment:
  gripper_settle_tol: 0.0002
  distance_threshold: 0.02
  min_segment_steps: 2
dynamics:
  hidden: 320            # Table I
  layers: 3              # Table I
  augment_dim: 8
  rollout_horizon: 1
  solver: {method: dopri5, steps_per_interval: 1, rtol: 0.001, atol: 0.001, adjoint: true, max_num_steps: 2000, dtype: float32}
  optim: {optimizer: rmsprop, lr: 0.001, lr_schedule: step, lr_decay_every: 2500, lr_decay_factor: 0.1,
          weight_decay: 0.0001, batch_size: 16, iterations: 10000, grad_clip: 0.0, val_every: 250}
control:
  hidden: 640
  layers: 3              # Table I
  augment_dim: 8
  horizon: 10
  alpha: 500.0           # paper
  beta: 100.0            # paper
  first_state_weight: 0.0
  hidden_state_parts: []
  input_noise: 0.0
  action_weight: 0.0
  gripper_weight: 0.0
  switch_oversample: 1
  action_weight_per_task: {}
  iterations_per_task: {}
  switch_oversample_per_task: {}
  action_frame: absolute
  solver: {method: dopri5, steps_per_interval: 1, rtol: 0.001, atol: 0.001, adjoint: true, max_num_steps: 2000, dtype: float32}
  optim: {optimizer: rmsprop, lr: 0.001, lr_schedule: step, lr_decay_every: 2500, lr_decay_factor: 0.1,
          weight_decay: 0.0001, batch_size: 16, iterations: 10000, grad_clip: 0.0, val_every: 250}
evaluate:
  methods: [node_il, bc, gail, bco, gp_il]
  max_steps_factor: 1.5
  video_episodes: 1
  workers: 2
  switch_signal: first_action
  switch_patience: 1
  stall_steps: 0
  max_tcp_step: 0.0
  episodes_per_split: 0   # every test episode
validate:
  methods: [node_il]
  val_demo_episodes: 0
  fresh_episodes: 10
fresh:
  methods: [node_il, bc, gail, bco, gp_il]
  episodes_per_split: 20
ladder:
  tasks: [peg_insertion, kits_assembling, beaker_filling, excavating, hanging]
  rungs: [without_dynamics]
  splits: 5
videos:
  methods: [node_il, bc, gail, bco, gp_il]
  max_frames: 300
  sheet_frames: 6
ablate:
  tasks: [peg_insertion, kits_assembling]   # paper Table V
  noise_sigmas: [0.1, 0.2, 0.3, 0.4, 0.5]
  splits: 5
  without_dynamics: true
  episodes_per_split: 0  # = evaluate.episodes_per_split (all)
sweep:                   # Fig. 5
  train_demos: [10, 20, 30, 50, 70]
  methods: [node_il, bc, gail, bco, gp_il]
  splits: 5
  episodes_per_split: 0
  without_dynamics: true
baseline:                # stage baseline@<task>-<method> (a dvc matrix): the methods it fits
  methods: [bc, bco, gail]
bc:                      # ManiSkill's BC baseline (examples/baselines/bc): MLP 3 x 256, Adam 3e-4, batch 1024, 1M iterations
  hidden: 256
  layers: 3
  action_frame: absolute
  hidden_state_parts: []
  input_noise: 0.0
  switch_oversample: 1
  optim: {optimizer: adam, lr: 0.0003, lr_schedule: constant, lr_decay_every: 1000, lr_decay_factor: 0.1,
          weight_decay: 0.0, batch_size: 1024, iterations: 1000000, grad_clip: 0.0, val_every: 10000}
bco:                     # Torabi et al. 2018; the NODE-IL paper states no BCO budgets: these are ours
  explore_steps: 20000
  explore_episode_steps: 100
  explore_pos_noise: 0.03
  explore_rot_noise: 0.1
  explore_gripper_flip: 0.05
  alpha: 5
  alpha_steps: 1000      # = Torabi's alpha (post/pre-demonstration interactions) of 0.05 per iteration
  alpha_pos_noise: 0.01
  inverse_hidden: 256
  inverse_layers: 3
  inverse_optim: {optimizer: adam, lr: 0.0003, lr_schedule: constant, lr_decay_every: 1000, lr_decay_factor: 0.1,
                  weight_decay: 0.0, batch_size: 1024, iterations: 10000, grad_clip: 0.0, val_every: 500}
  policy:
    hidden: 256
    layers: 3
    action_frame: absolute
    hidden_state_parts: []
    input_noise: 0.0
    switch_oversample: 1
    optim: {optimizer: adam, lr: 0.0003, lr_schedule: constant, lr_decay_every: 1000, lr_decay_factor: 0.1,
            weight_decay: 0.0, batch_size: 1024, iterations: 10000, grad_clip: 0.0, val_every: 500}
gail:                    # paper: ManiSkill2's GAIL with SAC; its budget is not stated (1M steps per split: ours)
  algo: sac
  total_timesteps: 1000000
  gen_train_timesteps: 1000
  batch_size: 256
  learning_rate: 0.0003
  demo_batch_size: 256
  n_disc_updates_per_round: 4
  max_episode_steps: 200
  action_frame: absolute
  pos_scale: 0.07
  rot_scale: 0.07
  hidden: 256
  layers: 2
  workers: 5             # one process per split
gp_il:                   # GP-IL: Control-NODE through a GP dynamics model (paper gives no GP details)
  n_points: 500          # transitions per (split, skill) GP (exact GP, O(n^3)); ours
  iterations: 200        # Adam steps on the marginal likelihood; ours
  lr: 0.1
  noise_floor: 0.0001
  control_iterations: 0  # 0 = control.optim.iterations (10k, Table I): the same budget as NODE-IL
  table4_horizon: 10     # = control.horizon
  table4_windows: 0      # all held-out windows
  timing_iterations: 20
curves:                  # baselines' learning curves (ours; the paper reports none)
  methods: [bc, bco, gail, gp_il]
  factors: [0.25, 0.5, 1.0, 2.0]
  split: 0
  episodes: 30
  rise_tolerance: 0.05
budgets:                 # per-task baseline budgets: x each method's section above, where the task's curve flattens
  factor_per_task: {}    # e.g. {excavating: {bco: 4.0}}; the reproduction profile sets some
