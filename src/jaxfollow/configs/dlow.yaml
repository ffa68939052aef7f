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
  cvae_fraction: null    # with cvae_steps null: stage 1 is this fraction (0-1) of the run's train.steps
  d_scale: 100.0         # diversity loss exp(-d^2 / d_scale)
  div_weight: 25.0
  recon_weight: 2.0      # best-of-N reconstruction of the mapping stage
  kl_weight: 1.0         # KL of each mapped code
optim:                   # the rest: the training defaults (jaxfollow.training.config.DEFAULTS)
  lr: 1.0e-3
  weight_decay: 0.0
  warmup_steps: 0
  clip_norm: 1.0
