"""Planner speed: one plan_step per episode, batched with vmap, on this machine.

Usage: python benchmarks/planner_speed.py [--batch 1024] [--iterations N] [--n-poses K] [--repeats 10]
Prints ms per batched call, microseconds per episode, and ms per single (unbatched) call.
"""

import argparse
import time

import jax
import jax.numpy as jnp

from jaxfollow.follow.planner import PlannerParams, plan_init, plan_step


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--n-poses", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=10)
    a = ap.parse_args()
    kw = {}
    if a.iterations:
        kw["iterations"] = a.iterations
    if a.n_poses:
        kw["n_poses"] = a.n_poses
    p = PlannerParams(**kw)
    B = a.batch
    key = jax.random.PRNGKey(0)
    k1, k2, k3 = jax.random.split(key, 3)
    pose = jnp.zeros((B, 3))
    vel = jnp.zeros((B, 2)).at[:, 0].set(1.0)
    goal = jnp.concatenate([jax.random.uniform(k1, (B, 2), minval=-4.0, maxval=4.0), jnp.zeros((B, 1))], 1)
    person = jax.random.uniform(k2, (B, 2), minval=-3.0, maxval=3.0)
    pvel = jax.random.uniform(k3, (B, 2), minval=-1.0, maxval=1.0)
    plans = jax.vmap(lambda x, g: plan_init(x, g, p))(pose, goal)

    step_b = jax.jit(jax.vmap(lambda pl, x, v, g, c, cv: plan_step(pl, x, v, g, c, cv, p)))
    out = step_b(plans, pose, vel, goal, person, pvel)
    jax.block_until_ready(out)
    t0 = time.perf_counter()
    for _ in range(a.repeats):
        out = step_b(out[1], pose, vel, goal, person, pvel)
    jax.block_until_ready(out)
    tb = (time.perf_counter() - t0) / a.repeats

    step_1 = jax.jit(lambda pl, x, v, g, c, cv: plan_step(pl, x, v, g, c, cv, p))
    one = jax.tree_util.tree_map(lambda z: z[0], plans)
    o1 = step_1(one, pose[0], vel[0], goal[0], person[0], pvel[0])
    jax.block_until_ready(o1)
    n1 = 200
    t0 = time.perf_counter()
    for _ in range(n1):
        o1 = step_1(o1[1], pose[0], vel[0], goal[0], person[0], pvel[0])
    jax.block_until_ready(o1)
    t1 = (time.perf_counter() - t0) / n1
    print(f"device={jax.devices()[0].platform} K={p.n_poses} iterations={p.iterations} batch={B}")
    print(f"batched: {tb * 1e3:.2f} ms per call, {tb / B * 1e6:.1f} us per episode ({B / tb:.0f} plans/s)")
    print(f"single:  {t1 * 1e3:.3f} ms per call")


if __name__ == "__main__":
    main()
