algo: sac
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.0
  n_basis: 8
  coefficient_scale: 1500.0
seed: 4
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
  planner_calls: 2857
  planner_time_s: 466.3910570639855
  expert_labels: 939
  continuation_labels: 344
  continuation_failures: 925
  hold_labels: 602
  skipped_stretched: 152
  skipped_failed: 497
  clipped: 4
budget:
  labels: 1374
  planner_calls: 2857
  planner_time_s: 466.4
  cycle_env_steps: 1719
  wall_time_s: 499.3
  cpu_time_s: 497.0
held_out:
  states: 81
  mse_vs_expert_label: 0.02651266657514526
  mse_vs_nearest_solution: 0.0043031319357889454
  nearest_solution_found: 0.654320987654321
  one_cycle_error_median: 0.7878410117175831
  expert_one_cycle_error_median: 2.05962901844714e-07
  expert_one_cycle_error_max: 0.6243917906407006
command: python baselines/imitation.py --seed 4
git_commit: 74ec4627efb93aaab82d507d2d44ae717dd280d4
