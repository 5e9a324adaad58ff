algo: residual
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 1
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
  wall_time_s: 819.2
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.013267702552291372
  final_error_max: 0.5453649386735151
  peak_torque_median: 2.582022398710251
  effort_median: 6.413436892102972
command: python baselines/train.py --algo residual --seed 1 --no-progress
