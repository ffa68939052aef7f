# STPOTR at paper size (thesis §2.3.2.2-2.3.2.3; published details in
# reference/prediction-notes.md).  Train on Human3.6M (S1 S5 S6 S7 S8).
model:
  name: stpotr
  d_pose: 512            # pose stream width D_Pose
  d_traj: 64             # trajectory stream width D_Traj
  gcn_hidden: 512        # GCN embedding hidden width (3 -> 512 -> D)
  gcn_blocks: 1          # residual blocks of two graph convolutions
  layers: 4              # encoder and decoder layers per stream
  heads: 8
  ffn: 2048
  dropout: 0.3
  norm: pre              # encoder layers: pre | post   (Table 2.4 "Post Normalized" = post)
  decoder_norm: post     # published decoder: residual then LayerNorm
  shared_attention: both # both (thesis "Ours") | pose_only | none | bidirectional
  end_attention: true
  decoder_ffn_residual: false   # published decoder returns the FFN output without residual
  query_embedding: repeat        # the 20 query copies go through the embedding (published)
  traj_residual: last         # published: trajectory offsets from the last observed hip
  pose_weight: 1.0
  traj_weight: 1.0
optim:
  lr: 1.0e-4
  weight_decay: 1.0e-5
  b1: 0.9
  b2: 0.999
  warmup_steps: 10000
  clip_norm: 0.1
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
  canonical: none          # model-frame heading: none (world axes, paper) | facing | velocity
  val_fraction: 0.1
  test_fraction: 0.2
