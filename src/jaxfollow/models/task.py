"""The training seam between a model and the shared training loop (DESIGN.md).

A *task* wraps one model family: it builds the train state and supplies pure
``train_step`` / ``eval_step`` / ``predict`` functions written for a global
batch.  The training loop (``jaxfollow.training``) owns everything else
(data, normalisation, jit, sharding, checkpoints, logging).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import jax
import optax
from flax import struct
from flax.training import train_state

from jaxfollow.data.windows import WindowBatch


class TrainState(train_state.TrainState):
    """Optimiser state plus the model's non-trainable collections.

    Pytree fields: ``step`` (int32 scalar), ``params``, ``opt_state``,
    ``batch_stats`` (batch-norm running statistics; ``{}`` for models
    without batch norm).  ``apply_fn`` and ``tx`` are static (not pytree
    nodes), inherited from :class:`flax.training.train_state.TrainState`.
    """

    batch_stats: Any = struct.field(default_factory=dict)


@runtime_checkable
class Task(Protocol):
    """What every trainable motion predictor provides.

    All array arguments are *normalised* model-frame windows
    (:class:`~jaxfollow.data.windows.WindowBatch`); the functions are pure
    and may be jitted and sharded by the caller.
    """

    config: dict

    def init(self, key: jax.Array, example: WindowBatch, tx: optax.GradientTransformation) -> TrainState:
        """Initialise parameters and optimiser state from an example batch."""
        ...

    def train_step(self, state: TrainState, batch: WindowBatch, key: jax.Array) -> tuple[TrainState, dict[str, jax.Array]]:
        """One optimiser step; metrics include the scalar ``"loss"``."""
        ...

    def eval_step(self, state: TrainState, batch: WindowBatch, key: jax.Array) -> dict[str, jax.Array]:
        """Deterministic (no dropout) metrics on a batch; includes ``"loss"``."""
        ...

    def predict(self, params: Any, batch_stats: Any, traj_past: jax.Array, pose_past: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Normalised ``traj_past (B, P, 3)``, ``pose_past (B, P, 16, 3)`` ->
        normalised ``traj_future (B, F, 3)``, ``pose_future (B, F, 16, 3)``."""
        ...


__all__ = ["TrainState", "Task"]
