algo: ppo
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.0
  n_basis: 8
  coefficient_scale: 1500.0
  joint1_to_target: true
seed: 2
method: analytic policy gradient through a differentiable rollout of the cycle, on-policy
  states
hyperparams:
  net_arch:
  - 256
  - 256
  - 256
  learning_rate: 0.001
  final_learning_rate: 5.0e-05
  batch: 256
  iterations: 3000
  min_error_scale: 1.0
  label_tasks: 0
  bc_iterations: 0
  anchor_weight: 0.0
  anchor_iterations: 2000
  pool: 30000
  refresh_every: 100
  refresh_tasks: 512
  train_substeps: 1
  floor: 0.0001
  torque_margin: 0.9
  torque_weight: 10.0
  action_weight: 10.0
  grad_clip: 1.0
  dev_tasks: 200
  evaluate_every: 500
  checkpoint_every: 250
budget:
  iterations: 3000
  expert_labels: 0
  label_tasks: 0
  simulated_cycles: 916480
  env_steps: 91648000
  wall_time_s: 1712.5
  cpu_time_s: 911.1
final_dev:
  iteration: 3000
  env_steps: 91648000
  train_loss: -1.8276102794784013
  dev_success_0.35rad: 0.76
  dev_success_0.1rad: 0.375
  dev_success_0.05rad: 0.215
  dev_success_0.01rad: 0.04
  dev_success_rate: 0.04
  dev_final_error_median: 0.10949533669791954
  wall_time_s: 1701.8
  cpu_time_s: 904.4
command: python baselines/cycle_gradient.py --seeds 0 1 2 3 4 --jobs 3
git_commit: cafed3fb08f575373f4b4ba046153ed30436c7e3
