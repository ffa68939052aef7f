"""A sharded goal-mode step (the trajectory optimiser inside ``world.step``) on 2 fake CPU devices.

``jaxfollow.benchmarks.world_throughput --host-devices 2`` once hung in goal mode.
Cause: jaxlib's batched LAPACK Cholesky (the optimiser's LM step) splits a
batch of 32 or more matrices into chunks on XLA:CPU's intra-op pool and
blocks its thread until they finish; with 2 devices on a 2-thread pool both
threads wait and the step deadlocks.  ``world.host_device_env`` sizes the
pool (``NPROC``).  The check runs in a subprocess (this process already
started jax with one device), at 64 episodes (32 per device, a size that
deadlocked without the fix) and 2 steps, and compares the sharded result with
the same step on one device of the same process.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from jaxfollow.follow import world

CHILD = r"""
import jax, jax.numpy as jnp, numpy as np
from jaxfollow.follow import scenarios, world

assert len(jax.devices()) == 2, jax.devices()
assert not world.cpu_pool_too_small()
B, steps = 64, 2
cfg = world.EnvConfig(action="goal", planner=dict(n_poses=8, iterations=2, line_search=2),
                      noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)
st = scenarios.stack(list(scenarios.table3_1(steps=steps).values())[:4])
st = jax.tree_util.tree_map(lambda x: x[jnp.arange(B) % x.shape[0]], st)
s0 = jax.jit(lambda k, s: world.reset_batch(k, s, cfg))(jax.random.split(jax.random.PRNGKey(0), B), st)
actions = jnp.tile(jnp.array([[0.6, 0.0], [0.4, 0.3]], jnp.float32), (B // 2, 1))

@jax.jit
def run(s):
    def body(s, _):
        s = world.step_batch(s, actions, cfg)
        return s, s.metrics.cmd
    return jax.lax.scan(body, s, None, length=steps)

one = jax.device_put(s0, jax.devices()[0])
s1, cmd1 = run(one)
sh = world.shard(s0)
s2, cmd2 = run(sh)
jax.block_until_ready((s1, s2))
assert len(sh.robot.pose.sharding.device_set) == 2
assert len(s2.robot.pose.sharding.device_set) == 2 and not s2.robot.pose.sharding.is_fully_replicated
assert cmd2.sharding.shard_shape(cmd2.shape)[1] == B // 2, cmd2.sharding
assert np.isfinite(np.asarray(cmd2)).all() and float(np.abs(np.asarray(cmd2)).max()) > 0
np.testing.assert_allclose(np.asarray(cmd2), np.asarray(cmd1), rtol=1e-4, atol=1e-5)
np.testing.assert_allclose(np.asarray(s2.robot.pose), np.asarray(s1.robot.pose), rtol=1e-4, atol=1e-5)
np.testing.assert_allclose(np.asarray(s2.plan.poses), np.asarray(s1.plan.poses), rtol=1e-4, atol=1e-4)
# velocity mode (no optimiser) sharded the same way
vcfg = cfg.replace(action="velocity")
sv = jax.jit(lambda s, a: world.step_batch(s, a, vcfg))(world.shard(s0), actions)
assert len(sv.obs.vector.sharding.device_set) == 2
print("ok")
"""


def test_sharded_goal_mode_step_on_two_host_devices():
    env = world.host_device_env(2)
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "ok" in out.stdout, (out.stdout[-1000:], out.stderr[-3000:])


def test_host_device_env_sizes_the_pool():
    env = world.host_device_env(2, {"XLA_FLAGS": "--xla_foo", "NPROC": "1"})
    assert env["XLA_FLAGS"] == "--xla_foo --xla_force_host_platform_device_count=2"
    assert int(env["NPROC"]) >= max(world._cpu_cores(), 2) + 2
    assert world.host_device_env(2, {"NPROC": "999"})["NPROC"] == "999"  # a larger pool is kept
    with pytest.raises(ValueError):
        world.host_device_env(0)
