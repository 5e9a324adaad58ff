algo: sac
level: phase
period_steps: 100
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 1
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
  labels: 252278
  unaligned: 3722
  planner_calls: 1598
held_out_loss: 0.07034828115939042
budget:
  env_steps: 256000
  labels: 252278
  wall_time_s: 721.8
  cpu_time_s: 599.6
command: python baselines/imitation_torque.py --seeds 0 1 2 3 4
git_commit: 9277dba13c7bdae37db60d7c54153bfd99bc4355
