"""Episode collection (jaxfollow.rl.collect.Collector) on a hand-made counting environment: time-outs are
not terminal (the n-step target bootstraps), terminations are; the logged episode returns."""

import numpy as np
import jax
import jax.numpy as jnp
from flax import struct

from jaxfollow.rl import losses
from jaxfollow.rl.collect import Collector

LIMIT = 3  # steps before a time-out


@struct.dataclass
class _Flags:
    truncated: jax.Array


@struct.dataclass
class _World:
    t: jax.Array
    metrics: _Flags


@struct.dataclass
class _State:
    """The fields of a brax ``State`` that the collector reads."""

    pipeline_state: _World
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict


class _CountingEnv:
    """Reward 1 a step; an episode whose action[0] > 0.5 terminates at step 2; otherwise a time-out at LIMIT."""

    def reset_to(self, key, scenario):
        z = jnp.float32(0.0)
        return _State(_World(jnp.int32(0), _Flags(z)), jnp.zeros(1), z, z, {"in_band": z})

    def step(self, s, a):
        t = s.pipeline_state.t + 1
        term = (a[0] > 0.5) & (t == 2)
        trunc = (t >= LIMIT) & ~term
        f = lambda b: b.astype(jnp.float32)
        return _State(_World(t, _Flags(f(trunc))), jnp.full(1, t, jnp.float32), jnp.float32(1.0), f(term | trunc),
                      {"in_band": f(t == 1)})


class _Sampler:
    def sample(self, key, probs):
        return jnp.zeros(())


def test_time_outs_are_not_terminal_and_the_returns_are_summed():
    """Episode 0 terminates at its 2nd step (twice in 4 steps), episode 1 times out at its 3rd."""
    col = Collector(_CountingEnv(), _Sampler(), num_envs=2, n_exploit=2, gamma=0.5)  # noise-free
    act = lambda o: jnp.array([[1.0, 0.0], [0.0, 0.0]])

    @jax.jit  # one compile of the whole collection (cheaper than op by op)
    def collect(key):
        cs = col.init(key, jnp.ones(5), n_pending=0)
        cs, traj, stats = col.unroll(cs, act, jax.random.fold_in(key, 1), 4, jnp.ones(5))
        return cs, traj, stats, jax.vmap(lambda s: losses.nstep_transitions(s, 0.5, 1))(traj)

    cs, traj, stats, tr = collect(jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(traj["done"]), [[0, 1, 0, 1], [0, 0, 1, 0]])
    np.testing.assert_array_equal(np.asarray(traj["terminal"]), [[0, 1, 0, 1], [0, 0, 0, 0]])
    np.testing.assert_array_equal(np.asarray(traj["next_obs"])[..., 0], [[1, 2, 1, 2], [1, 2, 3, 1]])
    np.testing.assert_array_equal(np.asarray(traj["obs"])[..., 0], [[0, 1, 0, 1], [0, 1, 2, 0]])  # auto-reset
    # one-step targets: discount gamma where the episode goes on or timed out, 0 at a termination
    np.testing.assert_allclose(np.asarray(tr["discount"]), [[0.5, 0.0, 0.5, 0.0], [0.5, 0.5, 0.5, 0.5]])
    # in_band on each first step (2 + 2); episodes that ended: returns 2, 2 (episode 0) and 3 (episode 1); discounted 1.5, 1.5, 1.75
    assert float(stats["exploit_count"]) == 3.0 and float(stats["explore_count"]) == 0.0
    assert float(stats["exploit_return"]) == 7.0 and float(stats["exploit_disc_return"]) == 4.75
    assert float(stats["exploit_in_band"]) == 4.0 and float(stats["exploit_steps"]) == 8.0
    np.testing.assert_array_equal(np.asarray(cs.ep_len), [0.0, 1.0])  # episode 1 restarted one step ago
