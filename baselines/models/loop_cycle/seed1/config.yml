algo: ppo
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.25
  n_basis: 8
  coefficient_scale: 1500.0
  joint1_to_target: true
  joint1_corrections: 3
seed: 1
method: 'loop steering: loop and gain layers of the target angle fitted by least squares
  to loops found by continuation; a residual network cloned on continuation labels,
  then DAgger rounds at the policy''s own cycle starts; analytic policy gradient through
  the cycle for `iterations` steps (0: none)'
hyperparams:
  degree: 32
  local_per_piece: 400
  residual_arch:
  - 512
  - 512
  - 512
  label_sets:
  - - 8000
    - 1.0
  - - 4000
    - 0.03
  label_data_seed: 0
  held_out: 0.1
  bc_iterations: 30000
  bc_learning_rate: 0.001
  bc_batch: 1024
  dagger_rounds: 1
  dagger_tasks: 1000
  dagger_labels: 2000
  dagger_iterations: 6000
  bc_error_floor: 0.1
  iterations: 0
  learning_rate: 0.0003
  final_learning_rate: 2.0e-05
  local_learning_rate_ratio: 0.1
  batch: 256
  pool: 30000
  refresh_every: 100
  refresh_tasks: 512
  min_error_scale: 0.01
  floor: 0.0001
  torque_margin: 0.9
  torque_weight: 10.0
  action_weight: 10.0
  grad_clip: 1.0
  dev_tasks: 200
  evaluate_every: 250
  checkpoint_every: 250
local_fit:
  loop_error_median: 4.641645396538721e-05
  loop_error_p99: 0.003547109172282867
  loop_error_max: 0.005454558055231183
  gain_relative_rms: 0.004246962422607437
  local_points: 1196
  check_points: 302
  local_success_0.01: 0.94
  local_success_0.03: 0.875
  local_success_0.1: 0.475
residual_clone:
  labels: 8603
  relative_error_median: 0.020111098885536194
  held_out_relative_error_median: 0.02164418436586857
  dev_success_0.35rad: 0.295
  dev_success_0.1rad: 0.265
  dev_success_0.05rad: 0.255
  dev_success_0.01rad: 0.255
  dev_success_rate: 0.255
  dev_final_error_median: 1.3877418683962153
dagger:
- round: 1
  visited_labels: 1238
  labels: 9841
  relative_error_median: 0.023264992982149124
  dev_success_0.35rad: 0.56
  dev_success_0.1rad: 0.495
  dev_success_0.05rad: 0.465
  dev_success_0.01rad: 0.415
  dev_success_rate: 0.415
  dev_final_error_median: 0.0452205770027079
budget:
  iterations: 0
  simulated_cycles: 8000
  env_steps: 1000000
  wall_time_s: 2362.7
  cpu_time_s: 2340.5
  label_cpu_time_s: 1026.8
  label_cpu_time_note: the shared label sets' CPU time, spent once for all seeds,
    not in cpu_time_s
final_dev:
  iteration: 0
  env_steps: 0
  train_loss: .nan
  dev_success_0.35rad: 0.56
  dev_success_0.1rad: 0.495
  dev_success_0.05rad: 0.465
  dev_success_0.01rad: 0.415
  dev_success_rate: 0.415
  dev_final_error_median: 0.0452205770027079
  wall_time_s: 2344.6
  cpu_time_s: 2322.5
command: python baselines/loop_steering.py --seeds 1 3
git_commit: 7c3f31c2624b91cecebb76b60b2126bfc34e7775
