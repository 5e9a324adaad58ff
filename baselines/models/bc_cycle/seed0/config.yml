algo: sac
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.0
  n_basis: 8
  coefficient_scale: 1500.0
seed: 0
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
  planner_calls: 1496
  planner_time_s: 73.4697064499851
  expert_labels: 1230
  continuation_labels: 0
  continuation_failures: 0
  hold_labels: 1134
  skipped_stretched: 255
  skipped_failed: 11
  clipped: 0
budget:
  labels: 2364
  planner_calls: 1496
  planner_time_s: 73.5
  cycle_env_steps: 1230
  wall_time_s: 142.6
  cpu_time_s: 85.1
held_out:
  states: 81
  mse_vs_expert_label: 0.015056004281358242
  mse_vs_nearest_solution: 0.0036629805785300795
  nearest_solution_found: 0.6790123456790124
  one_cycle_error_median: 0.7558618438639226
  expert_one_cycle_error_median: 2.410144235298617e-07
  expert_one_cycle_error_max: 0.6423734322892134
command: python baselines/imitation.py
git_commit: 2b931b9bb3a79a911c56683ef7baf2e9a784df27
