# The main job (`python -m jaxfollow.demo`): what it builds, trains and evaluates.
# Every key can be overridden: --set synthetic.n_clips=40
out: runs/demo
seed: 0
synthetic:            # the embedded procedural dataset (jaxfollow.data.synthetic)
  n_clips: 160
  seconds: 20.0
  seed: 0
  val_fraction: 0.1
  test_fraction: 0.2
cmu:                  # the CMU clips carried in src/jaxfollow/assets/cmu
  test: [cmu_16_11, cmu_005_01_iclone]     # never trained on
  val: [cmu_003_02_iclone]
windows:
  past: 5
  future: 20
  stride: 2           # evaluation windows
figures:
  n_windows: 3
