algo: ppo
level: cycle
env_id: Underactuated2RCycle-v0
env_kwargs:
  period: 1.0
  n_basis: 8
  coefficient_scale: 1500.0
  joint1_to_target: true
seed: 3
method: PPO fine-tuning of baselines/models/apg_cycle/seed3
init_from: baselines/models/apg_cycle/seed3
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
  wall_time_s: 1316.4
  cpu_time_s: 913.5
  fine_tuning_wall_time_s: 60.0
dev_before:
  env_steps: 91648000
  fine_tuning_cycles: 0
  dev_success_0.35rad: 0.78
  dev_success_0.1rad: 0.38
  dev_success_0.05rad: 0.205
  dev_success_0.01rad: 0.065
  dev_success_rate: 0.065
  dev_final_error_median: 0.11700485885911382
  wall_time_s: 1256.4
final_dev:
  env_steps: 93926400
  fine_tuning_cycles: 22784
  dev_success_0.35rad: 0.66
  dev_success_0.1rad: 0.265
  dev_success_0.05rad: 0.115
  dev_success_0.01rad: 0.025
  dev_success_rate: 0.025
  dev_final_error_median: 0.21152719383817753
  wall_time_s: 1310.3
command: python baselines/finetune_cycle.py --seeds 3 4
git_commit: cafed3fb08f575373f4b4ba046153ed30436c7e3
