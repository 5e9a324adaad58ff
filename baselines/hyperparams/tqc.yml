# rl-baselines3-zoo format, keyed by env id. Budget: 1e5 env steps (about 15-20 CPU-minutes here).
Underactuated2R-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.995
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  top_quantiles_to_drop_per_net: 2
  use_sde: True
  policy_kwargs: "dict(log_std_init=-3, net_arch=[256, 256], n_critics=2)"
