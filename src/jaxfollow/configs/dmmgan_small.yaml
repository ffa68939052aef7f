# DMMGAN, small: the architecture of configs/dmmgan.yaml at CPU size, for tests and the demo.
# Variants by model.name: dmmgan | mmgan (no similarity loss) | hiponly.
model:
  name: dmmgan
  n_samples: 10          # N generators (thesis N = 10)
  d_model: 32
  layers: 1
  heads: 2
  ffn: 64
  dropout: 0.0            # paper size 0.1; without dropout the CPU step compiles much faster
  norm: pre
  latent: 32
  z_dim: 8
  gru_hidden: 32
  hip_d: 32              # σ; at 8 (2 heads, FFN 16, GRU 32) the synthetic trajectory ADE was .121, at this size .107 (docs/experiments.md)
  hip_layers: 1
  hip_heads: 4
  hip_ffn: 64
  hip_gru_hidden: 64
  hip_detach_pose: true  # hip losses do not reach the pose module through its samples
  hip_residual: mixed_velocity  # hip GRU outputs offsets from: last (the previous hip; thesis) | mixed_velocity (+ a learned mix of the observed ground velocities)
  critic_d: 16
  critic_layers: 1
  critic_heads: 2
  critic_ffn: 32
  critic_steps: 1        # critic updates per generator update (the setting every measured small run used)
  critic_optim: {lr: 1.0e-3, b1: 0.5, b2: 0.9, weight_decay: 0.0, warmup_steps: 0, clip_norm: null, schedule: constant}
  tf_prob: 0.5           # teacher forcing: probability that a step feeds the ground truth
  adv_weight: 0.1        # generator adversarial loss (eq. 2.4)
  gp_weight: 10.0        # lambda of eq. 2.3
  best_weight: 1.0       # eq. 2.5
  best_relax: 0.0        # relaxed best loss: (1 - e) eq. 2.5 + e the mean over all N samples (0: as written); 0.1 measured less diverse with sim_cap
  tf_weight: 1.0
  sim_weight: 0.0005     # eqs. 2.8-2.11; unbounded below as written (at 0.01 it ran to -84,000 by step 60), so sim_cap bounds it
  sim_steps: null        # M: the similarity loss only for the first M steps (null: the whole run; off after M, the diversity falls back to MMGAN's)
  sim_threshold: 20.0    # epsilon of eq. 2.11 (normalised units, summed over frames)
  sim_cap: 30.0          # clip distPenalize here (a bounded loss, not in the thesis; null: eq. 2.10 as written)
  joint_weight: 0.1      # eqs. 2.12-2.14
  traj_weight: 1.0       # hip MSE relative to pose MSE in the best and teacher-forcing losses
optim:
  lr: 1.0e-3
  weight_decay: 1.0e-5
  b1: 0.9
  b2: 0.999
  warmup_steps: 100
  clip_norm: 1.0
  schedule: cosine       # decay to 0 at train.steps
train:
  batch_size: 32
  steps: 4000
  eval_every: 250
  checkpoint_every: 500
  ema: 0.995             # Polyak average of the generator for validation and inference (0 = off)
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
