algo: ppo
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.25
  n_basis: 8
  coefficient_scale: 1500.0
  joint1_to_target: true
  joint1_corrections: 3
seed: 0
method: 'loop steering: loop and gain layers of the target angle fitted by least squares
  to loops found by continuation; a residual network cloned on continuation labels,
  then DAgger rounds at the policy''s own cycle starts; analytic policy gradient through
  the cycle for `iterations` steps (0: none)'
hyperparams:
  action_weight: 10.0
  batch: 256
  bc_batch: 1024
  bc_error_floor: 0.1
  bc_iterations: 30000
  bc_learning_rate: 0.001
  check_substeps: 8
  checkpoint_every: 250
  dagger_iterations: 6000
  dagger_labels: 2000
  dagger_rounds: 3
  dagger_tasks: 1000
  degree: 32
  dev_tasks: 200
  evaluate_every: 250
  final_learning_rate: 2.0e-05
  floor: 0.0001
  grad_clip: 1.0
  held_out: 0.1
  iterations: 0
  label_data_seed: 0
  label_sets:
  - - 8000
    - 1.0
  - - 4000
    - 0.03
  label_steps: 10
  learning_rate: 0.0003
  local_learning_rate_ratio: 0.1
  local_per_piece: 400
  min_error_scale: 0.01
  pool: 30000
  refresh_every: 100
  refresh_tasks: 512
  residual_arch:
  - 512
  - 512
  - 512
  torque_margin: 0.9
  torque_weight: 10.0
local_fit:
  loop_error_median: 4.641645414471242e-05
  loop_error_p99: 0.0035471091514307556
  loop_error_max: 0.005454558051964404
  gain_relative_rms: 0.004246960452754309
  local_points: 1196
  check_points: 302
  local_success_0.01: 0.94
  local_success_0.03: 0.875
  local_success_0.1: 0.475
residual_clone:
  labels: 8595
  relative_error_median: 0.01989033818244934
  held_out_relative_error_median: 0.02152618207037449
  dev_success_0.35rad: 0.39
  dev_success_0.1rad: 0.365
  dev_success_0.05rad: 0.36
  dev_success_0.01rad: 0.36
  dev_success_rate: 0.36
  dev_final_error_median: 1.0570819505370974
dagger:
- round: 1
  visited_labels: 1308
  labels: 9903
  relative_error_median: 0.02258467674255371
  dev_success_0.35rad: 0.53
  dev_success_0.1rad: 0.45
  dev_success_0.05rad: 0.415
  dev_success_0.01rad: 0.39
  dev_success_rate: 0.39
  dev_final_error_median: 0.10839271984954889
- round: 2
  visited_labels: 1491
  labels: 11394
  relative_error_median: 0.02306828647851944
  dev_success_0.35rad: 0.685
  dev_success_0.1rad: 0.615
  dev_success_0.05rad: 0.59
  dev_success_0.01rad: 0.545
  dev_success_rate: 0.545
  dev_final_error_median: 0.002347473218833329
- round: 3
  visited_labels: 1568
  labels: 12962
  relative_error_median: 0.023658817633986473
  dev_success_0.35rad: 0.66
  dev_success_0.1rad: 0.62
  dev_success_0.05rad: 0.565
  dev_success_0.01rad: 0.53
  dev_success_rate: 0.53
  dev_final_error_median: 0.0017731160965195336
budget:
  iterations: 0
  simulated_cycles: 24000
  env_steps: 3000000
  wall_time_s: 3279.6
  cpu_time_s: 3210.6
  label_cpu_time_s: 1418.5
  label_cpu_time_note: the shared label sets' CPU time, spent once for all seeds,
    not in cpu_time_s
final_dev:
  iteration: 0
  env_steps: 3000000
  train_loss: .nan
  dev_success_0.35rad: 0.66
  dev_success_0.1rad: 0.62
  dev_success_0.05rad: 0.565
  dev_success_0.01rad: 0.53
  dev_success_rate: 0.53
  dev_final_error_median: 0.0017731160965195336
  wall_time_s: 3252.7
  cpu_time_s: 3183.7
command: python baselines/loop_steering.py --seeds 0
git_commit: 6dcf35ec9a36fa7ddc569564ff6f5f90cae6a712
