# rl-baselines3-zoo format: SAC with HerReplayBuffer on the goal-conditioned (Dict) env.
# Train with: python -m rl_zoo3.train --algo sac --env Underactuated2RGoal-v0 --gym-packages underactuated2r --conf-file baselines/hyperparams/her.yml
# Budget: 1e5 env steps (about 12-15 CPU-minutes here).
Underactuated2RGoal-v0:
  n_timesteps: !!float 1e5
  policy: 'MultiInputPolicy'
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.995
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[256, 256])"
