# Adapted DLow (thesis §2.2.3.2, Tables 2.1/2.2): DLow's CVAE and latent mapping
# with the hip trajectory as one more joint.  One run, two stages by step:
# the CVAE for model.cvae_steps steps, then the mapping (CVAE frozen).
model:
  name: dlow
  n_samples: 10          # N mapped latent codes (thesis N = 10)
  nz: 128                # latent size
  hidden: 128            # GRU width of the encoders and the decoder
  mlp: 300               # MLP width of the posterior and the mapping
  beta: 0.1              # CVAE KL weight
  cvae_steps: 25000      # stage 1 (CVAE) steps; the mapping trains for train.steps - cvae_steps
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
  batch_size: 16
  steps: 50000
  eval_every: 1000
  checkpoint_every: 1000
  keep: 3
  input_noise_std: 0.0
  seed: 0
  augment: {yaw: true, mirror: true}
data:
  past: 5
  future: 20
  stride: 1
  reference: last
  canonical: none
  val_fraction: 0.1
  test_fraction: 0.2
