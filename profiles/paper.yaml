# Paper profile: the NODE-IL paper's full protocol (Table I, Sec. IV-D). Switch to it with
# `python -m nodeil.profile paper` (back: `python -m nodeil.profile default`).
base:
  profile: paper
  seed: 0
  tasks: [peg_insertion]
  n_splits: 5            # paper: 5
  train_fraction: 0.7    # paper: 70 / 30
  val_fraction: 0.15     # of each split's train demos, for checkpoint selection (never the test split)
  torch_threads: 1
expert:
  source: planner        # planner | rl
  check_episodes: 20
  min_success_rate: 0.3
  rl: {algo: sac, total_timesteps: 20000, control_mode: pd_ee_delta_pose, max_episode_steps: 100, learning_starts: 1000}
demos:
  n_demos: 100
  max_attempts: 400
  max_episode_steps: 600
segment:
  gripper_settle_tol: 0.0002
  distance_threshold: 0.02
  min_segment_steps: 2
dynamics:
  hidden: 320            # Table I
  layers: 3              # Table I
  augment_dim: 8
  rollout_horizon: 1
  solver: {method: dopri5, steps_per_interval: 1, rtol: 0.001, atol: 0.001, adjoint: true, max_num_steps: 2000}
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
  action_frame: absolute
  solver: {method: dopri5, steps_per_interval: 1, rtol: 0.001, atol: 0.001, adjoint: true, max_num_steps: 2000}
  optim: {optimizer: rmsprop, lr: 0.001, lr_schedule: step, lr_decay_every: 2500, lr_decay_factor: 0.1,
          weight_decay: 0.0001, batch_size: 16, iterations: 10000, grad_clip: 0.0, val_every: 250}
evaluate:
  methods: [node_il]
  max_steps_factor: 1.5
  video_episodes: 1
  workers: 2
  switch_signal: first_action
  switch_patience: 1
  stall_steps: 0
  max_tcp_step: 0.0
ablate:
  noise_sigmas: [0.1, 0.2, 0.3, 0.4, 0.5]
  splits: 5
  without_dynamics: true
