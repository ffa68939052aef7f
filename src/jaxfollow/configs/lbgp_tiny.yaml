# A tiny LBGP training for tests and quick demos (seconds of compute once compiled): lbgp.yaml, smaller.
base: lbgp.yaml
env:
  episode_steps: 20
  goal_controller: pursuit   # no optimiser: cheap to compile and run
  faults: {drop: 0.0, jitter: 0.0, delay: 0.0, jump: 0.0}   # a perfect tracker: the tests' learning signal stays clean
num_envs: 16
iterations: 6
chunk: 3
updates_per_iter: 2
batch_size: 32
n_step: 3
hidden: [32, 32]
init_action: []              # the untrained actor's goal at about 0 (the published code's start)
buffer_size: 2000
min_replay: 64
curriculum:
  schedule: [8, 16, 24]
  real_level: false          # synthetic people only: no recorded tracks to load
apg:
  horizon: 4
  num_envs: 8
