"""Learned follow-ahead policies: D4PG (LBGP, E2E) and APG in JAX (thesis §3.2.2.3; follow-notes.md).

* :mod:`jaxfollow.rl.networks` — tanh actor, categorical critic, the support.
* :mod:`jaxfollow.rl.losses` — n-step transitions, categorical TD (rlax), DPG, soft targets.
* :mod:`jaxfollow.rl.collect` — parallel episodes with exploration, auto-reset and the curriculum's sources.
* :mod:`jaxfollow.rl.config` — :class:`TrainConfig` (``configs/lbgp.yaml``).
* :mod:`jaxfollow.rl.train` — the D4PG trainer: ``init``, ``iteration``, ``run``, ``train(key)``; :mod:`jaxfollow.rl.trainers` — ``make_train(config)`` by variant.
* :mod:`jaxfollow.rl.apg` — the goal policy trained through the differentiable world (variant ``apg``).
* :mod:`jaxfollow.rl.run` — a run on disk: chunks vmapped over seeds, orbax checkpoints (resume), logs, the policy, Fig. 3.9.
"""

from jaxfollow.rl.config import TrainConfig, load_config
from jaxfollow.rl.train import RunnerState
from jaxfollow.rl.trainers import make_train

__all__ = ["TrainConfig", "load_config", "make_train", "RunnerState"]
