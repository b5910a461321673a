# Smoke profile: the whole DAG with tiny budgets, for CI and tests (a couple of minutes). Its
# numbers mean nothing; it proves every stage runs, writes what it declares, and logs to MLflow.
# Its file, profiles/smoke.yaml, holds only what differs from profiles/default.yaml.
base: {tasks: [peg_insertion], n_splits: 2, train_fraction: 0.5, val_fraction: 0.0}
expert: {check_episodes: 1, rl: {total_timesteps: 200, max_episode_steps: 20, learning_starts: 50}}
demos: {n_demos: 4, max_attempts: 12, action_noise: 0.0, workers: 1}
maniskill: {replay_check: 1, max_demos: 0}
dynamics:
  hidden: 16
  augment_dim: 2
  rollout_horizon: 3
  optim: {batch_size: 4, iterations: 6, val_every: 3}
control:
  hidden: 16
  augment_dim: 2
  horizon: 3
  action_weight: 100.0
  action_weight_per_task: {}
  iterations_per_task: {}
  switch_oversample_per_task: {}
  optim: {lr: 0.0003, batch_size: 4, iterations: 6, val_every: 3}
evaluate: {max_steps_factor: 1.0, episodes_per_split: 0}
validate: {fresh_episodes: 1}
fresh: {methods: [node_il, bc], episodes_per_split: 1}
ladder: {tasks: [peg_insertion], rungs: [without_dynamics, switch_signal_first_action]}
videos: {max_frames: 3, sheet_frames: 2}
ablate: {tasks: [peg_insertion], noise_sigmas: [0.2], episodes_per_split: 0}
sweep: {train_demos: [1], episodes_per_split: 1}
bc: {hidden: 16, layers: 2, switch_oversample: 1, optim: {batch_size: 16, iterations: 20, val_every: 10}}
bco:
  explore_steps: 40
  explore_episode_steps: 20
  alpha_steps: 10
  inverse_hidden: 16
  inverse_layers: 2
  inverse_optim: {batch_size: 16, iterations: 20, val_every: 10}
  policy: {hidden: 16, layers: 2, switch_oversample: 1, optim: {batch_size: 16, iterations: 20, val_every: 10}}
gail: {total_timesteps: 32, gen_train_timesteps: 16, batch_size: 16, demo_batch_size: 32, n_disc_updates_per_round: 1,
       max_episode_steps: 16, hidden: 16, layers: 1}
gp_il: {n_points: 20, iterations: 3, control_iterations: 0, table4_horizon: 3, table4_windows: 16, timing_iterations: 2}
curves: {episodes: 1}
