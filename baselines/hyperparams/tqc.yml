# rl-baselines3-zoo format, keyed by env id. TQC on the native vector env (16 arms), 2 gradient steps per 16 env steps.
# Budget: 1e6 env steps. Each run records its wall and CPU time in its config.yml (budget).
Underactuated2R-v0:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_rate: !!float 7.3e-4
  buffer_size: 1000000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.995
  tau: 0.02
  train_freq: 1
  gradient_steps: 2
  learning_starts: 10000
  top_quantiles_to_drop_per_net: 2
  use_sde: True
  policy_kwargs: "dict(log_std_init=-3, net_arch=[256, 256], n_critics=2)"
