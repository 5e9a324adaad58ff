algo: sac
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.0
  n_basis: 8
  coefficient_scale: 1500.0
seed: 1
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
  planner_calls: 2923
  planner_time_s: 360.00625880400366
  expert_labels: 918
  continuation_labels: 316
  continuation_failures: 986
  hold_labels: 536
  skipped_stretched: 181
  skipped_failed: 522
  clipped: 4
budget:
  labels: 1328
  planner_calls: 2923
  planner_time_s: 360.0
  cycle_env_steps: 1719
  wall_time_s: 386.4
  cpu_time_s: 448.3
held_out:
  states: 81
  mse_vs_expert_label: 0.02550311730667092
  mse_vs_nearest_solution: 0.008402714747682071
  nearest_solution_found: 0.654320987654321
  one_cycle_error_median: 0.8592063610279412
  expert_one_cycle_error_median: 2.05962901844714e-07
  expert_one_cycle_error_max: 0.6243917906407006
command: python baselines/imitation.py --seed 1
git_commit: 74ec4627efb93aaab82d507d2d44ae717dd280d4
