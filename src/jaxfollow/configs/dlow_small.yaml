# Adapted DLow, small: dlow.yaml at CPU size, for tests and the demo.  Only what differs from dlow.yaml.
base: dlow.yaml
model:
  nz: 16
  hidden: 32
  mlp: 64
  cvae_steps: null
  cvae_fraction: 0.5     # the CVAE for half of the run's steps (whatever --steps says), then the mapping
train:
  batch_size: 32
  steps: 2000
  eval_every: 250
  checkpoint_every: 500
data:
  stride: 2
