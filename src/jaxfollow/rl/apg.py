"""APG: the goal policy trained by differentiating the return through world and optimiser (beyond the thesis).

The world's step and the trajectory optimiser (fixed-iteration Gauss–Newton,
``follow.planner``) are differentiable, so the return of a short segment of
``apg.horizon`` steps from the current states of ``apg.num_envs`` episodes is
a differentiable function of the actor's weights (brax's APG trainer does
the same through its physics).  Each iteration rolls every episode
``horizon`` steps with the noise-free actor (:class:`~jaxfollow.rl.collect.Collector`,
auto-reset included), takes the gradient of ``-mean reward per step``
(``gamma``-discounted within the segment), clips it and applies Adam; the
episodes carry on from where the segment ended (gradients stopped there).

``make_train_apg(config)`` has the interface of :class:`~jaxfollow.rl.train.Trainer`
(``init``, ``iteration``, ``run``, ``train``, ``jitted``, ``policy``), so
``rl.run.train_run`` and ``jaxfollow train lbgp --variant apg`` drive it alike.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxfollow.rl.collect import Collector, CollectorState
from jaxfollow.rl.config import TrainConfig
from jaxfollow.rl.train import Trainer, _optimizer

__all__ = ["APGState", "APGTrainer", "make_train_apg"]


@struct.dataclass
class APGState:
    """What an APG run carries between iterations (the fields ``rl.run`` reads match ``RunnerState``)."""

    actor: object
    actor_opt: object
    collector: CollectorState
    key: jax.Array
    iteration: jax.Array
    env_steps: jax.Array
    episodes: jax.Array
    updates: jax.Array
    level: jax.Array


class APGTrainer(Trainer):
    """The APG variant (module docstring); settings ``apg.horizon``, ``apg.lr``, ``apg.num_envs``."""

    def __init__(self, config: TrainConfig):
        super().__init__(config)
        a = config.apg_dict
        self.horizon, self.num_envs = int(a["horizon"]), int(a["num_envs"])
        if self.horizon < 1 or self.num_envs < 1:
            raise ValueError(f"apg: horizon and num_envs must be >= 1, got {self.horizon}, {self.num_envs}")
        self.collector = Collector(self.env, self.sampler, self.num_envs, self.num_envs, gamma=config.gamma)
        self.actor_tx = _optimizer(float(a["lr"]), config.max_grad_norm)

    def init(self, key: jax.Array) -> APGState:
        k_a, k_env, key = jax.random.split(key, 3)
        actor = self.actor.init(k_a, jnp.zeros((1, self.obs_dim), jnp.float32))
        cs = self.collector.init(k_env, self.levels[0], 0)
        zero = jnp.zeros((), jnp.int32)
        return APGState(actor=actor, actor_opt=self.actor_tx.init(actor), collector=cs, key=key, iteration=zero,
                        env_steps=zero, episodes=jnp.zeros((), jnp.float32), updates=zero, level=zero)

    def _segment_loss(self, params, cs, key, probs):
        cs, traj, st = self.collector.unroll(cs, lambda o: self.act(params, o), key, self.horizon, probs)
        disc = self.config.gamma ** jnp.arange(self.horizon, dtype=jnp.float32)
        loss = -jnp.mean(jnp.sum(traj["reward"] * disc, axis=1)) / jnp.sum(disc)
        return loss, (cs, st)

    def iteration(self, rs: APGState):
        key, k_seg = jax.random.split(rs.key)
        probs = self.levels[rs.level]
        (loss, (cs, st)), g = jax.value_and_grad(self._segment_loss, has_aux=True)(rs.actor, rs.collector, k_seg, probs)
        cs = jax.lax.stop_gradient(cs)
        upd, opt = self.actor_tx.update(g, rs.actor_opt, rs.actor)
        actor = optax.apply_updates(rs.actor, upd)
        episodes = rs.episodes + st["exploit_count"]
        rs = rs.replace(actor=actor, actor_opt=opt, collector=cs, key=key, iteration=rs.iteration + 1,
                        env_steps=rs.env_steps + self.num_envs * self.horizon, episodes=episodes,
                        updates=rs.updates + 1)

        def mean(s, n):
            return jnp.where(n > 0, s / jnp.maximum(n, 1.0), jnp.nan)

        exploit_mean = mean(st["exploit_return"], st["exploit_count"])
        nan = jnp.full((), jnp.nan, jnp.float32)
        metrics = {
            "exploit_return": exploit_mean,
            "exploit_disc_return": mean(st["exploit_disc_return"], st["exploit_count"]),
            "explore_return": nan, "explore_disc_return": nan,
            "in_band": mean(st["exploit_in_band"], st["exploit_steps"]),
            "step_reward": mean(st["exploit_reward"], st["exploit_steps"]),
            "critic_loss": nan, "actor_loss": loss, "q": nan, "grad_norm": optax.global_norm(g),
            "level": rs.level, "episodes": episodes, "env_steps": rs.env_steps, "updates": rs.updates,
        }
        return rs.replace(level=self._next_level(rs, exploit_mean)), metrics


def make_train_apg(config: TrainConfig) -> APGTrainer:
    """The APG trainer of ``config`` (``variant: apg``)."""
    return APGTrainer(config)
