algo: sac
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.0
  n_basis: 8
  coefficient_scale: 1500.0
seed: 3
method: DAgger, continuation labels, beta = 0.5^iteration, iteration 0 = BC on expert
  rollouts
labels: continuation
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
  epochs_per_iteration: 200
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
  planner_calls: 2903
  planner_time_s: 462.18336402500427
  expert_labels: 888
  continuation_labels: 306
  continuation_failures: 986
  hold_labels: 556
  skipped_stretched: 187
  skipped_failed: 536
  clipped: 1
budget:
  labels: 1306
  planner_calls: 2903
  planner_time_s: 462.2
  cycle_env_steps: 1719
  wall_time_s: 493.8
  cpu_time_s: 466.1
held_out:
  states: 81
  mse_vs_expert_label: 0.02288280631539505
  mse_vs_nearest_solution: 0.006676767649122484
  nearest_solution_found: 0.6419753086419753
  one_cycle_error_median: 0.7974067036599295
  expert_one_cycle_error_median: 2.05962901844714e-07
  expert_one_cycle_error_max: 0.6243917906407006
command: python baselines/imitation.py --seed 3
git_commit: 74ec4627efb93aaab82d507d2d44ae717dd280d4
