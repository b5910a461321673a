# Default ("laptop") profile: every stage, on 2 CPU cores, in minutes. Each deviation from the
# paper's protocol is a smaller budget or a measured-faster solver; the paper's full protocol is
# profiles/paper.yaml (switch: `python -m nodeil.pipeline.profile paper`). Schema: `python -m nodeil.registries`.
base:
  profile: default
  seed: 0
  tasks: [peg_insertion, kits_assembling, beaker_filling, excavating, hanging]
  n_splits: 3            # paper: 5 (budget)
  train_fraction: 0.7    # paper: 70 / 30
  val_fraction: 0.15     # of each split's train demos, for checkpoint selection (never the test split)
  torch_threads: 1       # scripts/run.sh runs two tasks side by side (nodeil.pipeline.lanes): a 2-thread process beside other load is 20-50x slower. Dynamic-/Control-NODE fits are bitwise the same at 1 or 2 threads; GP-IL's GP algebra is not
expert:
  source: feedback       # feedback (state-feedback expert, u = f(x)) | planner (time-scripted mplib) | rl (SB3)
  check_episodes: 5
  min_success_rate: 0.3
  rl: {algo: sac, total_timesteps: 20000, control_mode: pd_ee_delta_pose, max_episode_steps: 100, learning_starts: 1000}
demos:
  n_demos: 100           # paper: 100 (train 70 = 60 + 10 validation, test 30 per split)
  max_attempts: 150
  max_episode_steps: 600
  action_noise: 0.0025   # paper: 0 (DART: executed targets perturbed, labels the expert's own)
  action_noise_per_task: {}
  rotation_noise: 0.0     # paper: 0 (DART on the executed target's orientation, degrees)
  rotation_noise_per_task: {}
  tail_steps: 8          # Kits Assembling: expert steps past the first success (the release skill)
  workers: 2             # feedback expert processes (demos identical at any worker count: one env per episode)
maniskill:
  replay_check: 3        # demos replayed through ManiSkill's replay tool (by actions, then by env states) in the maniskill stage
  max_demos: 5           # the first 5 (3 replayed): re-running an episode costs as much as collecting it (20 took 3.9 lane-min of a 61-min run); reproduction / paper: 0 = all
segment:
  gripper_settle_tol: 0.0002
  distance_threshold: 0.02
  min_segment_steps: 2
inputs:                  # what every method's policy is conditioned on (each method's fit reads it)
  goal: derived          # paper: the object's / target's pose (Task.paper_goal_parts)
dynamics:
  hidden: 320            # Table I
  layers: 3              # Table I
  augment_dim: 8
  rollout_horizon: 8     # paper: 1 (one-step MSE); multi-step rollouts cut open-loop error (README: one-step training gave 2x worse 10-step error)
  solver: {method: midpoint, steps_per_interval: 1, rtol: 0.001, atol: 0.001, adjoint: false, max_num_steps: 2000, dtype: float32}
  optim: {optimizer: rmsprop, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
          weight_decay: 0.0001, batch_size: 16, iterations: 500, grad_clip: 1.0, val_every: 50}  # paper: 10k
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
  action_weight: 1000.0       # paper: 0 (states only); chosen on validation demos
  action_weight_per_task: {hanging: 100.0}  # 1000 dropped Hanging to 0.33 on validation demos (ours)
  iterations_per_task: {hanging: 3000}      # Hanging on validation demos: 0.87 at 2000, 0.97 at 3000 (ours)
  gripper_weight: 50.0        # paper: 0 (states only)
  switch_oversample: 1        # paper: 1
  switch_oversample_per_task: {hanging: 20}  # paper: 1; Hanging on validation demos (5 splits x 10): 0.60 -> 1.00 (ours)
  action_frame: relative      # paper: absolute
  action_weight_schedule: constant
  solver: {method: midpoint, steps_per_interval: 1, rtol: 0.001, atol: 0.001, adjoint: false, max_num_steps: 2000, dtype: float32}
  optim: {optimizer: rmsprop, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
          weight_decay: 0.0001, batch_size: 16, iterations: 2000, grad_clip: 1.0, val_every: 50}  # paper: 10k (3000 -> 2000: same validation success, Peg / Kits)
evaluate:
  methods: [node_il, bc, gail, bco, gp_il]
  max_steps_factor: 1.5
  video_episodes: 1
  workers: 2
  switch_signal: plan_majority   # paper: first_action
  switch_patience: 1
  stall_steps: 40        # end stalled (at-rest) failing episodes early; paper: run to the limit
  max_tcp_step: 0.02     # safety clamp on commanded TCP motion per step (m); paper: none
  episodes_per_split: 10 # test episodes evaluated per split (paper: 0 = all 30)
validate:                # stage validate: what every departure is chosen on (never a test seed)
  methods: [node_il]
  val_demo_episodes: 0   # 0 = each split's every validation demo (10 in this profile)
  fresh_episodes: 5      # fresh expert-solved seeds in no split, rolled out by every split's policy
fresh:                   # stage fresh: Table II beyond the demo seeds (reported, never used for a choice)
  methods: [node_il, bc, gail, bco, gp_il]
  episodes_per_split: 8  # 24 fresh seeds per task
ladder:                  # stage ladder: the default's departures back to the paper's value, on validation rollouts
  tasks: [peg_insertion, kits_assembling, beaker_filling, excavating, hanging]
  rungs: [without_dynamics]   # the method's claim; every rung (nodeil.experiments.ladder.RUNGS): profiles/reproduction.yaml
  splits: 1              # split 0 (its 10 validation demos + 5 fresh seeds); reproduction profile: 3 splits (budget)
videos:                  # stage videos: a success and a failure per method where evaluate had both (fresh env per video)
  methods: [node_il, bc, gail, bco, gp_il]
  max_frames: 50         # filmed every ceil(step limit / 49) env steps (SAPIEN's CPU renderer: ~0.1 s a frame)
  sheet_frames: 6        # frames per video on metrics/<task>/videos.png
ablate:
  tasks: [peg_insertion, kits_assembling]   # paper Table V
  noise_sigmas: [0.1, 0.2]   # paper: 0.1 ... 0.5
  splits: 2             # paper: 5 (budget)
  without_dynamics: true
  episodes_per_split: 5  # paper: all 30 (budget; 0 = evaluate.episodes_per_split)
sweep:                   # Fig. 5 (paper: 10 ... 70 demos, 5 splits, every test episode)
  train_demos: [5]
  methods: [node_il, bc, gail, bco, gp_il]
  splits: 1
  episodes_per_split: 4
  without_dynamics: true # NODE-IL w/o Dynamic-NODE at every point too (issue 29; reproduction: the paper's points)
baseline:                # stage baseline@<task>-<method> (a dvc matrix): the methods it fits
  methods: [bc, bco, gail]
bc:                      # paper: ManiSkill's BC baseline (MLP 3 x 256, Adam 3e-4, batch 1024, 1M iterations)
  hidden: 128            # paper: 256
  layers: 3
  action_frame: relative # paper: absolute (raw u)
  hidden_state_parts: [tcp_velocity]  # paper: [] (as NODE-IL's control.hidden_state_parts)
  input_noise: 0.1       # paper: 0
  switch_oversample: 20  # paper: 1 (plain BC never closed the gripper: 0/60 left the reach skill)
  optim: {optimizer: adam, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
          weight_decay: 0.0, batch_size: 64, iterations: 1500, grad_clip: 1.0, val_every: 100}
bco:                     # Torabi et al. 2018; the NODE-IL paper states no BCO budgets (paper profile: ours)
  explore_steps: 1000    # pre-demonstration interactions, fresh seeds (paper profile: 20000)
  explore_episode_steps: 100   # a reset re-builds the scene (~1 s): fewer, longer episodes
  explore_pos_noise: 0.03
  explore_rot_noise: 0.1
  explore_gripper_flip: 0.05
  alpha: 1               # post-demonstration iterations (paper profile: 5)
  alpha_steps: 100       # per split per iteration (paper profile: 1000, i.e. Torabi's alpha = 0.05 of explore_steps)
  alpha_pos_noise: 0.01
  inverse_hidden: 128
  inverse_layers: 3
  inverse_optim: {optimizer: adam, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
                  weight_decay: 0.0, batch_size: 64, iterations: 800, grad_clip: 1.0, val_every: 100}
  policy:
    hidden: 128
    layers: 3
    action_frame: relative
    hidden_state_parts: [tcp_velocity]
    input_noise: 0.1
    switch_oversample: 20
    optim: {optimizer: adam, lr: 0.001, lr_schedule: cosine, lr_decay_every: 1000, lr_decay_factor: 0.1,
            weight_decay: 0.0, batch_size: 64, iterations: 800, grad_clip: 1.0, val_every: 100}
gail:                    # imitation's GAIL; paper: ManiSkill2's GAIL with SAC, budget not stated
  algo: ppo              # paper: sac
  total_timesteps: 768   # per split (paper profile: 1000000, ours)
  gen_train_timesteps: 256
  batch_size: 64
  learning_rate: 0.0003
  demo_batch_size: 256
  n_disc_updates_per_round: 4
  max_episode_steps: 128
  action_frame: relative
  pos_scale: 0.07
  rot_scale: 0.07
  hidden: 64             # paper profile: 256
  layers: 2
  workers: 1             # split fits side by side (scripts/run.sh already runs two stages at once)
gp_il:                   # GP-IL: Control-NODE through a GP dynamics model (paper gives no GP details)
  n_points: 200          # transitions per (split, skill) GP (exact GP, O(n^3)); ours
  iterations: 60         # Adam steps on the marginal likelihood; ours
  lr: 0.1
  noise_floor: 0.0001
  control_iterations: 300  # Control-NODE iterations (paper: 10k, as NODE-IL); budget: GP-IL <= ~90 s per task
  table4_horizon: 8      # open-loop window of Table IV's E_T / E_R (= control.horizon)
  table4_windows: 256    # held-out windows per (split, skill)
  timing_iterations: 10  # Dynamic-NODE iterations timed beside the GP fit
curves:                  # baselines' learning curves (issue 12; the paper reports none): success vs budget
  methods: [bc, bco, gail, gp_il]
  factors: [1.0, 2.0]   # x each method's budget above; 2.0 tells whether the curve flattened at 1.0 (1.0 = the Table II model, not refit); reproduction: 0.25 ... 4
  split: 0
  episodes: 4            # validation episodes per point (fresh seeds the expert solves; never a test seed); reproduction: 10
  rise_tolerance: 0.1    # budget-limited: 2x the budget gains more than this
budgets:                 # per-task baseline budgets: x each method's section above, where the task's curve flattens
  factor_per_task: {}    # e.g. {excavating: {bco: 4.0}}; the reproduction profile sets some
