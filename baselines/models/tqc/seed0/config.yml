algo: tqc
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 0
n_envs: 1
hyperparams_file: baselines/hyperparams/tqc.yml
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
  top_quantiles_to_drop_per_net: 2
  use_sde: true
  policy_kwargs: dict(log_std_init=-3, net_arch=[256, 256], n_critics=2)
budget:
  env_steps: 100000
  wall_time_s: 1602.6
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.732174053275882
  final_error_max: 2.934523495059878
  peak_torque_median: 2.562752068042755
  effort_median: 0.33404466387635035
command: python baselines/train.py --algo tqc --seed 0 --no-progress
