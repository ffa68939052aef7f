optim:
  lr: 0.001
  weight_decay: 1.0e-05
  b1: 0.9
  b2: 0.999
  warmup_steps: 200
  clip_norm: 0.1
  schedule: cosine
train:
  batch_size: 32
  steps: 2000
  eval_every: 250
  checkpoint_every: 500
  keep: 3
  log_every: 50
  val_windows: 2048
  select_metric: loss
  input_noise_std: 0.0
  early_stop_patience: null
  seed: 0
  ema: 0.995
  augment:
    yaw: true
    mirror: true
    jitter_m: 0.01
    missing: 0.1
    rig_joint_m: 0.03
    rig_root_m: 0.03
data:
  past: 5
  future: 20
  stride: 2
  reference: last
  val_fraction: 0.1
  test_fraction: 0.2
  split_by: subject
  split_seed: 0
  test_clips: []
  val_clips: []
  test_subjects:
  - '32'
  - '37'
  - '38'
  - '45'
  - '46'
  - '83'
  - bandai1/giant
  - bandai1/happy
  - bandai1/normal
  val_subjects:
  - '10'
  - '16'
  - bandai1/old
  - bandai1/active
  synthetic_seed: 0
  synthetic_clips: 32
  synthetic_seconds: 20.0
  synthetic_style: 3.0
  synthetic_off_axis: 0.5
  canonical: facing
  body_scale: legs
  oversample:
    cmu: 20
    bandai1: 8
model:
  name: stpotr
  d_pose: 128
  d_traj: 32
  gcn_hidden: 128
  gcn_blocks: 1
  layers: 2
  heads: 4
  ffn: 256
  dropout: 0.0
  norm: pre
  decoder_norm: post
  shared_attention: both
  end_attention: true
  decoder_ffn_residual: false
  query_embedding: broadcast
  traj_residual: mixed_velocity
  pose_residual: mean_blend
  pose_weight: 1.0
  traj_weight: 2.0
  traj_loss: euclidean
