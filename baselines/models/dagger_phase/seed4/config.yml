algo: sac
level: phase
period_steps: 100
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 4
method: DAgger, expert torque labels, beta = 0.5^iteration per step, 4 iterations
  after BC
hyperparams:
  net_arch:
    pi:
    - 256
    - 256
    qf:
    - 64
    - 64
  optimizer: Adam
  lr: 0.001
  batch: 512
  epochs: 60
sizes:
  episode_steps: 400
  bc_tasks: 400
  dagger_iterations: 4
  dagger_tasks: 60
  epochs: 60
  held_out_tasks: 20
  dev_tasks: 10
  eval_tasks: 100
counts:
  env_steps: 256000
  labels: 251815
  unaligned: 4185
  planner_calls: 1600
held_out_loss: 0.04910685285529627
budget:
  env_steps: 256000
  labels: 251815
  wall_time_s: 959.6
  cpu_time_s: 654.3
command: python baselines/imitation_torque.py --seeds 0 1 2 3 4
git_commit: 57fd7e6aee32398834afcea68d7917350190b79f
