# LBGP / E2E / APG training (thesis §3.2.2.3; follow-notes.md): jaxfollow.rl.load_config("configs/lbgp.yaml").
# scripts/train_lbgp.py --variant lbgp|e2e|apg [--no-curriculum] [--seeds K] [--set key=value ...]
# Sized for a 15-minute run on a 2-core CPU; the published code's settings are in the comments.
variant: lbgp
env:                    # follow.world.EnvConfig fields (action follows the variant)
  episode_steps: 80
  straight_speed: [0.0, 1.0]  # m/s; the world's 0.2-1.0 has no standing people: real paths 29.2 vs HC 36.5
                              # (carried) and 30.1 vs 29.1 (unseen); with them 39.9 and 36.4 (docs/experiments.md)
num_envs: 64            # parallel episodes (the code: 1 exploiting + 3 exploring actors)
unroll: 8               # steps of every episode per iteration
iterations: 1500        # 8.7 min on a quiet 2-core CPU (13.9 min at load ~2); --max-minutes caps it
chunk: 10               # iterations per jitted call; a checkpoint after each
updates_per_iter: 16
batch_size: 256         # code: 1024
n_step: 5
gamma: 0.99
tau: 0.005              # code: 1e-3 (with far more updates)
actor_lr: 0.0001        # code: 5e-4 (its actor saturates at the action bounds here)
critic_lr: 0.0005
max_grad_norm: 40.0
hidden: [256, 256]      # code: [400, 400]
layer_norm: true        # acme's D4PG
init_action: [0.3, 0.0]  # goal mode: the untrained actor's goal 1.5 m ahead of the person ([]: about 0, the code)
num_atoms: 51
v_max: 0.0              # 0: the largest discounted return of an episode (55.3 for 80 steps, gamma 0.99)
noise: gaussian         # or ou (code: OU theta 0.15, sigma 0.3)
sigma: 0.15             # code: 0.3 (1.5 m of goal noise)
exploit_fraction: 0.25  # noise-free episodes (the exploiting agent; the learning curve)
buffer_size: 200000
min_replay: 2048
curriculum:
  mode: schedule        # schedule | threshold | none
  schedule: [510, 700, 1000, 1500]  # finished episodes before leaving each level (the code's counts; the last for real_level)
  thresholds: [20.0, 15.0, 15.0]  # mode threshold: exploiting return that advances each level
  levels:               # probabilities over straight, circle, curve, drawn path, real (ETH/UCY)
    - [1, 0, 0, 0, 0]
    - [0, 1, 0, 0, 0]
    - [0, 0, 1, 0, 0]
    - [0.1667, 0.1667, 0.1667, 0.5, 0]
  real_level: true      # a last level with recorded ETH/UCY tracks (real_weight of it); false: the thesis's levels
  real_weight: 0.5      # real paths vs HC 27.4: 26.2 at 1500 it (27.7 at 930); 0.25: 26.4; 1.0: 23.4 (docs/experiments.md)
real_paths: []          # ETH/UCY files/folders for the real source (empty: jaxfollow/assets/paths)
eval_paths_per_file: 2  # the tracks follow.evaluate uses for real paths are not trained on
apg:
  horizon: 10
  lr: 0.0003
  num_envs: 64
