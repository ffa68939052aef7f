"""Planner speed: plans per second for B episodes, batched two ways, in one run.

Compares, on the same random problems and in the same process,

* ``lanes``: :func:`jaxfollow.follow.planner.plan_step_batch` (episodes as the
  trailing axis of the element-wise work), and
* ``vmap``: ``jax.vmap(plan_step)`` (the single-episode function mapped; what
  the batched world's ``step_batch`` does),

and checks they agree.  Also times one unbatched call (a robot's control loop).
Timing is :func:`benchmarks.harness.time_fn`'s (the figures are the fastest of
``--repeats`` calls; ``--out`` writes all samples, percentiles, compile and
first-call time and metadata in the harness's JSON schema).

    .venv/bin/python -m jaxfollow.benchmarks.planner_speed --batch 256 1024 4096
    .venv/bin/python -m jaxfollow.benchmarks.planner_speed --n-poses 5 --iterations 2 --line-search 2

Ratios are the figures to compare: absolute times drift with the machine's load.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from jaxfollow.benchmarks import harness
from jaxfollow.follow.planner import PlannerParams, plan_init_batch, plan_step, plan_step_batch


def problems(B: int, seed: int = 0):
    """Random planning problems: robot at the origin (random heading), goal within 4 m, person within 3 m.

    Returns pose ``(B, 3)``, velocity ``(B, 2)``, goal ``(B, 3)``, person position ``(B, 2)`` and velocity ``(B, 2)``.
    """
    k = jax.random.split(jax.random.PRNGKey(seed), 4)
    pose = jnp.concatenate([jnp.zeros((B, 2)), jax.random.uniform(k[0], (B, 1), minval=-3.0, maxval=3.0)], 1)
    vel = jnp.zeros((B, 2)).at[:, 0].set(1.0)
    goal = jnp.concatenate([jax.random.uniform(k[1], (B, 2), minval=-4.0, maxval=4.0), jnp.zeros((B, 1))], 1)
    person = jax.random.uniform(k[2], (B, 2), minval=-3.0, maxval=3.0)
    pvel = jax.random.uniform(k[3], (B, 2), minval=-1.0, maxval=1.0)
    return pose, vel, goal, person, pvel


def _metrics(B: int, t: harness.Timing) -> dict:
    """Plans/s (fastest call) and the fastest and median call in ms."""
    return {"plans_per_s": B / t.min_s, "best_ms": t.min_s * 1e3, "p50_ms": t.p50_s * 1e3}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, nargs="+", default=[256, 1024])
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--n-poses", type=int, default=None)
    ap.add_argument("--line-search", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=0, help="untimed calls after the first")
    ap.add_argument("--no-vmap", action="store_true", help="skip the vmap(plan_step) comparison")
    ap.add_argument("--out", default=None, help="write the results as JSON here (benchmarks.harness schema)")
    a = ap.parse_args(argv)
    kw = {k: v for k, v in (("iterations", a.iterations), ("n_poses", a.n_poses), ("line_search", a.line_search)) if v}
    p = PlannerParams(**kw)
    params = dict(n_poses=p.n_poses, iterations=p.iterations, line_search=p.line_search)
    results, rows = [], []
    print(f"device={jax.devices()[0].platform} K={p.n_poses} iterations={p.iterations} line_search={p.line_search}")
    for B in a.batch:
        pose, vel, goal, person, pvel = problems(B)
        plans = plan_init_batch(pose, goal, p, person_xy=person)
        args = (plans, pose, vel, goal, person, pvel)
        lanes = jax.jit(lambda *x: plan_step_batch(*x, p))
        tl, lanes_exe = harness.time_fn(lanes, *args, warmup=a.warmup, repeats=a.repeats, return_executable=True)
        t_lanes = tl.min_s
        row = dict(batch=B, lanes_ms=t_lanes * 1e3, lanes_us_per_plan=t_lanes / B * 1e6, lanes_plans_per_s=B / t_lanes)
        results.append(harness.Result("plan_step_batch", {**params, "batch": B}, _metrics(B, tl), tl))
        if not a.no_vmap:
            vm = jax.jit(jax.vmap(lambda *x: plan_step(*x, p)))
            tv, vm_exe = harness.time_fn(vm, *args, warmup=a.warmup, repeats=a.repeats, return_executable=True)
            t_vmap = tv.min_s
            diff = float(jnp.max(jnp.abs(lanes_exe(*args)[0] - vm_exe(*args)[0])))
            row.update(vmap_ms=t_vmap * 1e3, speedup_vs_vmap=t_vmap / t_lanes, max_cmd_diff=diff)
            results.append(harness.Result("vmap(plan_step)", {**params, "batch": B},
                                          {**_metrics(B, tv), "speedup_of_lanes": t_vmap / t_lanes,
                                           "max_cmd_diff": diff}, tv))
        rows.append(row)
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)
    one = jax.jit(lambda pl, *x: plan_step(pl, *x, p))
    pose, vel, goal, person, pvel = problems(1)
    plan1 = jax.tree_util.tree_map(lambda z: z[0], plan_init_batch(pose, goal, p, person_xy=person))
    t1 = harness.time_fn(one, plan1, pose[0], vel[0], goal[0], person[0], pvel[0], warmup=a.warmup,
                         repeats=max(a.repeats, 20))
    results.append(harness.Result("plan_step", {**params, "batch": 1}, _metrics(1, t1), t1))
    print(f"single episode: {t1.min_s * 1e3:.3f} ms per plan_step (p50 {t1.p50_s * 1e3:.3f}, p99 {t1.p99_s * 1e3:.3f})")
    print()
    print(harness.markdown_table(results, [("function", "name", ""), ("batch", "batch", ""),
                                           ("best ms", "best_ms", ".4g"), ("p50 ms", "p50_ms", ".4g"),
                                           ("plans/s", "plans_per_s", ",.0f"), ("compile s", "compile_s", ".2f")]))
    if a.out:
        harness.write_json(a.out, results, benchmark="planner_speed", settings=vars(a),
                           summary={"params": params, "single_ms": t1.min_s * 1e3})
        print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
