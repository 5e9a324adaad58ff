algo: ppo
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.25
  n_basis: 8
  coefficient_scale: 1500.0
  joint1_to_target: true
  joint1_corrections: 3
seed: 4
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
  relative_error_median: 0.019309785217046738
  held_out_relative_error_median: 0.02220047451555729
  dev_success_0.35rad: 0.325
  dev_success_0.1rad: 0.305
  dev_success_0.05rad: 0.3
  dev_success_0.01rad: 0.3
  dev_success_rate: 0.3
  dev_final_error_median: 1.3117985939432215
dagger:
- round: 1
  visited_labels: 1239
  labels: 9834
  relative_error_median: 0.02306770160794258
  dev_success_0.35rad: 0.55
  dev_success_0.1rad: 0.45
  dev_success_0.05rad: 0.43
  dev_success_0.01rad: 0.395
  dev_success_rate: 0.395
  dev_final_error_median: 0.09834711422377697
- round: 2
  visited_labels: 1414
  labels: 11248
  relative_error_median: 0.024066874757409096
  dev_success_0.35rad: 0.645
  dev_success_0.1rad: 0.575
  dev_success_0.05rad: 0.535
  dev_success_0.01rad: 0.465
  dev_success_rate: 0.465
  dev_final_error_median: 0.016519011746607446
- round: 3
  visited_labels: 1496
  labels: 12744
  relative_error_median: 0.02285054698586464
  dev_success_0.35rad: 0.67
  dev_success_0.1rad: 0.66
  dev_success_0.05rad: 0.59
  dev_success_0.01rad: 0.56
  dev_success_rate: 0.56
  dev_final_error_median: 0.0014521853287714492
budget:
  iterations: 0
  simulated_cycles: 24000
  env_steps: 3000000
  wall_time_s: 4983.8
  cpu_time_s: 3538.4
  label_cpu_time_s: 1418.5
  label_cpu_time_note: the shared label sets' CPU time, spent once for all seeds,
    not in cpu_time_s
final_dev:
  iteration: 0
  env_steps: 3000000
  train_loss: .nan
  dev_success_0.35rad: 0.67
  dev_success_0.1rad: 0.66
  dev_success_0.05rad: 0.59
  dev_success_0.01rad: 0.56
  dev_success_rate: 0.56
  dev_final_error_median: 0.0014521853287714492
  wall_time_s: 4955.9
  cpu_time_s: 3510.5
command: python baselines/loop_steering.py --seeds 4 --dagger-rounds 3
git_commit: 0c98f4828168f2a3dcfedb643a915eb5012aa9a0
