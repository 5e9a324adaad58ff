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
method: 'loop steering: loop and gain networks of the target angle fitted to loops
  found by continuation, then a residual network trained by analytic policy gradient
  through the cycle on on-policy states'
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
  held_out: 0.1
  bc_iterations: 30000
  bc_learning_rate: 0.001
  bc_batch: 1024
  dagger_rounds: 0
  dagger_tasks: 1000
  dagger_labels: 3000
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
  loop_error_median: 4.645026188258457e-05
  loop_error_p99: 0.0035471095713276706
  loop_error_max: 0.005454580688234589
  gain_relative_rms: 0.0042469619926168755
  local_points: 1196
  check_points: 302
  local_success_0.01: 0.94
  local_success_0.03: 0.875
  local_success_0.1: 0.475
residual_clone:
  labels: 8599
  relative_error_median: 0.017999345436692238
  held_out_relative_error_median: 0.021196192130446434
  dev_success_0.35rad: 0.43
  dev_success_0.1rad: 0.4
  dev_success_0.05rad: 0.395
  dev_success_0.01rad: 0.395
  dev_success_rate: 0.395
  dev_final_error_median: 0.5394035916945772
dagger: []
budget:
  iterations: 0
  simulated_cycles: 0
  env_steps: 0
  wall_time_s: 1003.3
  cpu_time_s: 995.6
final_dev:
  iteration: 0
  env_steps: 0
  train_loss: .nan
  dev_success_0.35rad: 0.43
  dev_success_0.1rad: 0.4
  dev_success_0.05rad: 0.395
  dev_success_0.01rad: 0.395
  dev_success_rate: 0.395
  dev_final_error_median: 0.5394035916945772
  wall_time_s: 988.0
  cpu_time_s: 980.3
command: python baselines/loop_steering.py --seeds 0 --output-root /work/runs/s9/loop3
git_commit: 0197b8d0ef94dd2839b5e8cd1afd603c80f69bb0
