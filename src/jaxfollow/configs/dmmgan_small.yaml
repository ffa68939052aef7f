# DMMGAN, small: the architecture of dmmgan.yaml at CPU size, for tests and the demo.
# Variants by model.name: dmmgan | mmgan (no similarity loss) | hiponly.  Only what differs from dmmgan.yaml.
base: dmmgan.yaml
model:
  d_model: 32
  layers: 1
  heads: 2
  ffn: 64
  dropout: 0.0           # paper size 0.1; without dropout the CPU step compiles much faster
  latent: 32
  z_dim: 8
  gru_hidden: 32
  hip_d: 32              # sigma, the hip module's encoder width
  hip_layers: 1
  hip_ffn: 64
  hip_gru_hidden: 64
  hip_residual: mixed_velocity  # hip GRU outputs offsets from: last (the previous hip; thesis) | mixed_velocity (+ a learned mix of the observed ground velocities)
  critic_d: 16
  critic_layers: 1
  critic_heads: 2
  critic_ffn: 32
  critic_steps: 1        # critic updates per generator update
  critic_optim: {lr: 1.0e-3}
  sim_weight: 0.0005     # eqs. 2.8-2.11; unbounded below as written, so sim_cap bounds it
  sim_steps: null        # M: the similarity loss only for the first M steps (null: the whole run)
  sim_threshold: 20.0    # epsilon of eq. 2.11 (normalised units, summed over frames)
  sim_cap: 30.0          # clip distPenalize here (a bounded loss, not in the thesis; null: eq. 2.10 as written)
optim:
  lr: 1.0e-3
  warmup_steps: 100
  schedule: cosine       # decay to 0 at train.steps
train:
  batch_size: 32
  steps: 4000
  eval_every: 250
  checkpoint_every: 500
  ema: 0.995             # Polyak average of the generator for validation and inference (0 = off)
data:
  stride: 2
