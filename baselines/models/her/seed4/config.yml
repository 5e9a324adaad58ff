algo: her
env_id: Underactuated2RGoal-v0
env_kwargs:
  reward_type: sparse
seed: 4
n_envs: 8
hyperparams_file: baselines/hyperparams/her.yml
hyperparams:
  n_envs: 8
  n_timesteps: 1000000.0
  env_kwargs:
    reward_type: sparse
  policy: MultiInputPolicy
  learning_rate: 0.00073
  buffer_size: 1000000
  batch_size: 256
  ent_coef: auto
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: dict(goal_selection_strategy='future', n_sampled_goal=4)
  policy_kwargs: dict(net_arch=[256, 256])
  callback:
  - underactuated2r.envs.curriculum.ToleranceCurriculum:
      start_pos_tol: 0.35
      end_pos_tol: 0.01
      start_vel_tol: 1.0
      end_vel_tol: 0.05
      levels: 6
      promote_at: 0.5
      window: 50
budget:
  env_steps: 1000000
  wall_time_s: 2426.8
  cpu_time_s: 1733.4
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 0.4843536804566013
  final_error_max: 2.419557920191746
  peak_torque_median: 3.5596366226673126
  effort_median: 1.3064249145613784
curriculum:
  final_pos_tol: 0.35
  final_vel_tol: 1.0
  promotions: []
command: python baselines/train.py --algo her --seed 4 --no-progress
git_commit: a729e7494b33cd03074e95dce562d3775c0e0c4a
