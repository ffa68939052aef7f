# STPOTR, small: the architecture of stpotr.yaml with narrower streams and two layers,
# for tests and the CPU demo (thesis §2.3).  Only what differs from stpotr.yaml.
base: stpotr.yaml
model:
  d_pose: 128
  d_traj: 32
  gcn_hidden: 128
  layers: 2
  heads: 4
  ffn: 256
  dropout: 0.0                 # paper 0.3; without: as good or better on the sources left out, 0.83x the step
  query_embedding: broadcast   # embed the last frame once (paper: repeat); a cheaper training step
  traj_residual: mixed_velocity  # offsets from constant velocity at a learned mix of 1-4 frame ground velocities (paper: last)
  pose_residual: mean_blend      # offsets from a learned per-frame blend of the last and the mean observed pose (paper: last)
  traj_weight: 2.0             # paper 1.0; weighs the hip path up in a short run
  traj_loss: euclidean         # mean per-frame distance of the hip path (paper: per-axis MSE, whose mean fit falls short on steady walkers)
optim:
  lr: 1.0e-3
  warmup_steps: 200
  schedule: cosine             # decay to 0 at train.steps (paper: constant after warm-up)
train:
  batch_size: 32
  steps: 2000
  eval_every: 250
  checkpoint_every: 500
  ema: 0.995                   # Polyak average of the weights for validation and inference (0 = off)
  augment:                     # a body tracker's faults on the observed past, another rig's joints (paper: none)
    jitter_m: 0.01             # 1 cm Gaussian joint jitter (2 cm: more robust to jitter, 4.6 cm worse clean pose on CMU left out)
    missing: 0.1               # 10 % of the joints lost, filled as predict(valid=) fills them
    rig_joint_m: 0.03          # another rig: each window's non-root joints moved by one 3 cm offset each (past and future) ...
    rig_root_m: 0.03           # ... plus one 3 cm offset shared by all of them (where the rig puts the root); 5 cm worse on CMU left out
data:
  stride: 2
  synthetic_style: 3.0         # synthetic walkers' gait styles three times as spread as the generator's default
  synthetic_off_axis: 0.5      # half the synthetic walkers step sideways, diagonally or backwards for a while (paper: none)
  body_scale: legs             # model frame divided by the observed leg length: a smaller or larger body doing the same motion gets the same prediction, scaled (paper: none, metres)
  canonical: facing            # model-frame heading: none (world axes, paper) | facing (each window turned so the hip line's normal at the reference frame is +x; defined at rest) | velocity (observed hip motion along +x)
  # recorded sources (cmu = the carried real corpus, bvh:DIR) are split by subject: these never train;
  # test: 4 straight walks, 2 turns, 3 start/stops and a run, 20 % of the corpus seconds
  test_subjects: ["32", "37", "38", "45", "46", "83"]
  val_subjects: ["10", "16"]
