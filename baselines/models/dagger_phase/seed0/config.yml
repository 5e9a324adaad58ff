algo: sac
level: phase
period_steps: 100
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 0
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
  labels: 251330
  unaligned: 4670
  planner_calls: 1599
held_out_loss: 0.05023881011029641
budget:
  env_steps: 256000
  labels: 251330
  wall_time_s: 813.1
  cpu_time_s: 597.5
command: python baselines/imitation_torque.py --seeds 0 1 2 3 4
git_commit: 0d16a32ff1436f60bca42803dfe0e5b756b189fb
