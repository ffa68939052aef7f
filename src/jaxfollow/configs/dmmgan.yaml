# DMMGAN at thesis size (§2.2; sizes the thesis leaves open are our choices).
# Variants by model.name: dmmgan | mmgan (no similarity loss) | hiponly (hip
# module without the predicted-pose input).  Train on Human3.6M (S1 S5 S6 S7 S8).
model:
  name: dmmgan
  n_samples: 10          # N generators (thesis N = 10)
  d_model: 256           # pose encoder width
  layers: 4
  heads: 8
  ffn: 1024
  dropout: 0.1
  norm: pre
  latent: 256            # l_E
  z_dim: 64              # one prior z_n = f(l_E)_n
  gru_hidden: 256        # pose generator GRUs
  hip_d: 64              # sigma, the hip module's encoder width
  hip_layers: 2
  hip_heads: 4
  hip_ffn: 256
  hip_gru_hidden: 128
  hip_detach_pose: true  # hip losses do not reach the pose module through its samples
  hip_residual: last     # hip GRU outputs offsets from: last (the previous hip) | mixed_velocity (+ a learned mix of the observed ground velocities)
  critic_d: 128
  critic_layers: 2
  critic_heads: 4
  critic_ffn: 512
  critic_steps: 5        # critic updates per generator update
  critic_optim: {lr: 1.0e-4, b1: 0.5, b2: 0.9, weight_decay: 0.0, warmup_steps: 0, clip_norm: null, schedule: constant}
  tf_prob: 0.5           # teacher forcing: probability that a step feeds the ground truth
  adv_weight: 0.1        # generator adversarial loss (eq. 2.4)
  gp_weight: 10.0        # lambda of eq. 2.3
  best_weight: 1.0       # eq. 2.5
  best_relax: 0.0        # relaxed best loss: (1 - e) eq. 2.5 + e the mean over all N samples (0: as written)
  tf_weight: 1.0
  sim_weight: 0.01       # eqs. 2.8-2.11
  sim_steps: 20000       # M: similarity loss only for the first M steps
  sim_threshold: 0.5     # epsilon of eq. 2.11 (normalised units, summed over frames)
  sim_cap: null          # clip distPenalize here (a bounded loss, not in the thesis; null: eq. 2.10 as written)
  joint_weight: 0.1      # eqs. 2.12-2.14
  traj_weight: 1.0       # hip MSE relative to pose MSE in the best and teacher-forcing losses
  traj_loss: mse         # their hip term: mse (eq. 2.5) | euclidean (the mean per-frame distance, STPOTR's option)
  base: null             # an STPOTR run's config (model + data) whose prediction the generators refine; set by --base / the demo's dmmgan.base
  centre: false          # with base: each window's samples shifted so that their mean is the base's prediction
optim:                   # the rest: the training defaults (jaxfollow.training.config.DEFAULTS)
  warmup_steps: 1000
  clip_norm: 1.0
