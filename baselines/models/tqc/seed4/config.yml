algo: tqc
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 4
n_envs: 16
hyperparams_file: baselines/hyperparams/tqc.yml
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
  top_quantiles_to_drop_per_net: 2
  use_sde: true
  policy_kwargs: dict(log_std_init=-3, net_arch=[256, 256], n_critics=2)
budget:
  env_steps: 1000000
  wall_time_s: 5295.4
  cpu_time_s: 5023.6
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.34161060660993625
  final_error_max: 1.0440291170565015
  peak_torque_median: 2.3894698917865753
  effort_median: 0.1574122402325906
command: python baselines/train.py --algo tqc --seed 4 --no-progress
 
git_commit: a729e7494b33cd03074e95dce562d3775c0e0c4a
