algo: residual
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 0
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
  wall_time_s: 1708.4
final_dev_evaluation:
  n: 10.0
  success_rate: 0.1
  convergence_time_median: 10.0
  convergence_time_p90: 10.0
  final_error_median: 0.010756814075381982
  final_error_max: 1.9005637332225467
  peak_torque_median: 2.453876808285713
  effort_median: 6.955609813983573
command: python baselines/train.py --algo residual --seed 0 --no-progress
