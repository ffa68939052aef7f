"""Planner speed: plans per second for B episodes, batched two ways, in one run.

Compares, on the same random problems and in the same process,

* ``lanes``: :func:`jaxfollow.follow.planner.plan_step_batch` (episodes as the
  trailing axis of the element-wise work), and
* ``vmap``: ``jax.vmap(plan_step)`` (the single-episode function mapped; what
  the batched world's ``step_batch`` does),

and checks they agree.  Also times one unbatched call (a robot's control loop).

    .venv/bin/python benchmarks/planner_speed.py --batch 256 1024 4096
    .venv/bin/python benchmarks/planner_speed.py --n-poses 5 --iterations 2 --line-search 2

Ratios are the figures to compare: absolute times drift with the machine's load.
"""

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow.follow.planner import PlannerParams, plan_init_batch, plan_step, plan_step_batch


def problems(B: int, seed: int = 0):
    """Random planning problems: robot at the origin (random heading), goal within 4 m, person within 3 m."""
    k = jax.random.split(jax.random.PRNGKey(seed), 4)
    pose = jnp.concatenate([jnp.zeros((B, 2)), jax.random.uniform(k[0], (B, 1), minval=-3.0, maxval=3.0)], 1)
    vel = jnp.zeros((B, 2)).at[:, 0].set(1.0)
    goal = jnp.concatenate([jax.random.uniform(k[1], (B, 2), minval=-4.0, maxval=4.0), jnp.zeros((B, 1))], 1)
    person = jax.random.uniform(k[2], (B, 2), minval=-3.0, maxval=3.0)
    pvel = jax.random.uniform(k[3], (B, 2), minval=-1.0, maxval=1.0)
    return pose, vel, goal, person, pvel


def best_time(f, args, repeats: int) -> float:
    out = f(*args)
    jax.block_until_ready(out)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, nargs="+", default=[256, 1024])
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--n-poses", type=int, default=None)
    ap.add_argument("--line-search", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-vmap", action="store_true", help="skip the vmap(plan_step) comparison")
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    a = ap.parse_args()
    kw = {k: v for k, v in (("iterations", a.iterations), ("n_poses", a.n_poses), ("line_search", a.line_search)) if v}
    p = PlannerParams(**kw)
    rows = []
    print(f"device={jax.devices()[0].platform} K={p.n_poses} iterations={p.iterations} line_search={p.line_search}")
    for B in a.batch:
        pose, vel, goal, person, pvel = problems(B)
        plans = plan_init_batch(pose, goal, p, person_xy=person)
        args = (plans, pose, vel, goal, person, pvel)
        lanes = jax.jit(lambda *x: plan_step_batch(*x, p))
        t_lanes = best_time(lanes, args, a.repeats)
        row = dict(batch=B, lanes_ms=t_lanes * 1e3, lanes_us_per_plan=t_lanes / B * 1e6, lanes_plans_per_s=B / t_lanes)
        if not a.no_vmap:
            vm = jax.jit(jax.vmap(lambda *x: plan_step(*x, p)))
            t_vmap = best_time(vm, args, a.repeats)
            diff = float(jnp.max(jnp.abs(lanes(*args)[0] - vm(*args)[0])))
            row.update(vmap_ms=t_vmap * 1e3, speedup_vs_vmap=t_vmap / t_lanes, max_cmd_diff=diff)
        rows.append(row)
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)
    one = jax.jit(lambda pl, *x: plan_step(pl, *x, p))
    pose, vel, goal, person, pvel = problems(1)
    plan1 = jax.tree_util.tree_map(lambda z: z[0], plan_init_batch(pose, goal, p, person_xy=person))
    t1 = best_time(one, (plan1, pose[0], vel[0], goal[0], person[0], pvel[0]), max(a.repeats, 20))
    print(f"single episode: {t1 * 1e3:.3f} ms per plan_step")
    if a.out:
        with open(a.out, "w") as f:
            json.dump(dict(params=dict(n_poses=p.n_poses, iterations=p.iterations, line_search=p.line_search),
                           device=str(jax.devices()[0]), batches=rows, single_ms=t1 * 1e3), f, indent=1)


if __name__ == "__main__":
    main()
