# Adapted DLow, small: configs/dlow.yaml at CPU size, for tests and the demo.
model:
  name: dlow
  n_samples: 10          # N mapped latent codes (thesis N = 10)
  nz: 16
  hidden: 32
  mlp: 64
  beta: 0.1              # CVAE KL weight
  cvae_steps: 1000
  d_scale: 100.0         # diversity loss exp(-d^2 / d_scale)
  div_weight: 25.0
  recon_weight: 2.0      # best-of-N reconstruction of the mapping stage
  kl_weight: 1.0         # KL of each mapped code
optim:
  lr: 1.0e-3
  weight_decay: 0.0
  b1: 0.9
  b2: 0.999
  warmup_steps: 0
  clip_norm: 1.0
train:
  batch_size: 32
  steps: 2000
  eval_every: 250
  checkpoint_every: 500
  keep: 3
  input_noise_std: 0.0
  seed: 0
  augment: {yaw: true, mirror: true}
data:
  past: 5
  future: 20
  stride: 2
  reference: last
  canonical: none
  val_fraction: 0.1
  test_fraction: 0.2
