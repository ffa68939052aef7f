"""D4PG targets and losses: n-step transitions, the categorical TD loss, the DPG actor loss, soft targets.

* :func:`nstep_transitions` — n-step transitions from a sequence of steps:
  ``R = sum_{j<m} gamma^j r_{t+j}`` over the ``m <= n`` steps before the
  episode ended, the bootstrap discount ``gamma^m`` (zero when the episode
  terminated inside the window; a time-out bootstraps from the last
  observation) and that observation (follow-notes.md: ``gamma^n``, not ``gamma``).
* :func:`critic_loss` — ``rlax.categorical_td_learning``: the target
  distribution ``R + discount z`` of the target networks projected onto the
  support (``rlax.categorical_l2_project``), cross-entropy with the critic.
* :func:`actor_loss` — deterministic policy gradient: ``-E[Q(s, pi(s))]``,
  the mean of the critic's distribution.
* :func:`soft_update` — ``target <- (1 - tau) target + tau online``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import rlax

from jaxfollow.rl.networks import q_mean

__all__ = ["nstep_transitions", "critic_loss", "actor_loss", "soft_update"]


def nstep_transitions(steps: dict, gamma: float, n: int) -> dict:
    """n-step transitions from ``L`` consecutive steps of one environment (time on axis 0).

    Args:
      steps: ``obs (L, D)``, ``action (L, A)``, ``reward (L,)`` (the reward of
        the step from ``obs``), ``terminal (L,)`` (1 where that step ended the
        episode by termination), ``done (L,)`` (1 where it ended the episode
        for any reason, time-out included), ``next_obs (L, D)`` (the
        observation after the step, before any reset), ``valid (L,)``.
      gamma: discount per step.
      n: steps per transition (``1 <= n <= L``).

    Returns:
      ``L - n + 1`` transitions, one per start ``t``: ``obs``, ``action``,
      ``reward`` ``sum_{j<m} gamma^j r_{t+j}``, ``discount`` ``gamma^m (1 -
      terminal_{t+m-1})``, ``next_obs`` (``next_obs_{t+m-1}``), ``valid``,
      where ``m`` counts the steps up to and including the first ``done`` of
      the window (``n`` if none).
    """
    L = steps["reward"].shape[0]
    if not 1 <= int(n) <= L:
        raise ValueError(f"nstep_transitions: need 1 <= n <= {L} steps, got n={n}")
    n = int(n)
    idx = jnp.arange(L - n + 1)[:, None] + jnp.arange(n)[None, :]  # (T, n)
    r, done, term = steps["reward"][idx], steps["done"][idx], steps["terminal"][idx]
    # alive[j]: no episode end among the first j steps of the window
    alive = jnp.concatenate([jnp.ones_like(done[:, :1]), jnp.cumprod(1.0 - done[:, :-1], axis=1)], axis=1)
    disc = jnp.asarray(gamma, jnp.float32) ** jnp.arange(n, dtype=jnp.float32)
    ret = jnp.sum(alive * disc * r, axis=1)
    m = jnp.sum(alive, axis=1).astype(jnp.int32)  # steps taken
    last = jnp.arange(L - n + 1) + m - 1
    discount = jnp.asarray(gamma, jnp.float32) ** m.astype(jnp.float32) * (1.0 - term[jnp.arange(L - n + 1), m - 1])
    return {
        "obs": steps["obs"][: L - n + 1],
        "action": steps["action"][: L - n + 1],
        "reward": ret,
        "discount": discount,
        "next_obs": steps["next_obs"][last],
        "valid": steps["valid"][: L - n + 1],
    }


def critic_loss(critic_params, target_critic_params, target_actor_params, batch, critic, actor, support) -> jax.Array:
    """Mean categorical TD loss over a batch of n-step transitions (``batch``: ``obs (B, D)``, ``action``,
    ``reward (B,)``, ``discount (B,)``, ``next_obs``); ``critic`` / ``actor`` are the flax modules."""
    logits = critic.apply(critic_params, batch["obs"], batch["action"])
    a_next = actor.apply(target_actor_params, batch["next_obs"])
    logits_next = jax.lax.stop_gradient(critic.apply(target_critic_params, batch["next_obs"], a_next))
    td = jax.vmap(rlax.categorical_td_learning, in_axes=(None, 0, 0, 0, None, 0))
    return jnp.mean(td(support, logits, batch["reward"], batch["discount"], support, logits_next))


def actor_loss(actor_params, critic_params, obs, critic, actor, support) -> jax.Array:
    """``-mean Q(obs, actor(obs))`` (the critic's expected return) over ``obs (B, D)``."""
    a = actor.apply(actor_params, obs)
    return -jnp.mean(q_mean(critic.apply(critic_params, obs, a), support))


def soft_update(target, online, tau: float):
    """Polyak averaging of two parameter pytrees."""
    return jax.tree_util.tree_map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)
