# rl-baselines3-zoo format, keyed by env id. PPO on the native vector env (64 arms), large batches.
# Budget: 2e7 env steps, one torch thread. Each run records its wall and CPU time in its config.yml (budget).
Underactuated2R-v0:
  n_envs: 64
  n_timesteps: !!float 2e7
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.995}"
  n_steps: 256
  batch_size: 4096
  gae_lambda: 0.95
  gamma: 0.995
  n_epochs: 5
  ent_coef: 0.0
  learning_rate: lin_3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  use_sde: True
  sde_sample_freq: 4
  policy_kwargs: "dict(log_std_init=-1.0, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
