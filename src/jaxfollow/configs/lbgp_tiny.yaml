# A tiny LBGP training for tests and quick demos (seconds of compute once compiled).
variant: lbgp
env:
  episode_steps: 20
  goal_controller: pursuit   # no optimiser: cheap to compile and run
num_envs: 16
unroll: 8
iterations: 6
chunk: 3
updates_per_iter: 2
batch_size: 32
n_step: 3
hidden: [32, 32]
buffer_size: 2000
min_replay: 64
curriculum:
  mode: schedule
  schedule: [8, 16, 24]
apg:
  horizon: 4
  num_envs: 8
