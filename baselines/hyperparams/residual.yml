# rl-baselines3-zoo format. Residual RL: SAC learns a correction (scaled by 0.2) to SteeringExpert's action.
# Trained through baselines/train.py --algo residual (the env is wrapped in ResidualExpertWrapper).
# Budget: 5e4 env steps; the expert plans inside every env step, so this is the costliest row per step. Each run records its wall and CPU time in its config.yml (budget).
Underactuated2R-v0:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 100000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.99
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 2000
  policy_kwargs: "dict(log_std_init=-3, net_arch=[256, 256])"
