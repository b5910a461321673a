# Default ("laptop") profile: every stage, on 2 CPU cores, in minutes. Each deviation from the
# paper's protocol is a smaller budget or a measured-faster solver; the paper's full protocol is
# profiles/paper.yaml (switch: `python -m nodeil.profile paper`). Schema: `python -m nodeil.config`.
base:
  profile: default
  seed: 0
  tasks: [peg_insertion]
  n_splits: 5            # paper: 5
  train_fraction: 0.7    # paper: 70 / 30
  val_fraction: 0.15     # of each split's train demos, for checkpoint selection (never the test split)
  torch_threads: 2
expert:
  source: planner        # planner | rl
  check_episodes: 5
  min_success_rate: 0.3
  rl: {algo: sac, total_timesteps: 20000, control_mode: pd_ee_delta_pose, max_episode_steps: 100, learning_starts: 1000}
demos:
  n_demos: 40            # paper: 100
  max_attempts: 120
  max_episode_steps: 600
segment:
  gripper_settle_tol: 0.0002
  distance_threshold: 0.02
  min_segment_steps: 2
dynamics:
  hidden: 320            # Table I
  layers: 3              # Table I
  augment_dim: 8
  rollout_horizon: 8     # paper: 1 (one-step MSE); multi-step rollouts cut open-loop error (DESIGN.md)
  solver: {method: rk4, steps_per_interval: 1, rtol: 0.001, atol: 0.001, adjoint: false, max_num_steps: 2000}
  optim: {optimizer: rmsprop, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
          weight_decay: 0.0001, batch_size: 16, iterations: 600, grad_clip: 1.0, val_every: 50}
control:
  hidden: 256            # paper: 640 (budget: 1 process, 2 cores)
  layers: 3              # Table I
  augment_dim: 8
  horizon: 8
  alpha: 500.0           # paper
  beta: 100.0            # paper
  first_state_weight: 100.0   # paper: 0
  hidden_state_parts: [tcp_velocity]  # paper: [] (the policy sees the whole state)
  input_noise: 0.3            # paper: 0
  action_weight: 100.0        # paper: 0 (states only)
  gripper_weight: 50.0        # paper: 0 (states only)
  action_frame: relative      # paper: absolute
  solver: {method: rk4, steps_per_interval: 1, rtol: 0.001, atol: 0.001, adjoint: false, max_num_steps: 2000}
  optim: {optimizer: rmsprop, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
          weight_decay: 0.0001, batch_size: 16, iterations: 800, grad_clip: 1.0, val_every: 50}
evaluate:
  methods: [node_il]
  max_steps_factor: 1.5
  video_episodes: 1
  workers: 2
  switch_signal: plan_majority   # paper: first_action
  switch_patience: 1
  stall_steps: 40        # end stalled (at-rest) failing episodes early; paper: run to the limit
  max_tcp_step: 0.02     # safety clamp on commanded TCP motion per step (m); paper: none
ablate:
  noise_sigmas: [0.1, 0.2]   # paper: 0.1 ... 0.5
  splits: 5
  without_dynamics: true
