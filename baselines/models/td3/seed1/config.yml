algo: td3
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 1
n_envs: 1
hyperparams_file: baselines/hyperparams/td3.yml
hyperparams:
  n_timesteps: 100000.0
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  batch_size: 256
  gamma: 0.995
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: dict(net_arch=[400, 300])
budget:
  env_steps: 100000
  wall_time_s: 1512.8
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.7080057755529563
  final_error_max: 2.26765245991354
  peak_torque_median: 4.413189738988876
  effort_median: 0.6004114619793746
command: python baselines/train.py --algo td3 --seed 1 --no-progress
