# rl-baselines3-zoo format: SAC with HerReplayBuffer on the goal-conditioned (Dict) env, sparse reward
# (0 inside the tolerance, -1 outside) and a tolerance curriculum from 0.35 rad / 1 rad/s down to 0.01 rad / 0.05 rad/s.
# Train with: python -m rl_zoo3.train --algo sac --env Underactuated2RGoal-v0 --gym-packages underactuated2r --conf-file baselines/hyperparams/her.yml
# Budget: 1e6 env steps on 8 envs, 1 gradient step per 8 env steps. Each run records its wall and CPU time in its config.yml (budget).
Underactuated2RGoal-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  env_kwargs: {reward_type: sparse}
  policy: 'MultiInputPolicy'
  learning_rate: !!float 7.3e-4
  buffer_size: 1000000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[256, 256])"
  callback:
    - underactuated2r.envs.curriculum.ToleranceCurriculum:
        start_pos_tol: 0.35
        end_pos_tol: 0.01
        start_vel_tol: 1.0
        end_vel_tol: 0.05
        levels: 6
        promote_at: 0.5
        window: 50
