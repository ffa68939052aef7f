# LBGP / E2E / APG training (thesis §3.2.2.3; follow-notes.md): jaxfollow.rl.load_config("lbgp.yaml").
# scripts/train_lbgp.py --variant lbgp|e2e|apg [--no-curriculum] [--seeds K] [--set key=value ...]
# Every other key takes its jaxfollow.rl.config.TrainConfig default (the same run: sized for a
# 15-minute run on a 2-core CPU; the published code's settings are in TrainConfig's docstring).
env:                    # follow.world.EnvConfig fields (action follows the variant)
  episode_steps: 80     # the episode length v_max and the curriculum counts are set for
  straight_speed: [0.0, 1.0]  # m/s; [0.0, ...] includes standing people (the world's default starts at 0.2)
  faults: {drop: 0.2, jitter: 0.03, delay: 0.2, jump: 0.02, randomize: true}  # a faulty person tracker, levels drawn per episode in [0, these] (follow.world.faults)
curriculum:
  schedule: [510, 700, 1000, 1500]  # finished episodes before leaving each level (the code's counts; the last for real_level)
  thresholds: [20.0, 15.0, 15.0]  # mode threshold: exploiting return that advances each level
  levels:               # probabilities over straight, circle, curve, drawn path, real (ETH/UCY)
    - [1, 0, 0, 0, 0]
    - [0, 1, 0, 0, 0]
    - [0, 0, 1, 0, 0]
    - [0.1667, 0.1667, 0.1667, 0.5, 0]
  real_level: true      # a last level with recorded ETH/UCY tracks (real_weight of it); false: the thesis's levels
  real_weight: 0.5      # share of the real level's episodes on recorded tracks
