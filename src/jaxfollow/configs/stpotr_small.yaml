# STPOTR, small: the same architecture as configs/stpotr.yaml with narrower
# streams and two layers, for tests and the CPU demo (thesis §2.3; see
# configs/stpotr.yaml for the paper size).
model:
  name: stpotr
  d_pose: 128
  d_traj: 32
  gcn_hidden: 128
  gcn_blocks: 1
  layers: 2
  heads: 4
  ffn: 256
  dropout: 0.1           # paper 0.3; a short CPU run converges faster with less
  norm: pre
  decoder_norm: post
  shared_attention: both
  end_attention: true
  decoder_ffn_residual: false
  query_embedding: broadcast   # embed the last frame once (paper: repeat); ~5x cheaper training step
  traj_residual: mixed_velocity  # offsets from constant velocity at a learned mix of 1-4 frame ground velocities (paper: last); see README
  pose_weight: 1.0
  traj_weight: 2.0            # paper 1.0; weighs the hip path up in a short run
optim:
  lr: 1.0e-3
  weight_decay: 1.0e-5
  b1: 0.9
  b2: 0.999
  warmup_steps: 200
  schedule: cosine           # decay to 0 at train.steps (paper: constant after warm-up)
  clip_norm: 0.1
train:
  batch_size: 32
  steps: 2000
  eval_every: 250
  checkpoint_every: 500
  keep: 3
  input_noise_std: 0.0
  seed: 0
  ema: 0.995              # Polyak average of the weights for validation and inference (0 = off)
  augment: {yaw: true, mirror: true}
data:
  past: 5
  future: 20
  stride: 2
  reference: last
  canonical: facing        # model-frame heading: none (world axes, paper) | facing (each window turned so the hip line's normal at the reference frame is +x; defined at rest) | velocity (observed hip motion along +x)
  val_fraction: 0.1
  test_fraction: 0.2
  # recorded sources (cmu = the carried real corpus, bvh:DIR) are split by subject: these never train;
  # test: 4 straight walks, 2 turns, 3 start/stops and a run, 20 % of the corpus seconds
  test_subjects: ["32", "37", "38", "45", "46", "83"]
  val_subjects: ["10", "16"]
