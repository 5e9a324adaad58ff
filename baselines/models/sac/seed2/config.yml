algo: sac
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 2
n_envs: 1
hyperparams_file: baselines/hyperparams/sac.yml
hyperparams:
  n_timesteps: 100000.0
  policy: MlpPolicy
  learning_rate: 0.00073
  buffer_size: 300000
  batch_size: 256
  ent_coef: auto
  gamma: 0.995
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  use_sde: true
  policy_kwargs: dict(log_std_init=-3, net_arch=[256, 256])
budget:
  env_steps: 100000
  wall_time_s: 1054.7
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.9673558167984124
  final_error_max: 3.1252560134363665
  peak_torque_median: 2.1024541556835175
  effort_median: 0.07668947342712373
command: python baselines/train.py --algo sac --seed 2 --no-progress
