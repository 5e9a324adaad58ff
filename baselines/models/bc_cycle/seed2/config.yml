algo: sac
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.0
  n_basis: 8
  coefficient_scale: 1500.0
seed: 2
method: behaviour cloning on the expert's own trajectories (expert labels)
hyperparams:
  net_arch:
    pi:
    - 256
    - 256
    qf:
    - 64
    - 64
  optimizer: Adam
  lr: 0.001
  batch: 128
  epochs: 600
sizes:
  bc_tasks: 1400
  bc_epochs: 600
  bc_blocks: 4
  dagger_start_tasks: 300
  dagger_iterations: 4
  dagger_tasks: 60
  dagger_cycles: 6
  dagger_epochs: 200
  dev_tasks: 20
  held_out: 100
  eval_tasks: 100
label_counts:
  planner_calls: 1485
  planner_time_s: 83.98736686798657
  expert_labels: 1224
  continuation_labels: 0
  continuation_failures: 0
  hold_labels: 1139
  skipped_stretched: 234
  skipped_failed: 27
  clipped: 0
budget:
  labels: 2363
  planner_calls: 1485
  planner_time_s: 84.0
  cycle_env_steps: 1224
  wall_time_s: 123.8
  cpu_time_s: 125.3
held_out:
  states: 81
  mse_vs_expert_label: 0.014622094939463154
  mse_vs_nearest_solution: 0.007100071794403148
  nearest_solution_found: 0.691358024691358
  one_cycle_error_median: 0.821782443474492
  expert_one_cycle_error_median: 2.05962901844714e-07
  expert_one_cycle_error_max: 0.6243917906407006
command: python baselines/imitation.py --seed 2
git_commit: 74ec4627efb93aaab82d507d2d44ae717dd280d4
