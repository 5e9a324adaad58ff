algo: ppo
env_id: Underactuated2R-v0
env_kwargs:
  reward_type: log
seed: 4
n_envs: 64
hyperparams_file: baselines/hyperparams/ppo_log.yml
hyperparams:
  env_kwargs:
    reward_type: log
  n_envs: 64
  n_timesteps: 20000000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 256
  batch_size: 4096
  gae_lambda: 0.95
  gamma: 0.995
  n_epochs: 5
  ent_coef: 0.0
  learning_rate: lin_3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs: dict(log_std_init=-1.0, ortho_init=False, activation_fn=nn.Tanh,
    net_arch=dict(pi=[256, 256], vf=[256, 256]))
budget:
  env_steps: 20003456
  wall_time_s: 2833.2
  cpu_time_s: 2707.1
final_dev_evaluation:
  n: 10.0
  success_rate: 0.0
  convergence_time_median: .nan
  convergence_time_p90: .nan
  final_error_median: 1.4567434052424826
  final_error_max: 2.8551118951610484
  peak_torque_median: 5.0
  effort_median: 133.97756935320112
command: python baselines/train.py --algo ppo --seed 4 --no-progress --conf-file baselines/hyperparams/ppo_log.yml
 
git_commit: a729e7494b33cd03074e95dce562d3775c0e0c4a
