algo: sac
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 3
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
  wall_time_s: 2774.6
  cpu_time_s: 2711.8
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.5133529257234617
  final_error_max: 2.31936721379172
  peak_torque_median: 0.6879831850528717
  effort_median: 0.006448632770220897
command: python baselines/train.py --algo sac --seed 3 --no-progress --max-wall-time 3000
git_commit: a310a7ea8b1c85f064a3fca91a997636d6d7c24b
