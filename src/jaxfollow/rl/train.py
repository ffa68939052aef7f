"""D4PG for the follow-ahead world as one pure, jittable ``train(key)`` (thesis §3.2.2.3; follow-notes.md).

``t = make_train(config)`` builds, from a static
:class:`~jaxfollow.rl.config.TrainConfig`:

* ``t.init(key) -> RunnerState`` — networks, targets, optimisers, the
  on-device replay buffer (flashbax), ``num_envs`` episodes and their first
  ``n_step - 1`` steps;
* ``t.iteration(rs) -> (rs, metrics)`` — one collection of ``unroll`` steps
  of every episode (:class:`~jaxfollow.rl.collect.Collector`), its n-step
  transitions into the buffer, ``updates_per_iter`` learner updates (critic:
  categorical TD, ``rlax``; actor: DPG; soft targets), the curriculum step;
* ``t.run(rs, n) -> (rs, metrics (n,))`` — ``n`` iterations in ``lax.scan``
  (a chunk between checkpoints; jit it, vmap it over seeds);
* ``t.train(key, progress=None) -> (rs, metrics (iterations,))`` — the whole
  run, jittable whole and vmappable over seed keys; ``progress(iteration,
  metrics)`` is a host callback (``jax.debug.callback``).

``metrics`` per iteration: ``exploit_return`` / ``exploit_disc_return``
(mean over the exploiting agent's episodes that ended in the iteration, NaN
when none did; the learning curve of Fig. 3.9), the same for exploring
episodes, ``in_band`` and ``step_reward`` of the exploiting episodes,
``critic_loss``, ``actor_loss``, ``q``, ``level``, ``episodes``, ``env_steps``, ``updates``.
"""

from __future__ import annotations

import functools
from typing import Any, Callable

import flashbax as fbx
import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxfollow.follow.policies.learned import learned_policy
from jaxfollow.follow.world import EnvConfig
from jaxfollow.follow.world.env import FollowAheadEnv
from jaxfollow.rl import losses
from jaxfollow.rl.collect import Collector, CollectorState, real_training_tracks, ScenarioSampler
from jaxfollow.rl.config import TrainConfig
from jaxfollow.rl.networks import Actor, Critic, make_support, support_bound

__all__ = ["RunnerState", "Trainer"]


@struct.dataclass
class RunnerState:
    """Everything a run carries from one iteration to the next (a pytree; checkpointed whole)."""

    actor: Any
    critic: Any
    target_actor: Any
    target_critic: Any
    actor_opt: Any
    critic_opt: Any
    buffer: Any
    collector: CollectorState
    key: jax.Array
    iteration: jax.Array
    env_steps: jax.Array
    episodes: jax.Array
    updates: jax.Array
    level: jax.Array


def _optimizer(lr: float, max_norm: float):
    parts = [optax.clip_by_global_norm(max_norm)] if max_norm > 0 else []
    return optax.chain(*parts, optax.adam(lr))


class Trainer:
    """The pure functions of one training configuration (module docstring); build with :func:`make_train`."""

    def __init__(self, config: TrainConfig):

        self.config = c = config
        self.env_config = EnvConfig.from_dict(c.env_dict)
        self.env = FollowAheadEnv(self.env_config)
        tracks = real_training_tracks(c.real_paths, c.eval_paths_per_file) if c.uses_real else None
        self.sampler = ScenarioSampler(self.env_config, tracks)
        n_exploit = int(round(c.exploit_fraction * c.num_envs))
        if c.exploit_fraction > 0:
            n_exploit = max(1, n_exploit)
        self.collector = Collector(self.env, self.sampler, c.num_envs, n_exploit, c.noise, c.sigma, c.ou_theta, c.gamma)
        init_action = (c.init_action or None) if self.env_config.action == "goal" else None
        self.actor = Actor(hidden=c.hidden, layer_norm=c.layer_norm, init_action=init_action)
        self.critic = Critic(hidden=c.hidden, num_atoms=c.num_atoms, layer_norm=c.layer_norm)
        v_max = c.v_max if c.v_max > 0 else support_bound(1.0, c.gamma, self.env_config.episode_steps)
        self.support = make_support(v_max, c.num_atoms)
        self.actor_tx = _optimizer(c.actor_lr, c.max_grad_norm)
        self.critic_tx = _optimizer(c.critic_lr, c.max_grad_norm)
        self.buffer = fbx.make_item_buffer(max_length=c.buffer_size, min_length=c.min_replay,
                                           sample_batch_size=c.batch_size, add_batches=True)
        self.levels = jnp.asarray(c.levels, jnp.float32)
        cur = c.curriculum_dict
        self.mode = cur.get("mode", "schedule")
        n_lv = len(c.levels)
        sched = list(cur.get("schedule", [510, 700, 1000]))[: n_lv - 1]
        sched += [sched[-1] if sched else 0] * (n_lv - 1 - len(sched))
        self.schedule = jnp.asarray(sched, jnp.float32)
        thr = list(cur.get("thresholds", [20.0] * (n_lv - 1)))[: n_lv - 1]
        thr += [thr[-1] if thr else 0.0] * (n_lv - 1 - len(thr))
        self.thresholds = jnp.asarray(thr + [jnp.inf], jnp.float32)
        self.obs_dim = self.env.observation_size
        self._jit_cache: dict = {}

    # -- pieces ---------------------------------------------------------------------------
    def act(self, actor_params, obs):
        """The deterministic policy on a batch of observation vectors ``(B, D) -> (B, 2)``."""
        return self.actor.apply(actor_params, obs)

    def _transitions(self, pending, traj):
        c = self.config
        if pending:
            seq = jax.tree_util.tree_map(lambda p, t: jnp.concatenate([p, t], axis=1), pending, traj)
        else:  # n_step == 1
            seq = traj
        tr = jax.vmap(lambda s: losses.nstep_transitions(s, c.gamma, c.n_step))(seq)
        new_pending = jax.tree_util.tree_map(lambda x: x[:, x.shape[1] - (c.n_step - 1):], seq) if pending else {}
        item = {k: tr[k].reshape((-1,) + tr[k].shape[2:]) for k in ("obs", "action", "reward", "discount", "next_obs")}
        return item, new_pending

    _LEARNER = ("actor", "critic", "target_actor", "target_critic", "actor_opt", "critic_opt", "updates")

    def _update(self, ls: dict, batch):
        """One learner update on one sampled batch; ``ls``: the :attr:`_LEARNER` fields of the run."""
        c = self.config
        closs, cg = jax.value_and_grad(losses.critic_loss)(ls["critic"], ls["target_critic"], ls["target_actor"],
                                                           batch, self.critic, self.actor, self.support)
        cu, copt = self.critic_tx.update(cg, ls["critic_opt"], ls["critic"])
        critic = optax.apply_updates(ls["critic"], cu)
        aloss, ag = jax.value_and_grad(losses.actor_loss)(ls["actor"], critic, batch["obs"], self.critic, self.actor,
                                                          self.support)
        au, aopt = self.actor_tx.update(ag, ls["actor_opt"], ls["actor"])
        actor = optax.apply_updates(ls["actor"], au)
        ls = dict(actor=actor, critic=critic, actor_opt=aopt, critic_opt=copt,
                  target_actor=losses.soft_update(ls["target_actor"], actor, c.tau),
                  target_critic=losses.soft_update(ls["target_critic"], critic, c.tau), updates=ls["updates"] + 1)
        return ls, (closs, aloss, -aloss)

    def _learn(self, rs: RunnerState, key):
        """``updates_per_iter`` updates (none before the buffer holds ``min_replay``).

        The batches of all updates are drawn first (one key each) and the scan carries the networks only:
        the replay buffer (about 160 MB at the default size) never passes through a loop carry or a
        conditional's result, which XLA:CPU would copy once per update.
        """
        c = self.config
        keys = jax.random.split(key, c.updates_per_iter)
        ls = {k: getattr(rs, k) for k in self._LEARNER}

        def do(ls):
            batches = jax.vmap(lambda k: self.buffer.sample(rs.buffer, k).experience)(keys)
            ls, (cl, al, q) = jax.lax.scan(self._update, ls, batches)
            return ls, (cl.mean(), al.mean(), q.mean())

        def skip(ls):
            nan = jnp.full((), jnp.nan, jnp.float32)
            return ls, (nan, nan, nan)

        ls, out = jax.lax.cond(self.buffer.can_sample(rs.buffer), do, skip, ls)
        return rs.replace(**ls), out

    def _next_level(self, rs: RunnerState, exploit_mean):
        n = self.levels.shape[0]
        if n == 1 or self.mode == "none":
            return rs.level
        if self.mode == "schedule":
            lv = jnp.sum(rs.episodes >= self.schedule).astype(jnp.int32)
        else:
            reached = jnp.where(jnp.isnan(exploit_mean), False, exploit_mean >= self.thresholds[rs.level])
            lv = rs.level + reached.astype(jnp.int32)
        return jnp.clip(jnp.maximum(lv, rs.level), 0, n - 1)

    # -- the run --------------------------------------------------------------------------
    def init(self, key: jax.Array) -> RunnerState:
        c = self.config
        k_a, k_c, k_env, k_warm, key = jax.random.split(key, 5)
        obs0 = jnp.zeros((1, self.obs_dim), jnp.float32)
        actor = self.actor.init(k_a, obs0)
        critic = self.critic.init(k_c, obs0, jnp.zeros((1, 2), jnp.float32))
        probs = self.levels[0]
        cs = self.collector.init(k_env, probs, c.n_step - 1)
        buf = self.buffer.init({"obs": jnp.zeros(self.obs_dim), "action": jnp.zeros(2), "reward": jnp.zeros(()),
                                "discount": jnp.zeros(()), "next_obs": jnp.zeros(self.obs_dim)})
        # flashbax's write index is weak-typed, a restored checkpoint's is not: strong types, so a resumed run
        # reuses the compiled chunk instead of compiling it again
        buf = jax.tree_util.tree_map(lambda x: jnp.asarray(x, x.dtype), buf)
        if c.n_step > 1:  # the first n_step - 1 steps: the pending window of the first iteration
            cs, traj, _ = self.collector.unroll(cs, lambda o: self.act(actor, o), k_warm, c.n_step - 1, probs)
            cs = cs.replace(pending=traj)
        zero = jnp.zeros((), jnp.int32)
        return RunnerState(
            actor=actor, critic=critic, target_actor=actor, target_critic=critic,
            actor_opt=self.actor_tx.init(actor), critic_opt=self.critic_tx.init(critic), buffer=buf, collector=cs,
            key=key, iteration=zero, env_steps=jnp.asarray(c.num_envs * (c.n_step - 1), jnp.int32),
            episodes=jnp.zeros((), jnp.float32), updates=zero, level=zero,
        )

    def iteration(self, rs: RunnerState):
        c = self.config
        key, k_col, k_learn = jax.random.split(rs.key, 3)
        probs = self.levels[rs.level]
        cs, traj, st = self.collector.unroll(rs.collector, lambda o: self.act(rs.actor, o), k_col, c.unroll, probs)
        item, pending = self._transitions(cs.pending, traj)
        buf = self.buffer.add(rs.buffer, item)
        episodes = rs.episodes + st["exploit_count"] + st["explore_count"]
        rs = rs.replace(collector=cs.replace(pending=pending), buffer=buf, key=key,
                        env_steps=rs.env_steps + c.num_envs * c.unroll, episodes=episodes, iteration=rs.iteration + 1)
        rs, (closs, aloss, q) = self._learn(rs, k_learn)

        def mean(s, n):
            return jnp.where(n > 0, s / jnp.maximum(n, 1.0), jnp.nan)

        exploit_mean = mean(st["exploit_return"], st["exploit_count"])
        metrics = {
            "exploit_return": exploit_mean,
            "exploit_disc_return": mean(st["exploit_disc_return"], st["exploit_count"]),
            "explore_return": mean(st["explore_return"], st["explore_count"]),
            "explore_disc_return": mean(st["explore_disc_return"], st["explore_count"]),
            "in_band": mean(st["exploit_in_band"], st["exploit_steps"]),
            "step_reward": mean(st["exploit_reward"], st["exploit_steps"]),
            "critic_loss": closs, "actor_loss": aloss, "q": q,
            "level": rs.level, "episodes": episodes, "env_steps": rs.env_steps, "updates": rs.updates,
        }
        rs = rs.replace(level=self._next_level(rs, exploit_mean))
        return rs, metrics

    def run(self, rs: RunnerState, n: int, progress: Callable | None = None):
        """``n`` iterations in ``lax.scan``: ``(rs, {metric: (n,)})``."""

        def body(rs, _):
            rs, m = self.iteration(rs)
            if progress is not None:
                jax.debug.callback(progress, rs.iteration, m)
            return rs, m

        return jax.lax.scan(body, rs, None, length=int(n))

    def train(self, key: jax.Array, progress: Callable | None = None):
        """The whole run: ``(RunnerState, {metric: (iterations,)})`` (pure; jit / vmap it)."""
        return self.run(self.init(key), self.config.iterations, progress)

    def jitted(self, what: str, n: int = 0, seeds: bool = True):
        """``jax.jit`` of ``init`` (``what="init"``) or of ``run(rs, n)`` (``"run"``), vmapped over seeds
        when ``seeds``; kept on the trainer, so runs of one config in one process compile once."""
        k = (what, int(n), bool(seeds))
        if k not in self._jit_cache:
            if what == "init":
                f = self.init
            elif what == "run":
                f = functools.partial(self._run_n, n=int(n))
            else:
                raise ValueError(f"Trainer.jitted: what must be 'init' or 'run', got {what!r}")
            self._jit_cache[k] = jax.jit(_over_seeds(f) if seeds else f)
        return self._jit_cache[k]

    def _run_n(self, rs, n):
        return self.run(rs, n)

    def policy(self, rs_or_params, name: str | None = None):
        """The trained actor as a ``follow`` policy (``act(params, state, obs, key)``)."""

        params = rs_or_params.actor if isinstance(rs_or_params, RunnerState) else rs_or_params
        return learned_policy(params, hidden=self.config.hidden, layer_norm=self.config.layer_norm,
                              action_type=self.env_config.action, name=name or self.config.variant)


def _over_seeds(f):
    """``vmap`` of ``f`` over a leading seeds axis; a single seed runs unmapped (squeezed, then the axis put
    back), so its compiled step is that of one run."""
    vf = jax.vmap(f)

    def g(*args):
        leaves = jax.tree_util.tree_leaves(args)
        if leaves and all(jnp.shape(a)[:1] == (1,) for a in leaves):
            out = f(*jax.tree_util.tree_map(lambda a: a[0], args))
            return jax.tree_util.tree_map(lambda a: a[None], out)
        return vf(*args)

    return g
