"""The optimiser every model trains with (thesis §2.3.2.3)."""

from __future__ import annotations

from typing import Mapping

import optax


def make_schedule(optim_cfg: Mapping, total_steps: int | None = None) -> optax.Schedule:
    """Learning rate per step: linear warm-up from 0 to ``lr`` over
    ``warmup_steps``, then constant (``schedule: constant``) or cosine decay
    to 0 at ``total_steps`` (``schedule: cosine``)."""
    lr = float(optim_cfg.get("lr", 1e-4))
    warmup = int(optim_cfg.get("warmup_steps", 0))
    kind = optim_cfg.get("schedule", "constant")
    if lr <= 0:
        raise ValueError(f"optim.lr must be positive, got {lr}")
    if warmup < 0:
        raise ValueError(f"optim.warmup_steps must be >= 0, got {warmup}")
    if kind == "constant":
        if warmup == 0:
            return optax.constant_schedule(lr)
        return optax.warmup_constant_schedule(0.0, lr, warmup)
    if kind == "cosine":
        if total_steps is None or total_steps <= warmup:
            raise ValueError("optim.schedule 'cosine' needs total steps larger than warmup_steps")
        return optax.warmup_cosine_decay_schedule(0.0, lr, max(warmup, 1), total_steps, 0.0)
    raise ValueError(f"optim.schedule must be 'constant' or 'cosine', got {kind!r}")


def make_optimizer(optim_cfg: Mapping, total_steps: int | None = None) -> optax.GradientTransformation:
    """AdamW with warm-up and gradient-norm clipping.

    Defaults follow thesis §2.3.2.3 / the published STPOTR: lr 1e-4, weight
    decay 1e-5, b1 0.9, b2 0.999, linear warm-up then constant, global
    gradient-norm clip 0.1 (``clip_norm: null`` or ``0`` disables it).

    Args:
      optim_cfg: the ``optim`` section of a config.
      total_steps: needed only for ``schedule: cosine``.
    """
    schedule = make_schedule(optim_cfg, total_steps)
    wd = float(optim_cfg.get("weight_decay", 1e-5))
    if wd < 0:
        raise ValueError(f"optim.weight_decay must be >= 0, got {wd}")
    adamw = optax.adamw(
        learning_rate=schedule,
        b1=float(optim_cfg.get("b1", 0.9)),
        b2=float(optim_cfg.get("b2", 0.999)),
        weight_decay=wd,
    )
    clip = optim_cfg.get("clip_norm", 0.1)
    if clip:
        return optax.chain(optax.clip_by_global_norm(float(clip)), adamw)
    return adamw
