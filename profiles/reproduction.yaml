# Reproduction profile: the paper's *data protocol* (100 demos per task, 5 random 70/30 splits,
# every test episode) at the default profile's laptop budgets (iterations, widths, baselines), a
# few hours on 2 CPU cores. Run it beside the default with `bash scripts/reproduce.sh [tasks]`
# (its reports land in reproduction/). Its file, profiles/reproduction.yaml, holds only what differs
# from profiles/default.yaml; each departure from the paper's Table I is the default's, commented
# there. Schema: `python -m nodeil.registries`.
base:
  n_splits: 5            # paper: 5
  torch_threads: 2
maniskill:
  max_demos: 0           # every demo
evaluate:
  episodes_per_split: 0  # every test episode (30 per split), as the paper
validate:
  fresh_episodes: 10
fresh:
  episodes_per_split: 10  # 50 fresh seeds per task
ladder:                  # bash scripts/reproduce.sh --only ladder <task>: every rung, 3 splits
  # every rung but solver_paper (dopri5 + adjoint: 33x / 75x slower fit iterations, ~7 h per task on 2 cores, docs/speed.md; on a bigger
  # machine or a cluster: -S 'ladder.rungs=[solver_paper]')
  rungs: [without_dynamics, action_weight_0, first_state_weight_0, gripper_weight_0, input_noise_0, hidden_state_parts_none, switch_oversample_1, action_frame_absolute, switch_signal_first_action, goal_paper, solver_dopri5, segmentation_paper, paper_pure, action_weight_annealed]
  splits: 3
videos:
  max_frames: 300
ablate:
  episodes_per_split: 0  # = evaluate.episodes_per_split
sweep:                   # Fig. 5 at the paper's points (10 ... 70 demos, 5 splits, every test episode; 70 = evaluate's point), NODE-IL w/o Dynamic-NODE at each (issue 29); bash scripts/reproduce.sh --only sweep <task>: about 1 h per task on 2 cores (Peg Insertion: 3651 s)
  train_demos: [10, 20, 30, 50]
  methods: [node_il, bc, gp_il]   # paper: also BCO, GAIL (at zero below 70 demos in the paper; ~1.5 h more per task here)
  splits: 5
  episodes_per_split: 0
gail:
  workers: 2             # split fits side by side on the 2 cores (reproduce.sh runs one stage at a time)
curves:
  factors: [0.25, 0.5, 1.0, 2.0, 4.0]   # x each method's budget above
  episodes: 10           # validation episodes per point (fresh seeds the expert solves; never a test seed)
budgets:                 # per-task budgets: x each method's section above, where the task's learning curve flattens (curves stage)
  # Excavating's BCO curve still rose at 4x its section budget (0.10 at 1000 exploration steps, 0.80 at 4000);
  # GAIL never succeeded up to 4x (3072 generator steps) on any task, so Excavating (the task where BC and BCO
  # succeed most) gets 8x and its curve runs to 32x (24576 steps per split). Every other cell is 1x.
  factor_per_task: {excavating: {bco: 4.0, gail: 8.0}}
