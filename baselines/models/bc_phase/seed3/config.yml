algo: sac
level: phase
period_steps: 100
env_id: Underactuated2R-v0
env_kwargs: {}
seed: 3
method: behaviour cloning on the expert's own rollouts (expert torque labels)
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
  env_steps: 160000
  labels: 160000
  unaligned: 0
  planner_calls: 641
held_out_loss: 0.0031680191022690585
budget:
  env_steps: 160000
  labels: 160000
  wall_time_s: 240.3
  cpu_time_s: 172.0
command: python baselines/imitation_torque.py --seeds 0 1 2 3 4
git_commit: 9277dba13c7bdae37db60d7c54153bfd99bc4355
