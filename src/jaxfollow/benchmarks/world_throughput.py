"""Follow-ahead world throughput: env-steps per second against the number of parallel episodes.

Runs ``steps`` control steps of B episodes inside one jitted ``lax.scan``
(no resets inside the timed loop; the episode tables hold ``steps`` rows), for
B in 1 … 16384, in velocity mode (no optimiser) and in goal mode with the
trajectory optimiser (``follow.planner.plan_step``) in the step, and compares
with the reference worlds of :mod:`benchmarks.reference_worlds` (velocity
mode, checked against the JAX world first): a plain Python loop over
episodes, numpy batched over episodes and — with numba installed (``pip
install -e .[bench]``) — the same world compiled by numba over all cores,
once as a plain loop per episode and once as a loop written for the CPU's
vector units: what compiled code reaches here.  Then the throughput ratios,
each size timed interleaved in one run (:func:`interleaved_ratios`: JAX
against the numba lanes loop, and the observation noise's cost against the
noiseless step), the goal-mode rate, and one robot's step and plan time
(:func:`batch1_times`, the control-step case).

    .venv/bin/python -m jaxfollow.benchmarks.world_throughput --out runs/bench/world.json
    .venv/bin/python -m jaxfollow.benchmarks.world_throughput --quick      # small sizes only
    .venv/bin/python -m jaxfollow.benchmarks.world_throughput --host-devices 2   # batch sharded over 2 CPU devices
    .venv/bin/python -m jaxfollow.benchmarks.world_throughput --profile 4096     # where a step's time goes, per XLA kernel

By default jax sees one CPU device (XLA still splits some loops over two
threads); ``--host-devices N`` sets ``XLA_FLAGS=--xla_force_host_platform_device_count=N``
and ``NPROC`` (XLA:CPU's thread-pool size, at least cores + N:
``world.host_device_env``, without which the sharded goal-mode step
deadlocks) before jax starts, and the episodes are then sharded over the N
devices (``world.shard``).  Timing is :func:`benchmarks.harness.time_fn`'s:
env-steps/s is B · steps over the fastest of ``--repeats`` runs, and each row
also records the process CPU time per env-step (fastest run), which is less
disturbed by other work on a shared machine; ``--out`` writes the harness's
JSON schema (all samples, percentiles, compile and first-call time, metadata).
"""

from __future__ import annotations

import argparse
import os
import sys


def _host_devices(argv) -> int:
    """``--host-devices N`` from the command line (0 when absent); read before jax is imported."""
    for i, a in enumerate(argv):
        if a == "--host-devices" and i + 1 < len(argv):
            return int(argv[i + 1])
        if a.startswith("--host-devices="):
            return int(a.split("=", 1)[1])
    return 0



if __name__ == "__main__" and _host_devices(sys.argv[1:]) > 0:
    # XLA_FLAGS and a large enough XLA:CPU thread pool (NPROC; without it the sharded goal-mode step
    # deadlocks in the optimiser's batched Cholesky, world.host_device_env), before jax's CPU backend starts
    # (importing jaxfollow imports jax but starts no backend)
    from jaxfollow.follow.world import host_device_env

    os.environ.update(host_device_env(_host_devices(sys.argv[1:])))

import jax  # noqa: E402  (after XLA_FLAGS)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxfollow.benchmarks import harness  # noqa: E402
from jaxfollow.benchmarks.reference_worlds import numba_world, numpy_policy, numpy_world, python_loop_world  # noqa: E402
from jaxfollow.follow import scenarios, world  # noqa: E402

#: velocity mode without observation noise: the world the reference worlds implement
NOISELESS = world.EnvConfig(action="velocity", noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)

SCENARIOS = ("straight_ahead", "turning_inside", "turning_outside", "trajectory_one")  # cycled over the episodes


def scenario_batch(B: int, steps: int):
    """B episodes of ``steps`` steps: the §3.1 scenarios of :data:`SCENARIOS`, cycled."""
    sc = scenarios.table3_1(steps=steps)
    st = scenarios.stack([sc[n] for n in SCENARIOS])
    idx = jnp.arange(B) % len(SCENARIOS)
    return jax.tree_util.tree_map(lambda x: x[idx], st)


def reference_inputs(B: int, steps: int):
    """The reference worlds' inputs: person ``(B, steps+1, 5)`` and relative robot start ``(B, 3)``, float64."""
    sc = scenario_batch(B, steps)
    return np.asarray(sc.person, np.float64), np.asarray(sc.robot_start, np.float64)


def jax_policy(vec):
    """:func:`numpy_policy` in jax: ``(B, 100)`` observation -> ``(B, 2)`` action; depends on the state, so nothing is hoisted."""
    return jnp.array([[0.3, 0.05]], jnp.float32) + 0.1 * jnp.tanh(vec[:, :2])


def make_runner(cfg: world.EnvConfig, B: int, steps: int, shard: bool):
    """A jitted ``run(state) -> (state, reward sum)`` of ``steps`` steps of B episodes, and the start state."""
    sc = scenario_batch(B, steps)
    keys = jax.random.split(jax.random.PRNGKey(0), B)
    state = world.reset_batch(keys, sc, cfg)
    if shard and B % len(jax.devices()) == 0:
        state = world.shard(state)

    @jax.jit
    def run(state):
        def body(s, _):
            s = world.step_batch(s, jax_policy(s.obs.vector), cfg)
            return s, s.reward
        s, r = jax.lax.scan(body, state, None, length=steps)
        return s, r.sum()

    return run, state


def _throughput(name: str, mode: str, B: int, steps: int, t: harness.Timing) -> harness.Result:
    n = B * steps
    return harness.Result(name, {"mode": mode, "episodes": B, "steps": steps},
                          {"steps_per_s": n / t.min_s, "cpu_ns_per_step": t.cpu_min_s / n * 1e9,
                           "compile_s": t.compile_s}, t)


def time_jax(cfg, B: int, steps: int, repeats: int, mode: str = "jax", warmup: int = 0, shard: bool = True):
    """The JAX world at B episodes: a :class:`harness.Result` (env-steps/s, CPU-ns/env-step, compile s)."""
    run, state = make_runner(cfg, B, steps, shard)
    return _throughput("jax_world", mode, B, steps, harness.time_fn(run, state, warmup=warmup, repeats=repeats))


REFERENCES = {  # name: (table label, needs numba)
    "python_loop": ("plain Python loop (numpy, one episode at a time)", False),
    "numpy_vectorised": ("numpy vectorised over episodes", False),
    "numba_scalar_loop": ("numba-compiled, all cores, one float64 loop per episode (reference_worlds/numba_world.py)", True),
    "numba_lanes_loop": ("numba-compiled, all cores, float32 lanes, polynomial trig (reference_worlds/numba_world.py)", True),
}


def time_reference(kind: str, cfg, B: int, steps: int, repeats: int = 1):
    """A reference world of :data:`REFERENCES` at B episodes (fastest of ``repeats`` after a first call, which
    compiles numba's); ``None`` for a numba form without numba."""
    if kind not in REFERENCES:
        raise ValueError(f"unknown reference world {kind!r}; one of {sorted(REFERENCES)}")
    label, needs_numba = REFERENCES[kind]
    if needs_numba and not numba_world.available():
        return None
    person, start = reference_inputs(B, steps)
    fn = {
        "python_loop": lambda: python_loop_world(person, start, numpy_policy, steps, cfg),
        "numpy_vectorised": lambda: numpy_world(person, start, numpy_policy, steps, cfg),
        "numba_scalar_loop": lambda: numba_world.run(person, start, steps, cfg),
        "numba_lanes_loop": lambda: numba_world.run_lanes(person, start, steps, cfg),
    }[kind]
    return _throughput(f"{kind}_B{B}", label, B, steps, harness.time_fn(fn, warmup=0, repeats=repeats))


def interleaved_ratios(B: int, steps: int, rounds: int = 12) -> dict:
    """The throughput ratios at B episodes, from one interleaved run (:func:`harness.interleaved`).

    Cases: the JAX world in velocity mode noiseless and with the default
    observation noise, and (with numba) the numba lanes loop on the same
    episodes.  Returns ``{"B", "jax_noiseless", "jax_noisy", "numba_lanes"}``
    (env-steps/s from each case's fastest round; ``numba_lanes`` None without
    numba), ``"jax_vs_numba_lanes"`` (noiseless JAX / numba) and
    ``"noise_cost"`` (noisy / noiseless time).
    """
    cases = {}
    for name, cfg in (("jax_noiseless", NOISELESS), ("jax_noisy", world.EnvConfig(action="velocity"))):
        run, state = make_runner(cfg, B, steps, shard=True)
        cases[name] = (run, (state,))
    if numba_world.available():
        person, start = reference_inputs(B, steps)
        cases["numba_lanes"] = (lambda: numba_world.run_lanes(person, start, steps, NOISELESS), ())
    t = harness.interleaved(cases, rounds=rounds, warmup=2)
    rate = {n: B * steps / tt.min_s for n, tt in t.items()}
    out = {"B": B, **rate, "numba_lanes": rate.get("numba_lanes")}
    out["jax_vs_numba_lanes"] = None if out["numba_lanes"] is None else rate["jax_noiseless"] / out["numba_lanes"]
    out["noise_cost"] = t["jax_noisy"].min_s / t["jax_noiseless"].min_s
    return out


def batch1_times(repeats: int = 200, planner: bool = True) -> dict:
    """One robot (the control-step case): the world's step in velocity and (with ``planner``) goal
    mode and one ``plan_step``, each jitted alone; fastest and p50 call in ms."""
    from jaxfollow.follow.planner import PlannerParams, plan_init, plan_step

    out = {}
    modes = [("world_step_velocity", world.EnvConfig(action="velocity"))]
    if planner:
        modes.append(("world_step_goal", world.EnvConfig(action="goal")))
    for name, cfg in modes:
        sc = jax.tree_util.tree_map(lambda x: x[0], scenario_batch(1, 20))
        state = world.reset(jax.random.PRNGKey(0), sc, cfg)
        fn = jax.jit(lambda s, cfg=cfg: world.step(s, jnp.array([0.3, 0.05], jnp.float32), cfg))
        tt = harness.time_fn(fn, state, warmup=3, repeats=repeats)
        out[name] = {"best_ms": tt.min_s * 1e3, "p50_ms": tt.p50_s * 1e3}
    if not planner:
        return out
    p = PlannerParams()
    pose, goal = jnp.array([0.0, 0.0, 0.3]), jnp.array([2.0, 1.0, 0.0])
    plan = plan_init(pose, goal, p)
    args = (plan, pose, jnp.array([0.5, 0.0]), goal, jnp.array([0.5, -1.0]), jnp.array([1.0, 0.0]))
    tt = harness.time_fn(jax.jit(lambda *a: plan_step(*a, p)), *args, warmup=3, repeats=repeats)
    out["plan_step"] = {"best_ms": tt.min_s * 1e3, "p50_ms": tt.p50_s * 1e3}
    return out


def check_numba_world(cfg, steps=20):
    """Largest difference of the numba worlds' reward sums from the numpy world's (4 episodes); None without numba."""
    if not numba_world.available():
        return None
    person, start = reference_inputs(4, steps)
    rn, _ = numpy_world(person, start, numpy_policy, steps, cfg)
    tot, _ = numba_world.run(person, start, steps, cfg)
    tot_lanes, _ = numba_world.run_lanes(person, start, steps, cfg)
    return max(float(np.abs(rn.sum(0) - tot).max()), float(np.abs(rn.sum(0) - tot_lanes).max()))


def check_same_world(cfg, steps=20):
    """Largest difference of the numpy world's rewards from the JAX world's (4 episodes; velocity mode, no noise)."""
    B = 4
    _, state = make_runner(cfg, B, steps, shard=False)

    def jax_rewards(state):
        def body(s, _):
            s = world.step_batch(s, jax_policy(s.obs.vector), cfg)
            return s, s.reward

        return jax.lax.scan(body, state, None, length=steps)[1]

    rj = np.asarray(jax.jit(jax_rewards)(state))
    rn, _ = numpy_world(*reference_inputs(B, steps), numpy_policy, steps, cfg)
    return float(np.abs(rj - rn).max())


def profile_kernels(cfg, B: int, steps: int, top: int = 25) -> list[tuple[str, float]]:
    """Per-kernel wall time (ns per env-step) of the jitted scan (:func:`harness.kernel_profile`), the ``top`` largest."""
    run, state = make_runner(cfg, B, steps, shard=False)
    per_call = harness.kernel_profile(run, state)
    return [(name, ns / (steps * B)) for name, ns in per_call[:top]]


TABLE = [("mode", "mode", ""), ("episodes", "episodes", ""), ("env-steps/s", "steps_per_s", ",.0f"),
         ("CPU-ns/env-step", "cpu_ns_per_step", ".0f")]


def main(argv=None) -> dict | None:
    """The command; returns the run's document (:func:`harness.to_document`; None for ``--profile``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1, 16, 256, 1024, 4096, 16384])
    ap.add_argument("--planner-sizes", type=int, nargs="*", default=None,
                    help="sizes for goal mode (default: --sizes up to 4096)")
    ap.add_argument("--steps", type=int, default=80)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=0, help="untimed runs after the first (JAX rows)")
    ap.add_argument("--python-loop-episodes", type=int, default=16)
    ap.add_argument("--numpy-episodes", type=int, default=1024)
    ap.add_argument("--numba-sizes", type=int, nargs="*", default=[1024, 4096, 16384])
    ap.add_argument("--ratio-sizes", type=int, nargs="*", default=[4096, 16384],
                    help="sizes of the interleaved ratio runs (JAX vs numba lanes loop, noise cost)")
    ap.add_argument("--ratio-rounds", type=int, default=12)
    ap.add_argument("--quick", action="store_true", help="sizes 1, 64, 1024 (numba and ratios at 1024) and 20 steps")
    ap.add_argument("--no-planner", action="store_true")
    ap.add_argument("--out", default=None, help="write JSON here (benchmarks.harness schema)")
    ap.add_argument("--host-devices", type=int, default=0,
                    help="expose N CPU devices (XLA_FLAGS, set before jax starts) and shard the episodes over them")
    ap.add_argument("--profile", type=int, default=0, metavar="B",
                    help="only print the per-kernel time of the velocity-mode step (noiseless) at B episodes")
    args = ap.parse_args(argv)
    if args.profile:
        rows = profile_kernels(NOISELESS, args.profile, args.steps)
        print(f"velocity mode, noiseless, B={args.profile}: kernels by wall time (ns per env-step)")
        for name, ns in rows:
            print(f"{ns:8.1f}  {name}")
        print(f"{sum(ns for _, ns in rows):8.1f}  sum of these")
        return
    if args.quick:
        args.sizes, args.steps, args.ratio_sizes, args.numba_sizes = [1, 64, 1024], 20, [1024], [1024]
    psizes = args.planner_sizes if args.planner_sizes is not None else [b for b in args.sizes if b <= 4096]

    modes = {
        "velocity (no optimiser), noiseless": NOISELESS,
        "velocity (no optimiser), obs noise": world.EnvConfig(action="velocity"),
    }
    if not args.no_planner:
        modes["goal + optimiser, obs noise"] = world.EnvConfig(action="goal")
        # a cheaper optimiser setting (5 poses, 2 LM iterations, 2 step sizes; PlannerParams fields)
        modes["goal + optimiser K=5 it=2, obs noise"] = world.EnvConfig(
            action="goal", planner=dict(n_poses=5, iterations=2, line_search=2))
    err = check_same_world(modes["velocity (no optimiser), noiseless"])
    rows = []
    for mode, cfg in modes.items():
        for B in (psizes if mode.startswith("goal") else args.sizes):
            r = time_jax(cfg, B, args.steps, args.repeats, mode=mode, warmup=args.warmup)
            rows.append(r)
            m = r.metrics
            print(f"{mode:40s} B={B:6d}  {m['steps_per_s']:14,.0f} env-steps/s  {m['cpu_ns_per_step']:8.1f} "
                  f"CPU-ns/env-step  (compile {m['compile_s']:.1f} s)", flush=True)
    np_cfg = modes["velocity (no optimiser), noiseless"]
    refs = [time_reference("python_loop", np_cfg, args.python_loop_episodes, args.steps),
            time_reference("numpy_vectorised", np_cfg, args.numpy_episodes, args.steps)]
    nb_err = check_numba_world(np_cfg)
    if nb_err is not None:  # numba installed (pip install -e .[bench])
        for B in args.numba_sizes:
            refs += [time_reference(k, np_cfg, B, args.steps, args.repeats) for k in ("numba_scalar_loop", "numba_lanes_loop")]
    best_jax = max(r.metrics["steps_per_s"] for r in rows if r.params["mode"] == "velocity (no optimiser), noiseless")

    def best_ref(kind):
        return max((r.metrics["steps_per_s"] for r in refs if r.name.startswith(kind + "_B")), default=None)

    py, nv, nb_scalar, nb_lanes = (best_ref(k) for k in REFERENCES)
    ratios = [interleaved_ratios(B, args.steps, args.ratio_rounds) for B in args.ratio_sizes]
    b1 = batch1_times(planner=not args.no_planner)
    summary = {
        "best_jax_steps_per_s": best_jax, "ratio_vs_python_loop": best_jax / py,
        "ratio_vs_numpy_vectorised": best_jax / nv, "numpy_jax_max_reward_diff": err,
        "numba_lanes_steps_per_s": nb_lanes,
        "ratio_vs_numba_scalar_loop": None if nb_scalar is None else best_jax / nb_scalar,
        "ratio_vs_numba_lanes_loop": None if nb_lanes is None else best_jax / nb_lanes,
        "numba_numpy_max_reward_sum_diff": nb_err,
        "interleaved_ratios": ratios, **goal_summary(rows), "batch1": b1,
    }
    md = report(rows + refs, summary, devices=f"{len(jax.devices())} x {jax.devices()[0].platform}")
    print("\n" + md)
    if not args.out:
        return harness.to_document(rows + refs, benchmark="world_throughput", settings=vars(args), summary=summary)
    doc = harness.write_json(args.out, rows + refs, benchmark="world_throughput", settings=vars(args), summary=summary)
    print(f"wrote {args.out}")
    return doc


def goal_summary(rows) -> dict:
    """Goal mode's best rate, the episodes it came at and the sizes run, and the best rate of the velocity mode
    with the same observation noise (the same world without the optimiser), from the JAX rows of a run."""
    goal = [r for r in rows if r.params["mode"] == "goal + optimiser, obs noise"]
    best = max(goal, key=lambda r: r.metrics["steps_per_s"], default=None)
    noisy = [r.metrics["steps_per_s"] for r in rows if r.params["mode"] == "velocity (no optimiser), obs noise"]
    return {"goal_mode_steps_per_s": None if best is None else best.metrics["steps_per_s"],
            "goal_mode_best_episodes": None if best is None else best.params["episodes"],
            "goal_mode_sizes": [r.params["episodes"] for r in goal], "velocity_noisy_steps_per_s": max(noisy, default=None)}


def report(results, summary: dict, devices: str = "") -> str:
    """The markdown report of a run: the throughput table, then the ratios of :func:`main`'s summary."""
    s = summary
    lines = ([f"devices: {devices}", ""] if devices else []) + [harness.markdown_table(results, TABLE), ""]
    lines.append(f"best JAX (velocity, noiseless) / plain Python loop: {s['ratio_vs_python_loop']:,.0f}x; "
                 f"/ numpy vectorised: {s['ratio_vs_numpy_vectorised']:,.1f}x; "
                 f"numpy-vs-JAX reward max diff {s['numpy_jax_max_reward_diff']:.2e}")
    if s["ratio_vs_numba_lanes_loop"] is not None:
        lines.append(f"best JAX / numba scalar loop: {s['ratio_vs_numba_scalar_loop']:.2f}x; / numba lanes loop: "
                     f"{s['ratio_vs_numba_lanes_loop']:.2f}x (numba-vs-numpy reward-sum diff "
                     f"{s['numba_numpy_max_reward_sum_diff']:.1e})")
    else:
        lines.append("numba not installed (pip install -e .[bench]): no compiled-loop reference")
    lines += ["", "ratios, each size timed interleaved in one run (the figures to compare):", ""]
    for q in s["interleaved_ratios"]:
        nb = "numba not installed" if q["numba_lanes"] is None else (
            f"JAX / numba lanes loop {q['jax_vs_numba_lanes']:.2f}x ({q['jax_noiseless']:,.0f} vs {q['numba_lanes']:,.0f})")
        lines.append(f"- B={q['B']}: velocity mode: {nb}; observation noise costs {q['noise_cost']:.2f}x the noiseless step")
    if s["goal_mode_steps_per_s"] is not None:
        lines.append(f"\ngoal mode (optimiser in the step, default settings): {s['goal_mode_steps_per_s']:,.0f} env-steps/s "
                     f"(best of B in {s['goal_mode_sizes']})")
    lines.append("\nbatch 1 (one robot): " + "; ".join(f"{k} {v['best_ms']:.3f} ms (p50 {v['p50_ms']:.3f})"
                                                     for k, v in s["batch1"].items()))
    return "\n".join(lines)

if __name__ == "__main__":
    main()
