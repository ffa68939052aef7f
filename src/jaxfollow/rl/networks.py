"""D4PG networks: the deterministic tanh actor (:mod:`jaxfollow.follow.policies.actor`) and a categorical (distributional) critic (thesis §3.2.2.3).

Both are MLPs of ``hidden`` layers (ReLU, optionally layer-normed as in
acme's D4PG), the last layer initialised uniformly in ``±final_init``
(3e-3, follow-notes.md).  The actor maps an observation ``(..., obs_dim)`` to
an action ``(..., 2)`` in [-1, 1] (goal or velocity mode); the critic maps
``(obs, action)`` to ``num_atoms`` logits over a fixed support of returns
(:func:`make_support`).
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow.follow.policies.actor import Actor, Torso as _Torso, uniform_init as _uniform

__all__ = ["Actor", "Critic", "make_support", "support_bound", "q_mean"]


class Critic(nn.Module):
    """Distributional critic ``(obs (..., D), action (..., A)) -> logits (..., num_atoms)``."""

    hidden: Sequence[int] = (400, 400)
    num_atoms: int = 51
    layer_norm: bool = False
    final_init: float = 3e-3

    @nn.compact
    def __call__(self, obs, action):
        x = jnp.concatenate([obs, action], axis=-1)
        x = _Torso(tuple(self.hidden), self.layer_norm, name="torso")(x)
        return nn.Dense(self.num_atoms, kernel_init=_uniform(self.final_init), bias_init=_uniform(self.final_init),
                        name="out")(x)


def support_bound(r_max: float, gamma: float, horizon: int) -> float:
    """The largest discounted return of an episode: ``r_max (1 - gamma^horizon) / (1 - gamma)``.

    ``r_max``: the largest per-step reward magnitude (1 for the thesis reward,
    clipped to [-1, 1], §3.2.2.2); ``horizon``: steps per episode.
    """
    if not r_max > 0 or not 0 < gamma <= 1 or int(horizon) < 1:
        raise ValueError(f"support_bound: need r_max > 0, 0 < gamma <= 1, horizon >= 1; got {r_max}, {gamma}, {horizon}")
    if gamma == 1:
        return float(r_max * horizon)
    return float(r_max * (1 - gamma ** int(horizon)) / (1 - gamma))


def make_support(v_max: float, num_atoms: int = 51, v_min: float | None = None) -> jax.Array:
    """``(num_atoms,)`` equally spaced atoms on ``[v_min, v_max]`` (``v_min = -v_max`` by default)."""
    v_min = -v_max if v_min is None else v_min
    if int(num_atoms) < 2 or not v_max > v_min:
        raise ValueError(f"make_support: need num_atoms >= 2 and v_max > v_min, got {num_atoms}, [{v_min}, {v_max}]")
    return jnp.asarray(np.linspace(v_min, v_max, int(num_atoms)), jnp.float32)


def q_mean(logits: jax.Array, support: jax.Array) -> jax.Array:
    """Expected return ``(...)`` of critic logits ``(..., num_atoms)`` over ``support``."""
    return jnp.sum(jax.nn.softmax(logits, axis=-1) * support, axis=-1)
