"""``make_train(config)``: the trainer of a :class:`~jaxfollow.rl.config.TrainConfig`'s variant.

D4PG for ``"lbgp"`` and ``"e2e"`` (:class:`~jaxfollow.rl.train.Trainer`), APG for ``"apg"``
(:class:`~jaxfollow.rl.apg.APGTrainer`, same interface).
"""

from __future__ import annotations

import functools

from jaxfollow.rl.apg import APGTrainer
from jaxfollow.rl.config import TrainConfig
from jaxfollow.rl.train import Trainer

__all__ = ["make_train"]


def make_train(config: TrainConfig | dict | None = None) -> Trainer:
    """The pure training functions of ``config`` (a :class:`TrainConfig`, a dict of its fields or ``None``).

    One trainer per config and process (cached), so its jitted functions compile once.
    """
    if not isinstance(config, TrainConfig):
        config = TrainConfig.from_dict(config)
    return _make_train(config)


@functools.lru_cache(maxsize=8)
def _make_train(config: TrainConfig) -> Trainer:
    return APGTrainer(config) if config.variant == "apg" else Trainer(config)
