algo: residual
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 4
n_envs: 1
hyperparams_file: baselines/hyperparams/residual.yml
hyperparams:
  n_timesteps: 50000.0
  policy: MlpPolicy
  learning_rate: 0.0003
  buffer_size: 100000
  batch_size: 256
  ent_coef: auto
  gamma: 0.99
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 2000
  policy_kwargs: dict(log_std_init=-3, net_arch=[256, 256])
budget:
  env_steps: 50000
  wall_time_s: 2392.4
  cpu_time_s: 2376.8
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.5148782329494679
  final_error_max: 1.0871329244101138
  peak_torque_median: 5.0
  effort_median: 80.5130251011529
command: python baselines/train.py --algo residual --seed 4 --no-progress
git_commit: a729e7494b33cd03074e95dce562d3775c0e0c4a
