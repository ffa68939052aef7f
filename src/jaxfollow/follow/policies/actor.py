"""The learned policies' actor network: a deterministic tanh MLP (thesis §3.2.2.3).

An MLP of ``hidden`` layers (ReLU, optionally layer-normed as in acme's
D4PG), the last layer initialised uniformly in ``±final_init`` (3e-3,
follow-notes.md), mapping an observation ``(..., obs_dim)`` to an action
``(..., 2)`` in [-1, 1] (goal or velocity mode).  :mod:`jaxfollow.rl.networks`
adds the critic; :mod:`jaxfollow.follow.policies.learned` runs trained weights.
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

__all__ = ["Actor", "Torso", "uniform_init"]


def uniform_init(scale: float):
    def init(key, shape, dtype=jnp.float32):
        return jax.random.uniform(key, shape, dtype, -scale, scale)

    return init


class Torso(nn.Module):
    hidden: Sequence[int]
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x):
        for i, h in enumerate(self.hidden):
            x = nn.Dense(h, name=f"dense_{i}")(x)
            if self.layer_norm:
                x = nn.LayerNorm(name=f"ln_{i}")(x)
            x = nn.relu(x)
        return x


class Actor(nn.Module):
    """Deterministic policy ``obs (..., D) -> action (..., action_dim)`` in [-1, 1] (tanh).

    ``init_action``: the action of the freshly initialised network (the output
    bias starts at ``atanh(init_action)``; ``None``: about 0, the published
    code).  It only changes the initialisation.
    """

    hidden: Sequence[int] = (400, 400)
    action_dim: int = 2
    layer_norm: bool = False
    final_init: float = 3e-3
    init_action: tuple | None = None

    @nn.compact
    def __call__(self, obs):
        x = Torso(tuple(self.hidden), self.layer_norm, name="torso")(obs)
        bias_init = uniform_init(self.final_init)
        if self.init_action is not None:
            b0 = jnp.arctanh(jnp.clip(jnp.asarray(self.init_action, jnp.float32), -0.99, 0.99))

            def bias_init(key, shape, dtype=jnp.float32):
                return (b0 + uniform_init(self.final_init)(key, shape, dtype)).astype(dtype)

        x = nn.Dense(self.action_dim, kernel_init=uniform_init(self.final_init), bias_init=bias_init, name="out")(x)
        return jnp.tanh(x)
