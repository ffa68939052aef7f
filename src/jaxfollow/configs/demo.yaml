# The main job (`make demo` = `python -m jaxfollow.demo`): what it builds, trains and evaluates.
# Override any key: make demo ARGS="--set stpotr.steps=300 --set data.specs=[synthetic:40,cmu]"
out: runs/demo
compile_cache: xla_cache             # JAX's persistent compilation cache below `out` (null: off): `follow` reads back the HC and LBGP rollouts the lbgp stage compiled
workers: 2                           # stages run side by side in a full run (as soon as what they read is there); 1: one after another
data:
  specs: [synthetic:160, cmu, bandai1]   # training.load_data specs: the embedded synthetic set and the two carried real corpora
  set:                               # overrides of the model config's data section, shared by every stage
    - data.synthetic_seconds=20.0
    - "data.oversample={cmu: 20, bandai1: 8}"   # about 3400 s of CMU and 3200 s of Bandai-1 training windows a pass
    # held-out people: the small config's CMU subjects and three Bandai-1 styles (test), two more of each (validation)
    - 'data.test_subjects=["32", "37", "38", "45", "46", "83", "bandai1/giant", "bandai1/happy", "bandai1/normal"]'
    - 'data.val_subjects=["10", "16", "bandai1/old", "bandai1/active"]'
loso:                                # leave one source out: STPOTR trained as the stpotr stage without each of these
  sources: [bandai1]                 # sources, then tested on every clip of it (the generalisation figures);
                                     # [bandai1, cmu] adds CMU left out (one more training: about 4 min of the main job)
  dmmgan: false                      # true: also a DMMGAN (the dmmgan: settings) refining each left-out model, on the same
                                     # clips, against it on the source -> loso/<source>/dmmgan/, diverse_eval/ (about 4 min more)
windows:
  stride: 1                          # frames between evaluation windows (capped at 2000 per set)
stpotr:
  config: configs/stpotr_small.yaml
  steps: 2000
  set: []                            # extra --set overrides for training
follow:
  policies: [hc, heuristic, lbgp]   # lbgp: the lbgp stage's policy (runs/demo/lbgp), left out until trained
  suites: [table3_1, table3_2_4]
  paths_per_file: 2                  # longest tracks of each carried ETH/UCY file
  n_episodes: 4
  faults: {drop: 0.2, jitter: 0.03, delay: 0.2, jump: 0.02}   # the same episodes through a faulty person tracker -> follow/faults.md
predictive:                          # §3.3.1 prediction-driven following (jaxfollow.follow.policies.predictive), people with a body
  policies: [hc, lbgp, "stpotr:stpotr", "stpotr-guarded:stpotr", "dmmgan:dmmgan"]   # <model>[-guarded]:<folder> = that stage's model driving the goal
  suites: [table3_5, sit_stand]      # + the carried ETH/UCY paths, walked by the procedural body
  paths_per_file: 2
  n_episodes: 4
  faults: {drop: 0.2, jitter: 0.03, delay: 0.2, jump: 0.02}   # -> predictive/faults.md (lost bursts, jitter m, latency s, identity jumps)
follow_heldout:                      # people no model trained on: every Bandai-1 walk of 5 s or more, robot ahead / left / right
  policies: [hc, lbgp, "stpotr_unseen=stpotr:loso/bandai1", "stpotr_unseen_guarded=stpotr-guarded:loso/bandai1"]   # the loso stage's model that never saw Bandai-1
  suites: [bandai1_walks]
  paths_per_file: 0                  # no ETH/UCY paths here
  n_episodes: 2
  faults: {drop: 0.2, jitter: 0.03, delay: 0.2, jump: 0.02}
  replay: 1                          # an animated GIF of the first setting per policy -> follow_heldout/replays/ (0: none)
dmmgan:                              # DMMGAN / adapted DLow / MMGAN / HipOnly (jaxfollow.eval.diverse_stage)
  variants: [dmmgan, dlow, mmgan, hiponly]   # trained in this order into <out>/<variant>
  configs: {dmmgan: dmmgan_small.yaml, dlow: dlow_small.yaml}   # each family's model config
  steps: 250                         # training steps of every variant
  steps_per_variant: {dlow: 400}     # {variant: steps} instead of steps
  dlow_cvae_fraction: 0.5            # DLow: the CVAE for this fraction of its steps, then the mapping
  budget_s: 600                      # variants not started after this many stage seconds are skipped (named in the report); null: none
  set: [train.batch_size=16, train.eval_every=125, train.checkpoint_every=125,   # overrides of every variant's model config
        data.canonical=facing]       # the facing frame, as STPOTR's (250 steps: docs/experiments.md, frame of the demo's diverse models)
  family_set:                        # {dmmgan | dlow: [overrides]}: settings for a 250-step run
    dmmgan: [model.best_relax=0.0, model.traj_loss=euclidean,   # refining the stpotr stage's model (base:)
             train.ema=0.99, optim.schedule=cosine, optim.lr=5.0e-4,   # small, averaged, decaying steps from its prediction
             model.sim_weight=1.0e-3, model.sim_steps=80, model.sim_threshold=0.5, model.sim_cap=null,   # the thesis's M steps
             model.centre=true]          # the samples' mean is the base's prediction (better on a source never seen)
  variant_set: {}                    # {variant: [overrides]}
  n_samples: 10                      # N of the tables
  eval_windows: 300                  # test windows per set (evenly spaced)
  eval_batch: 64
  figure_windows: 3
  figure_model: dmmgan               # whose samples the figures show
  stpotr: stpotr                     # STPOTR run folder under out (skipped when absent)
  base: stpotr                       # STPOTR run folder under out whose prediction DMMGAN, MMGAN and HipOnly refine (model.base; null: the thesis's generators)
lbgp:                                # jaxfollow.eval.lbgp_stage: a small LBGP (D4PG goal policy) -> lbgp/
  config: lbgp.yaml                  # rl.load_config name or path
  set: []                            # TrainConfig overrides (key=value)
  iterations: 800                    # of the LBGP run (a rerun continues towards it); 400 measured worse on held-out people (docs/experiments.md)
  max_minutes: 8.0                   # wall-clock cap of one call (checkpointed; a rerun resumes); 800 iterations took 2.4 min alone, 4-5 min beside another stage
  seeds: 1                           # seeds trained at once (vmap); the best one is exported
  seed: 0
  e2e_minutes: 0.0                   # > 0: also train E2E -> e2e/ (then add e2e to follow.policies)
  e2e_iterations: 300
  mismatch: false                    # evaluate HC, LBGP (and E2E) with and without the robot mismatch
  mismatch_suites: [table3_1]
  mismatch_episodes: 2
