# Smoke profile: the whole DAG with tiny budgets, for CI and tests (a couple of minutes). Its
# numbers mean nothing; it proves every stage runs, writes what it declares, and logs to MLflow.
base: {profile: smoke, seed: 0, tasks: [peg_insertion], n_splits: 2, train_fraction: 0.5, val_fraction: 0.0, torch_threads: 1}
expert:
  source: feedback       # feedback (state-feedback expert, u = f(x)) | planner (time-scripted mplib) | rl (SB3)
  check_episodes: 1
  min_success_rate: 0.3
  rl: {algo: sac, total_timesteps: 200, control_mode: pd_ee_delta_pose, max_episode_steps: 20, learning_starts: 50}
demos: {n_demos: 4, max_attempts: 12, max_episode_steps: 600, action_noise: 0.0, tail_steps: 8, workers: 1}
maniskill: {replay_check: 1, max_demos: 0}
segment: {gripper_settle_tol: 0.0002, distance_threshold: 0.02, min_segment_steps: 2}
dynamics:
  hidden: 16
  layers: 3
  augment_dim: 2
  rollout_horizon: 3
  solver: {method: midpoint, steps_per_interval: 1, rtol: 0.001, atol: 0.001, adjoint: false, max_num_steps: 2000, dtype: float32}
  optim: {optimizer: rmsprop, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
          weight_decay: 0.0001, batch_size: 4, iterations: 6, grad_clip: 1.0, val_every: 3}
control:
  hidden: 16
  layers: 3
  augment_dim: 2
  horizon: 3
  alpha: 500.0
  beta: 100.0
  first_state_weight: 100.0
  hidden_state_parts: [tcp_velocity]
  input_noise: 0.3
  action_weight: 100.0
  gripper_weight: 50.0
  switch_oversample: 1
  action_weight_per_task: {}
  iterations_per_task: {}
  switch_oversample_per_task: {}
  action_frame: relative
  solver: {method: midpoint, steps_per_interval: 1, rtol: 0.001, atol: 0.001, adjoint: false, max_num_steps: 2000, dtype: float32}
  optim: {optimizer: rmsprop, lr: 0.0003, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
          weight_decay: 0.0001, batch_size: 4, iterations: 6, grad_clip: 1.0, val_every: 3}
evaluate: {methods: [node_il, bc, gail, bco, gp_il], max_steps_factor: 1.0, video_episodes: 1, workers: 2, max_tcp_step: 0.02, switch_signal: plan_majority, switch_patience: 1, stall_steps: 40, episodes_per_split: 0}
validate: {methods: [node_il], val_demo_episodes: 0, fresh_episodes: 1}
fresh: {methods: [node_il, bc], episodes_per_split: 1}
ladder: {tasks: [peg_insertion], rungs: [without_dynamics, switch_signal_first_action], splits: 1}
videos: {methods: [node_il, bc, gail, bco, gp_il], max_frames: 3, sheet_frames: 2}
ablate: {tasks: [peg_insertion], noise_sigmas: [0.2], splits: 2, without_dynamics: true, episodes_per_split: 0}
sweep: {train_demos: [1], methods: [node_il, bc, gail, bco, gp_il], splits: 1, episodes_per_split: 1, without_dynamics: true}
baseline: {methods: [bc, bco, gail]}
bc:
  hidden: 16
  layers: 2
  action_frame: relative
  hidden_state_parts: [tcp_velocity]
  input_noise: 0.1
  switch_oversample: 1
  optim: {optimizer: adam, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
          weight_decay: 0.0, batch_size: 16, iterations: 20, grad_clip: 1.0, val_every: 10}
bco:
  explore_steps: 40
  explore_episode_steps: 20
  explore_pos_noise: 0.03
  explore_rot_noise: 0.1
  explore_gripper_flip: 0.05
  alpha: 1
  alpha_steps: 10
  alpha_pos_noise: 0.01
  inverse_hidden: 16
  inverse_layers: 2
  inverse_optim: {optimizer: adam, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
                  weight_decay: 0.0, batch_size: 16, iterations: 20, grad_clip: 1.0, val_every: 10}
  policy:
    hidden: 16
    layers: 2
    action_frame: relative
    hidden_state_parts: [tcp_velocity]
    input_noise: 0.1
    switch_oversample: 1
    optim: {optimizer: adam, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
            weight_decay: 0.0, batch_size: 16, iterations: 20, grad_clip: 1.0, val_every: 10}
gail: {algo: ppo, total_timesteps: 32, gen_train_timesteps: 16, batch_size: 16, learning_rate: 0.0003, demo_batch_size: 32,
       n_disc_updates_per_round: 1, max_episode_steps: 16, action_frame: relative, pos_scale: 0.07, rot_scale: 0.07, hidden: 16, layers: 1, workers: 1}
gp_il: {n_points: 20, iterations: 3, lr: 0.1, noise_floor: 0.0001, control_iterations: 0, table4_horizon: 3, table4_windows: 16, timing_iterations: 2}
curves: {methods: [bc, bco, gail, gp_il], factors: [1.0, 2.0], split: 0, episodes: 1, rise_tolerance: 0.1}
budgets: {factor_per_task: {}}
