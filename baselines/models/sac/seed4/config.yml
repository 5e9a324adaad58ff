algo: sac
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 4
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
  wall_time_s: 2869.6
  cpu_time_s: 2727.5
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.560771686725114
  final_error_max: 2.395648468976132
  peak_torque_median: 2.0479801297187805
  effort_median: 0.09433209532148634
command: python baselines/train.py --algo sac --seed 4 --no-progress
  --max-wall-time 6000
git_commit: a729e7494b33cd03074e95dce562d3775c0e0c4a
