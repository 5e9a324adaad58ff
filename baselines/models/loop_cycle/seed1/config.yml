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
  relative_error_median: 0.019311264157295227
  held_out_relative_error_median: 0.02124381810426712
  dev_success_0.35rad: 0.375
  dev_success_0.1rad: 0.35
  dev_success_0.05rad: 0.345
  dev_success_0.01rad: 0.345
  dev_success_rate: 0.345
  dev_final_error_median: 0.8994367269113954
dagger:
- round: 1
  visited_labels: 1265
  labels: 9860
  relative_error_median: 0.022647542878985405
  dev_success_0.35rad: 0.505
  dev_success_0.1rad: 0.455
  dev_success_0.05rad: 0.45
  dev_success_0.01rad: 0.42
  dev_success_rate: 0.42
  dev_final_error_median: 0.20771584356775719
- round: 2
  visited_labels: 1450
  labels: 11310
  relative_error_median: 0.02356482855975628
  dev_success_0.35rad: 0.66
  dev_success_0.1rad: 0.6
  dev_success_0.05rad: 0.555
  dev_success_0.01rad: 0.505
  dev_success_rate: 0.505
  dev_final_error_median: 0.003616632502441597
- round: 3
  visited_labels: 1499
  labels: 12809
  relative_error_median: 0.023426860570907593
  dev_success_0.35rad: 0.695
  dev_success_0.1rad: 0.67
  dev_success_0.05rad: 0.655
  dev_success_0.01rad: 0.615
  dev_success_rate: 0.615
  dev_final_error_median: 0.0010646286452482556
budget:
  iterations: 0
  simulated_cycles: 24000
  env_steps: 3000000
  wall_time_s: 5725.0
  cpu_time_s: 3288.2
  label_cpu_time_s: 1418.5
  label_cpu_time_note: the shared label sets' CPU time, spent once for all seeds,
    not in cpu_time_s
final_dev:
  iteration: 0
  env_steps: 3000000
  train_loss: .nan
  dev_success_0.35rad: 0.695
  dev_success_0.1rad: 0.67
  dev_success_0.05rad: 0.655
  dev_success_0.01rad: 0.615
  dev_success_rate: 0.615
  dev_final_error_median: 0.0010646286452482556
  wall_time_s: 5667.8
  cpu_time_s: 3259.1
command: python baselines/loop_steering.py --seeds 0 1 2 3 4 --workers 1 --threads
  1
git_commit: 285037562a56eece7a5a700b455772d01cc357f5
