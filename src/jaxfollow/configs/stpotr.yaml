# STPOTR at paper size (thesis §2.3.2.2-2.3.2.3; published details in
# reference/prediction-notes.md).  Train on Human3.6M (S1 S5 S6 S7 S8).
# optim / train / data: the training defaults (jaxfollow.training.config.DEFAULTS; the
# thesis's AdamW, lr 1e-4, weight decay 1e-5, 10000 warm-up steps, clip 0.1, batch 16).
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
  pose_residual: last         # published: pose offsets from the last observed pose | mean_blend (a learned per-frame blend towards the observed mean pose)
  pose_weight: 1.0
  traj_weight: 1.0
  traj_loss: mse              # published: per-axis MSE of the hip path | euclidean (mean per-frame distance, a median-like fit)
