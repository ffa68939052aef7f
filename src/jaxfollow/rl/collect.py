"""Parallel episode collection for off-policy training (thesis §3.2.2.3–3.2.2.4).

The :class:`~jaxfollow.follow.world.env.FollowAheadEnv` is vmapped over
``num_envs`` episodes (brax style).  Each iteration draws one fresh start
state per episode from the current curriculum level (:class:`ScenarioSampler`)
and runs ``unroll`` steps; an episode that ends swaps in its fresh start
state (auto-reset), so every episode is a new person path and spawn.  The
first ``n_exploit`` episodes run the noise-free policy (the exploiting
agent), the others add Gaussian or Ornstein–Uhlenbeck noise to the actor's
action.  The last ``n_step - 1`` steps of an iteration are kept
(``CollectorState.pending``) so that every step starts an n-step transition.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxfollow import skeleton
from jaxfollow.follow import scenarios as scenarios_lib
from jaxfollow.follow.scenarios import path_files, Scenario
from jaxfollow.follow.world import humans
from jaxfollow.follow.world.env import FollowAheadEnv

__all__ = ["ScenarioSampler", "CollectorState", "Collector", "real_training_tracks"]


def real_training_tracks(sources=(), skip_longest: int = 2, min_seconds: float = 8.0) -> list[np.ndarray]:
    """ETH/UCY tracks ``[(T_i, 2) m at 2.5 Hz]`` for training, without each file's ``skip_longest`` longest
    (those are ``follow.evaluate``'s real-path setting, ``scenarios.real_path_scenarios``).

    ``sources``: files or folders of ETH/UCY text files; empty: the carried ``jaxfollow/assets/paths``.
    """
    from importlib import resources

    if not sources:
        sources = [str(resources.files("jaxfollow") / "assets" / "paths")]

    files = path_files(sources, "real_training_tracks")
    out = []
    for f in files:
        tracks = sorted(scenarios_lib.load_eth_ucy(f, min_seconds=min_seconds), key=len, reverse=True)
        out += tracks[int(skip_longest):]
    if not out:
        raise ValueError(f"real_training_tracks: no tracks of at least {min_seconds} s left in {list(sources)}")
    return out


class ScenarioSampler:
    """Random training episodes with person sources mixed by level probabilities (``rl.config.SOURCES``).

    ``sample(key, probs (5,)) -> Scenario`` (single, jit/vmap-able, ``probs``
    may be traced): the person from ``humans.sample_person`` (straight,
    circle, curve, drawn path) or a recorded track (``real``), the robot
    spawned ``spawn_distance`` m away at a uniformly random angle and heading (§3.2.2.4).
    """

    def __init__(self, env_config, real_tracks: list | None = None):
        self.config = env_config
        self.T = int(env_config.episode_steps)
        self.library = {k: jnp.asarray(v) for k, v in humans.drawn_path_library().items()}
        self.real = None
        if real_tracks:
            scs = [scenarios_lib.from_path(xy, fps=2.5, dt=env_config.dt, max_steps=self.T, name=f"r{i}")
                   for i, xy in enumerate(real_tracks)]
            bank = scenarios_lib.stack(scs, self.T)
            self.real = (bank.person, bank.length)

    def sample(self, key: jax.Array, probs: jax.Array) -> Scenario:
        cfg = self.config
        ks, kp, kr, kd, ka, kh = jax.random.split(key, 6)
        probs = jnp.asarray(probs, jnp.float32)
        gen = probs[:4]
        gen = jnp.where(gen.sum() > 0, gen / jnp.maximum(gen.sum(), 1e-12), jnp.full(4, 0.25))
        person = humans.sample_person(kp, gen, self.T, cfg.dt, self.library, cfg.straight_speed)
        length = jnp.asarray(self.T, jnp.int32)
        if self.real is not None:
            use_real = jax.random.uniform(ks) < probs[4] / jnp.maximum(probs.sum(), 1e-12)
            i = jax.random.randint(kr, (), 0, self.real[0].shape[0])
            person = jnp.where(use_real, self.real[0][i], person)
            length = jnp.where(use_real, self.real[1][i], length)
        d = jax.random.uniform(kd, (), minval=cfg.spawn_distance[0], maxval=cfg.spawn_distance[1])
        a = jax.random.uniform(ka, (), minval=-jnp.pi, maxval=jnp.pi)
        h = jax.random.uniform(kh, (), minval=-jnp.pi, maxval=jnp.pi)
        return Scenario(
            person=person.astype(jnp.float32),
            joints=jnp.zeros((1, skeleton.NUM_JOINTS, 3), jnp.float32),
            robot_start=jnp.stack([d * jnp.cos(a), d * jnp.sin(a), h]),
            length=length,
        )


@struct.dataclass
class CollectorState:
    """Batched collection state (leading axis ``num_envs``).

    Attributes:
      env: the brax ``State`` of every episode.
      noise: ``(B, 2)`` OU noise state (zeros for Gaussian noise).
      ep_return, ep_disc_return, ep_len: ``(B,)`` running episode sums.
      pending: the last ``n_step - 1`` steps ``{field: (B, n_step - 1, ...)}`` (``{}`` for none).
    """

    env: Any
    noise: jax.Array
    ep_return: jax.Array
    ep_disc_return: jax.Array
    ep_len: jax.Array
    pending: Any


class Collector:
    """Vmapped episodes of one :class:`FollowAheadEnv` with exploration and auto-reset.

    Args:
      env: the environment (its config's ``action`` is the policy's action type).
      sampler: :class:`ScenarioSampler`.
      num_envs: parallel episodes ``B``; ``n_exploit`` of them run noise-free.
      noise, sigma, ou_theta: exploration (``"gaussian"`` or ``"ou"``), std, OU mean reversion.
      gamma: discount of the logged discounted returns.
    """

    def __init__(self, env: FollowAheadEnv, sampler: ScenarioSampler, num_envs: int, n_exploit: int,
                 noise: str = "gaussian", sigma: float = 0.3, ou_theta: float = 0.15, gamma: float = 0.99):
        self.env, self.sampler = env, sampler
        self.B, self.n_exploit = int(num_envs), int(n_exploit)
        self.noise, self.sigma, self.ou_theta, self.gamma = noise, float(sigma), float(ou_theta), float(gamma)
        self.sigmas = jnp.where(jnp.arange(self.B) < self.n_exploit, 0.0, self.sigma).astype(jnp.float32)

    def fresh(self, key: jax.Array, probs: jax.Array):
        """``(B,)`` new start states (brax ``State``) drawn with level probabilities ``probs`` ``(5,)``."""
        ks = jax.random.split(key, 2 * self.B)
        scen = jax.vmap(self.sampler.sample, in_axes=(0, None))(ks[: self.B], probs)
        return jax.vmap(self.env.reset_to)(ks[self.B:], scen)

    def init(self, key: jax.Array, probs: jax.Array, n_pending: int) -> CollectorState:
        st = self.fresh(key, probs)
        B = self.B
        z = jnp.zeros((B,), jnp.float32)
        obs_dim = st.obs.shape[-1]
        pending = {} if n_pending == 0 else {
            "obs": jnp.zeros((B, n_pending, obs_dim)), "action": jnp.zeros((B, n_pending, 2)),
            "reward": jnp.zeros((B, n_pending)), "terminal": jnp.zeros((B, n_pending)), "done": jnp.zeros((B, n_pending)),
            "next_obs": jnp.zeros((B, n_pending, obs_dim)), "valid": jnp.zeros((B, n_pending)),
        }
        return CollectorState(env=st, noise=jnp.zeros((B, 2)), ep_return=z, ep_disc_return=z, ep_len=z, pending=pending)

    def _explore(self, a, noise, key):
        eps = jax.random.normal(key, a.shape)
        if self.noise == "ou":
            noise = noise - self.ou_theta * noise + self.sigmas[:, None] * eps
        else:
            noise = self.sigmas[:, None] * eps
        return jnp.clip(a + noise, -1.0, 1.0), noise

    def unroll(self, cs: CollectorState, act_fn, key: jax.Array, steps: int, probs: jax.Array):
        """``steps`` steps of every episode with ``act_fn(obs (B, D)) -> (B, 2)``.

        Returns ``(cs, traj, stats)``: ``traj`` ``{field: (B, steps, ...)}``
        (the fields of :func:`jaxfollow.rl.losses.nstep_transitions`),
        ``stats`` sums over the episodes that ended (``exploit_*`` / ``explore_*``
        ``return``, ``disc_return``, ``count``) and the exploiting episodes'
        per-step ``in_band`` and ``reward`` sums with their step count.
        """
        k_fresh, k_run = jax.random.split(key)
        fresh = self.fresh(k_fresh, probs)
        exploit = (jnp.arange(self.B) < self.n_exploit).astype(jnp.float32)

        def body(cs, k):
            st = cs.env
            a, noise = self._explore(act_fn(st.obs), cs.noise, k)
            nst = jax.vmap(self.env.step)(st, a)
            done = nst.done
            terminal = done * (1.0 - nst.pipeline_state.metrics.truncated)
            ret = cs.ep_return + nst.reward
            disc = cs.ep_disc_return + (self.gamma ** cs.ep_len) * nst.reward
            step = {"obs": st.obs, "action": a, "reward": nst.reward, "terminal": terminal, "done": done,
                    "next_obs": nst.obs, "valid": jnp.ones_like(done)}
            stats = {
                "exploit_return": jnp.sum(done * exploit * ret), "exploit_disc_return": jnp.sum(done * exploit * disc),
                "exploit_count": jnp.sum(done * exploit),
                "explore_return": jnp.sum(done * (1 - exploit) * ret),
                "explore_disc_return": jnp.sum(done * (1 - exploit) * disc),
                "explore_count": jnp.sum(done * (1 - exploit)),
                "exploit_in_band": jnp.sum(exploit * nst.metrics["in_band"]),
                "exploit_reward": jnp.sum(exploit * nst.reward), "exploit_steps": jnp.sum(exploit),
            }
            d = done > 0
            nst = jax.tree_util.tree_map(lambda f, s: jnp.where(d.reshape((-1,) + (1,) * (s.ndim - 1)), f, s), fresh, nst)
            keep = 1.0 - done
            cs = cs.replace(env=nst, noise=noise * keep[:, None], ep_return=ret * keep, ep_disc_return=disc * keep,
                            ep_len=(cs.ep_len + 1.0) * keep)
            return cs, (step, stats)

        cs, (traj, stats) = jax.lax.scan(body, cs, jax.random.split(k_run, steps))
        traj = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), traj)  # (B, steps, ...)
        stats = jax.tree_util.tree_map(lambda x: x.sum(0), stats)
        return cs, traj, stats
