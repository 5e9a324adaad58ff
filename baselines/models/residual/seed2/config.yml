algo: residual
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 2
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
  wall_time_s: 668.0
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.013306150851966292
  final_error_max: 0.5747405740384632
  peak_torque_median: 2.3685891181230545
  effort_median: 6.947947659088329
command: python baselines/train.py --algo residual --seed 2 --no-progress
