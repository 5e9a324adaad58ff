# rl-baselines3-zoo format, keyed by env id. Budget: 1e5 env steps. Each run records its wall and CPU time in its config.yml (budget).
Underactuated2R-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  gamma: 0.995
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[400, 300])"
