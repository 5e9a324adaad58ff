algo: her
env_id: Underactuated2RGoal-v0
env_kwargs: {}
seed: 1
n_envs: 1
hyperparams_file: baselines/hyperparams/her.yml
hyperparams:
  n_timesteps: 100000.0
  policy: MultiInputPolicy
  learning_rate: 0.00073
  buffer_size: 300000
  batch_size: 256
  ent_coef: auto
  gamma: 0.995
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: dict(goal_selection_strategy='future', n_sampled_goal=4)
  policy_kwargs: dict(net_arch=[256, 256])
budget:
  env_steps: 100000
  wall_time_s: 2313.9
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.6532737297968789
  final_error_max: 2.959178227527047
  peak_torque_median: 3.015345335006714
  effort_median: 0.1587003906072746
command: python baselines/train.py --algo her --seed 1 --no-progress
