algo: sac
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 0
n_envs: 16
hyperparams_file: baselines/hyperparams/sac.yml
hyperparams:
  n_envs: 16
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_rate: 0.00073
  buffer_size: 1000000
  batch_size: 256
  ent_coef: auto
  gamma: 0.995
  tau: 0.02
  train_freq: 1
  gradient_steps: 2
  learning_starts: 10000
  use_sde: true
  policy_kwargs: dict(log_std_init=-3, net_arch=[256, 256])
budget:
  env_steps: 1000000
  wall_time_s: 2905.1
  cpu_time_s: 2823.2
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.7543162843554239
  final_error_max: 2.0609002842432744
  peak_torque_median: 1.296733170747757
  effort_median: 0.03538131910860143
command: python baselines/train.py --algo sac --seed 0 --no-progress
