algo: sac
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.0
  n_basis: 8
  coefficient_scale: 1500.0
seed: 0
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
  planner_calls: 2879
  planner_time_s: 338.9843158510048
  expert_labels: 947
  continuation_labels: 332
  continuation_failures: 947
  hold_labels: 579
  skipped_stretched: 142
  skipped_failed: 511
  clipped: 0
budget:
  labels: 1369
  planner_calls: 2879
  planner_time_s: 339.0
  cycle_env_steps: 1718
  wall_time_s: 381.7
  cpu_time_s: 226.3
held_out:
  states: 81
  mse_vs_expert_label: 0.024929796373818865
  mse_vs_nearest_solution: 0.0036169798100513157
  nearest_solution_found: 0.5802469135802469
  one_cycle_error_median: 0.8578848466488922
  expert_one_cycle_error_median: 2.410144235298617e-07
  expert_one_cycle_error_max: 0.6423734322892134
command: python baselines/imitation.py
git_commit: 2b931b9bb3a79a911c56683ef7baf2e9a784df27
