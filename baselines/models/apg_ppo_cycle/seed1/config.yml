algo: ppo
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.0
  n_basis: 8
  coefficient_scale: 1500.0
  joint1_to_target: true
seed: 1
method: PPO fine-tuning of baselines/models/apg_cycle/seed1
init_from: baselines/models/apg_cycle/seed1
hyperparams:
  timesteps: 20000
  n_envs: 4
  n_steps: 64
  batch_size: 64
  n_epochs: 5
  learning_rate: 3.0e-05
  clip_range: 0.1
  gamma: 0.9
  gae_lambda: 0.9
  value_warmup: 10
  evaluate_every: 5000
  dev_tasks: 200
budget:
  fine_tuning_cycles: 22784
  env_steps: 93926400
  wall_time_s: 1902.3
  cpu_time_s: 963.9
  fine_tuning_wall_time_s: 67.6
dev_before:
  env_steps: 91648000
  fine_tuning_cycles: 0
  dev_success_0.35rad: 0.76
  dev_success_0.1rad: 0.36
  dev_success_0.05rad: 0.195
  dev_success_0.01rad: 0.03
  dev_success_rate: 0.03
  dev_final_error_median: 0.12309337560589102
  wall_time_s: 1834.7
final_dev:
  env_steps: 93926400
  fine_tuning_cycles: 22784
  dev_success_0.35rad: 0.64
  dev_success_0.1rad: 0.24
  dev_success_0.05rad: 0.15
  dev_success_0.01rad: 0.04
  dev_success_rate: 0.04
  dev_final_error_median: 0.2274003344960489
  wall_time_s: 1894.7
command: python baselines/finetune_cycle.py --seeds 0 1
git_commit: cafed3fb08f575373f4b4ba046153ed30436c7e3
