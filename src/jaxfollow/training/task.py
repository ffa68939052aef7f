"""The training seam between a model family and the shared training loop (DESIGN.md "Two seams").

A *Task* wraps one model family.  It builds its own train state, optimiser
or optimisers included (a generator/critic pair lives in one state), and
supplies pure functions written for a global batch, which the loop
(:func:`jaxfollow.training.fit`) jits and shards:

* ``init(key, example) -> state``: parameters from an example batch (only
  its shapes matter) and the optimiser state(s), built from ``config``
  (STPOTR: :func:`jaxfollow.training.make_optimizer` on ``config["optim"]``
  over ``config["train"]["steps"]`` steps).
* ``train_step(state, batch, key) -> (state, metrics)``: one update;
  ``metrics["loss"]`` is the scalar the loop watches for NaN/inf.
* ``eval_step(state, batch, key) -> metrics``: validation metrics; they
  include ``select_metric``, the one (lower is better) that picks the best
  checkpoint.  A GAN's losses are no quality measure, so its Task names
  another metric (e.g. an average displacement error).
* ``inference_params(state) -> pytree``: what inference needs (params and,
  for STPOTR, the batch-norm statistics).  The loop saves it beside the
  train state in every checkpoint, so :func:`jaxfollow.load_predictor`
  restores it alone, without the optimiser state.
* ``infer(variables, traj_past, pose_past, key, n_samples) -> (traj, pose)``:
  normalised model-frame ``traj_past (B, P, 3)``, ``pose_past (B, P, 16, 3)``
  -> ``traj (B, N, F, 3)``, ``pose (B, N, F, 16, 3)`` with ``N = n_samples``
  (a static int); ``variables`` is what ``inference_params`` returned.
  ``max_samples`` says how many samples the model can draw (1 for a
  deterministic model such as STPOTR, ``None`` for no limit).

All array arguments are *normalised* model-frame windows
(:class:`~jaxfollow.data.windows.WindowBatch`, made by
:class:`~jaxfollow.training.preprocess.Preprocessor`); the loop owns data,
jit, sharding, checkpoints, logging and model selection.
"""

from __future__ import annotations

from typing import Any, Mapping, Protocol, runtime_checkable

import jax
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


class EMATrainState(TrainState):
    """:class:`TrainState` plus ``ema_params``, a Polyak (exponential moving)
    average of ``params`` (``train.ema`` decay), updated by
    :func:`ema_update` after every optimiser step; validation and inference
    read it instead of the raw parameters."""

    ema_params: Any = None


def ema_update(state: EMATrainState, decay: float) -> EMATrainState:
    """``ema <- d ema + (1 - d) params`` with the warm-up decay
    ``d = min(decay, (1 + step) / (10 + step))`` (early averages are not
    dominated by the random initialisation); ``step`` is the count after
    the optimiser step."""
    return state.replace(ema_params=ema_average(state.ema_params, state.params, state.step, decay))


def ema_decay(config: dict) -> float:
    """``train.ema`` of a full config: the Polyak decay in ``[0, 1)`` (0 or absent: off).

    Raises:
      ValueError: a decay outside ``[0, 1)``.
    """
    decay = float((config.get("train") or {}).get("ema") or 0.0)
    if not 0.0 <= decay < 1.0:
        raise ValueError(f"train.ema must be a decay in [0, 1), got {decay}")
    return decay


def ema_average(ema: Any, params: Any, step: jax.Array, decay: float) -> Any:
    """One Polyak step of a parameter tree: ``d ema + (1 - d) params`` with
    ``d = min(decay, (1 + step) / (10 + step))`` (``step``: updates done)."""
    d = jax.numpy.minimum(decay, (1.0 + step) / (10.0 + step))
    return jax.tree_util.tree_map(lambda e, p: d * e + (1.0 - d) * p, ema, params)


@runtime_checkable
class Task(Protocol):
    """What every trainable motion model provides (see the module docstring)."""

    config: dict
    select_metric: str
    max_samples: int | None

    def init(self, key: jax.Array, example: WindowBatch) -> Any:
        """Parameters from ``example`` (shapes only) and the optimiser state(s)."""
        ...

    def train_step(self, state: Any, batch: WindowBatch, key: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
        """One update; metrics include the scalar ``"loss"``."""
        ...

    def eval_step(self, state: Any, batch: WindowBatch, key: jax.Array) -> dict[str, jax.Array]:
        """Validation metrics on a batch; includes ``select_metric``."""
        ...

    def inference_params(self, state: Any) -> Any:
        """The pytree :meth:`infer` takes (saved in every checkpoint)."""
        ...

    def infer(self, variables: Any, traj_past: jax.Array, pose_past: jax.Array, key: jax.Array,
              n_samples: int) -> tuple[jax.Array, jax.Array]:
        """Normalised past -> ``(B, n_samples, F, 3)``, ``(B, n_samples, F, 16, 3)``."""
        ...


def select_metric(task: Any, config: Mapping | None = None) -> str:
    """The validation metric that selects ``task``'s best checkpoint.

    ``task.select_metric`` when the Task names one, else
    ``config["train"]["select_metric"]`` (default ``"loss"``).
    """
    name = getattr(task, "select_metric", None)
    if name is None:
        name = ((config or {}).get("train") or {}).get("select_metric", "loss")
    if not isinstance(name, str) or not name:
        raise ValueError(f"select_metric must be a metric name, got {name!r}")
    return name


def check_n_samples(n_samples: int | None, max_samples: int | None, name: str = "this model") -> int:
    """``n_samples`` (``None`` = 1) checked against the model's ``max_samples``.

    Raises:
      ValueError: not a positive integer, or more than ``max_samples``.
    """
    n = 1 if n_samples is None else n_samples
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n_samples must be a positive integer or None, got {n_samples!r}")
    if max_samples is not None and n > max_samples:
        kind = " is deterministic: it" if max_samples == 1 else ""
        raise ValueError(f"{name}{kind} draws at most {max_samples} sample(s), got n_samples={n}")
    return n


__all__ = ["TrainState", "EMATrainState", "ema_update", "Task", "select_metric", "check_n_samples"]
