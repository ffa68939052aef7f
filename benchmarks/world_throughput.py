"""Follow-ahead world throughput: env-steps per second against the number of parallel episodes.

Runs ``steps`` control steps of B episodes inside one jitted ``lax.scan``
(no resets inside the timed loop; the episode tables hold ``steps`` rows), for
B in 1 … 16384, in velocity mode (no optimiser) and in goal mode with the
trajectory optimiser (``follow.planner.plan_step``) in the step, and compares
with a plain Python/numpy implementation of the same world (velocity mode;
checked against the JAX world first), and — with numba installed (``pip
install -e .[bench]``) — with the same world compiled by numba over all
cores (``numba_world.py``), once as a plain loop per episode and once as a
loop written for the CPU's vector units: what compiled code reaches here.

    .venv/bin/python benchmarks/world_throughput.py --out runs/bench/world.json
    .venv/bin/python benchmarks/world_throughput.py --quick      # small sizes only
    .venv/bin/python benchmarks/world_throughput.py --host-devices 2   # batch sharded over 2 CPU devices
    .venv/bin/python benchmarks/world_throughput.py --profile 4096     # where a step's time goes, per XLA kernel

By default jax sees one CPU device (XLA still splits some loops over two
threads); ``--host-devices N`` sets ``XLA_FLAGS=--xla_force_host_platform_device_count=N``
before jax starts, and the episodes are then sharded over the N devices
(``world.shard``), one thread each.  Besides wall-clock env-steps/s (best of
``--repeats``) each row records the process CPU time per env-step, which is
less disturbed by other work on a shared machine.

Numbers depend on the machine and on what else runs on it; the JSON records
the device and the settings.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time


def _host_devices(argv) -> int:
    """``--host-devices N`` from the command line (0 when absent); read before jax is imported."""
    for i, a in enumerate(argv):
        if a == "--host-devices" and i + 1 < len(argv):
            return int(argv[i + 1])
        if a.startswith("--host-devices="):
            return int(a.split("=", 1)[1])
    return 0


if __name__ == "__main__" and _host_devices(sys.argv[1:]) > 0:
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={_host_devices(sys.argv[1:])}"
    ).strip()

import jax  # noqa: E402  (after XLA_FLAGS)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxfollow.follow import scenarios, world  # noqa: E402
from jaxfollow.follow.obs import ANGLE_SCALE, POS_SCALE, VEL_SCALE  # noqa: E402


def _scenarios(B: int, steps: int):
    sc = scenarios.table3_1(steps=steps)
    names = ["straight_ahead", "turning_inside", "turning_outside", "trajectory_one"]
    st = scenarios.stack([sc[n] for n in names])
    idx = jnp.arange(B) % len(names)
    return jax.tree_util.tree_map(lambda x: x[idx], st)


def make_runner(cfg: world.EnvConfig, B: int, steps: int, shard: bool):
    sc = _scenarios(B, steps)
    keys = jax.random.split(jax.random.PRNGKey(0), B)
    state = world.reset_batch(keys, sc, cfg)
    if shard and B % len(jax.devices()) == 0:
        state = world.shard(state)
    acts = jnp.tile(jnp.array([[0.3, 0.05]], jnp.float32), (B, 1))

    @jax.jit
    def run(state):
        def body(s, _):
            a = acts + 0.1 * jnp.tanh(s.obs.vector[:, :2])  # depends on the state, so nothing is hoisted
            s = world.step_batch(s, a, cfg)
            return s, s.reward
        s, r = jax.lax.scan(body, state, None, length=steps)
        return s, r.sum()

    return run, state


def time_jax(cfg, B, steps, repeats, shard=True):
    run, state = make_runner(cfg, B, steps, shard)
    t0 = time.perf_counter()
    out = run(state)
    jax.block_until_ready(out)
    compile_s = time.perf_counter() - t0
    best = best_cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(run(state))
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return B * steps / best, compile_s, best_cpu / (B * steps) * 1e9


# ----------------------------------------------------------------------------- numpy reference world

def _wrap(a):
    return np.mod(a + np.pi, 2 * np.pi) - np.pi


def numpy_policy(vec):
    """The benchmark's action from the observation ``(B, 100)`` (the JAX runner's, in numpy; numba_world's too)."""
    return np.array([[0.3, 0.05]]) + 0.1 * np.tanh(vec[:, :2])


def numpy_world(person, start, actions_fn, steps, cfg: world.EnvConfig):
    """The same world (velocity mode, no noise) in numpy, batched over the leading axis.

    person ``(B, T+1, 5)``, start ``(B, 3)`` relative robot start. Returns rewards ``(steps, B)``, last pose.
    """
    rp = cfg.robot
    B = person.shape[0]
    p0 = person[:, 0]
    c, s = np.cos(p0[:, 2]), np.sin(p0[:, 2])
    pose = np.stack([p0[:, 0] + c * start[:, 0] - s * start[:, 1], p0[:, 1] + s * start[:, 0] + c * start[:, 1], _wrap(p0[:, 2] + start[:, 2])], -1)
    vel = np.zeros((B, 2), np.float32)
    row = np.concatenate([pose, vel, p0], -1)
    hist = np.repeat(row[:, None], 10, 1)
    h = cfg.dt / rp.substeps
    rewards = []
    for t in range(steps):
        vec = _obs_vec(hist)
        a = np.clip(actions_fn(vec), -1, 1)
        cmd = a * np.array([rp.max_v, rp.max_w])
        cmd[:, 0] = np.clip(cmd[:, 0], rp.min_v, rp.max_v)
        cmd[:, 1] = np.clip(cmd[:, 1], -rp.max_w, rp.max_w)
        for _ in range(rp.substeps):
            nv = vel[:, 0] + np.clip(cmd[:, 0] - vel[:, 0], -rp.max_acc * h, rp.max_acc * h)
            nw = vel[:, 1] + np.clip(cmd[:, 1] - vel[:, 1], -rp.max_ang_acc * h, rp.max_ang_acc * h)
            mv, mw = 0.5 * (vel[:, 0] + nv), 0.5 * (vel[:, 1] + nw)
            half = 0.5 * mw * h
            chord = mv * h * np.sinc(half / np.pi)
            mid = pose[:, 2] + half
            pose = np.stack([pose[:, 0] + chord * np.cos(mid), pose[:, 1] + chord * np.sin(mid), _wrap(pose[:, 2] + 2 * half)], -1)
            vel = np.stack([nv, nw], -1)
        per = person[:, min(t + 1, person.shape[1] - 1)]
        dx, dy = pose[:, 0] - per[:, 0], pose[:, 1] - per[:, 1]
        d = np.hypot(dx, dy)
        cp, sp = np.cos(per[:, 2]), np.sin(per[:, 2])
        alpha = np.rad2deg(np.arctan2(-sp * dx + cp * dy, cp * dx + sp * dy))
        rd = np.where((d < 0.5) | (d > 5), -1.0, np.where(d < 1, -(1 - d), np.where(d <= 2, 0.5 * (0.5 - np.abs(d - 1.5)), -0.25 * (d - 1))))
        ro = np.where(np.abs(alpha) < 25, 0.5 * (25 - np.abs(alpha)) / 25, -0.25 * np.abs(alpha) / 180)
        rewards.append(np.clip(rd + ro, -1, 1))
        row = np.concatenate([pose, vel, per], -1)
        hist = np.concatenate([row[:, None], hist[:, :-1]], 1)
    return np.array(rewards), pose


def _obs_vec(hist):
    ref = hist[:, 0, 5:8]
    c, s = np.cos(ref[:, 2])[:, None], np.sin(ref[:, 2])[:, None]
    out = []
    for cols in ((0, 1, 2, 3, 4), (5, 6, 7, 8, 9)):
        dx = hist[:, :, cols[0]] - ref[:, 0:1]
        dy = hist[:, :, cols[1]] - ref[:, 1:2]
        out += [(c * dx + s * dy) / POS_SCALE, (-s * dx + c * dy) / POS_SCALE, _wrap(hist[:, :, cols[2]] - ref[:, 2:3]) / float(ANGLE_SCALE),
                hist[:, :, cols[3]] / VEL_SCALE, hist[:, :, cols[4]] / VEL_SCALE]
    return np.clip(np.stack(out, -1), -1, 1).reshape(hist.shape[0], -1)


def time_numpy(cfg, B, steps):
    sc = _scenarios(B, steps)
    person, start = np.asarray(sc.person, np.float64), np.asarray(sc.robot_start, np.float64)
    fn = numpy_policy
    t0 = time.perf_counter()
    if B == 1:
        numpy_world(person, start, fn, steps, cfg)
    else:
        numpy_world(person, start, fn, steps, cfg)
    return B * steps / (time.perf_counter() - t0)


def python_loop(cfg, B, steps):
    """Plain Python: one episode at a time (B numpy worlds of batch 1)."""
    sc = _scenarios(B, steps)
    person, start = np.asarray(sc.person, np.float64), np.asarray(sc.robot_start, np.float64)
    fn = numpy_policy
    t0 = time.perf_counter()
    for b in range(B):
        numpy_world(person[b : b + 1], start[b : b + 1], fn, steps, cfg)
    return B * steps / (time.perf_counter() - t0)


def time_numba(cfg, B, steps, repeats, form="scalar"):
    """The compiled-loop world (benchmarks/numba_world.py), env-steps/s, best of ``repeats``; None without numba.

    ``form``: ``"scalar"`` (one float64 loop per episode, library trigonometry)
    or ``"lanes"`` (float32, episodes innermost, polynomial trigonometry).
    """
    import numba_world

    if not numba_world.available():
        return None
    sc = _scenarios(B, steps)
    person, start = np.asarray(sc.person, np.float64), np.asarray(sc.robot_start, np.float64)
    f = numba_world.run if form == "scalar" else numba_world.run_lanes
    f(person, start, steps, cfg)  # compile
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        f(person, start, steps, cfg)
        best = min(best, time.perf_counter() - t0)
    return B * steps / best


def check_numba_world(cfg, steps=20):
    """Reward sums of the numba world against the numpy reference (None without numba)."""
    import numba_world

    if not numba_world.available():
        return None
    B = 4
    sc = _scenarios(B, steps)
    person, start = np.asarray(sc.person, np.float64), np.asarray(sc.robot_start, np.float64)
    rn, _ = numpy_world(person, start, numpy_policy, steps, cfg)
    tot, _ = numba_world.run(person, start, steps, cfg)
    tot_lanes, _ = numba_world.run_lanes(person, start, steps, cfg)
    return max(float(np.abs(rn.sum(0) - tot).max()), float(np.abs(rn.sum(0) - tot_lanes).max()))


def check_same_world(cfg, steps=20):
    """Rewards of the numpy world equal the JAX world's (velocity mode, no noise)."""
    B = 4
    run, state = make_runner(cfg, B, steps, shard=False)
    sc = _scenarios(B, steps)

    def jax_rewards(state):
        acts = jnp.tile(jnp.array([[0.3, 0.05]], jnp.float32), (B, 1))

        def body(s, _):
            s = world.step_batch(s, acts + 0.1 * jnp.tanh(s.obs.vector[:, :2]), cfg)
            return s, s.reward

        return jax.lax.scan(body, state, None, length=steps)[1]

    rj = np.asarray(jax.jit(jax_rewards)(state))
    rn, _ = numpy_world(np.asarray(sc.person, np.float64), np.asarray(sc.robot_start, np.float64),
                        numpy_policy, steps, cfg)
    return float(np.abs(rj - rn).max())


def profile_kernels(cfg, B: int, steps: int, top: int = 25) -> list[tuple[str, float]]:
    """Per-kernel wall time (ns per env-step) of the jitted scan, from a jax.profiler trace.

    Reads the trace with jaxlib's ProfileData (``jax._src.lib``; not a stable
    API): every XLA kernel of the step appears as an event on the host plane.
    """
    import collections
    import glob
    import tempfile

    from jax._src.lib import _profile_data

    run, state = make_runner(cfg, B, steps, shard=False)
    jax.block_until_ready(run(state))
    reps = 3
    with tempfile.TemporaryDirectory() as d:
        jax.profiler.start_trace(d)
        for _ in range(reps):
            jax.block_until_ready(run(state))
        jax.profiler.stop_trace()
        files = sorted(glob.glob(os.path.join(d, "**", "*.xplane.pb"), recursive=True))
        data = _profile_data.ProfileData.from_file(files[-1])
    total = collections.Counter()
    skip = ("ThunkExecutor", "block_until_ready", "stop_trace", "PjitFunction", "while")
    for plane in data.planes:
        for line in plane.lines:
            for ev in line.events:
                if not any(ev.name.startswith(k) or k in ev.name for k in skip):
                    total[ev.name] += ev.duration_ns
    n = reps * steps * B
    return [(name, ns / n) for name, ns in total.most_common(top)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1, 16, 256, 1024, 4096, 16384])
    ap.add_argument("--planner-sizes", type=int, nargs="*", default=None, help="sizes for goal mode (default: same)")
    ap.add_argument("--steps", type=int, default=80)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="sizes 1, 64, 1024 and 20 steps")
    ap.add_argument("--no-planner", action="store_true")
    ap.add_argument("--out", default=None, help="write JSON here")
    ap.add_argument("--host-devices", type=int, default=0,
                    help="expose N CPU devices (XLA_FLAGS, set before jax starts) and shard the episodes over them")
    ap.add_argument("--profile", type=int, default=0, metavar="B",
                    help="only print the per-kernel time of the velocity-mode step (noiseless) at B episodes")
    args = ap.parse_args(argv)
    if args.profile:
        cfg = world.EnvConfig(action="velocity", noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)
        rows = profile_kernels(cfg, args.profile, args.steps)
        print(f"velocity mode, noiseless, B={args.profile}: kernels by wall time (ns per env-step)")
        for name, ns in rows:
            print(f"{ns:8.1f}  {name}")
        print(f"{sum(ns for _, ns in rows):8.1f}  sum of these")
        return
    if args.quick:
        args.sizes, args.steps = [1, 64, 1024], 20
    psizes = args.planner_sizes if args.planner_sizes is not None else args.sizes

    noiseless = dict(noise_pos=0.0, noise_heading=0.0, noise_vel=0.0)
    modes = {
        "velocity (no optimiser), noiseless": world.EnvConfig(action="velocity", **noiseless),
        "velocity (no optimiser), obs noise": world.EnvConfig(action="velocity"),
    }
    if not args.no_planner:
        modes["goal + optimiser, obs noise"] = world.EnvConfig(action="goal")
        # a cheaper optimiser setting (5 poses, 2 LM iterations, 2 step sizes; configs/planner.yaml keys)
        modes["goal + optimiser K=5 it=2, obs noise"] = world.EnvConfig(
            action="goal", planner=dict(n_poses=5, iterations=2, line_search=2))
    err = check_same_world(modes["velocity (no optimiser), noiseless"])
    rows = []
    for mode, cfg in modes.items():
        for B in (psizes if mode.startswith("goal") else args.sizes):
            sps, comp, cpu_ns = time_jax(cfg, B, args.steps, args.repeats)
            rows.append({"mode": mode, "episodes": B, "steps_per_s": sps, "compile_s": comp, "cpu_ns_per_step": cpu_ns})
            print(f"{mode:40s} B={B:6d}  {sps:14,.0f} env-steps/s  {cpu_ns:8.1f} CPU-ns/env-step  (compile {comp:.1f} s)",
                  flush=True)
    np_cfg = modes["velocity (no optimiser), noiseless"]
    ref = {
        "python_loop_B16": python_loop(np_cfg, 16, args.steps),
        "numpy_vectorised_B1024": time_numpy(np_cfg, 1024, args.steps),
    }
    nb_err = check_numba_world(np_cfg)
    if nb_err is not None:  # numba installed (pip install -e .[bench])
        for B in (1024, 4096, 16384):
            ref[f"numba_scalar_loop_B{B}"] = time_numba(np_cfg, B, args.steps, args.repeats, "scalar")
            ref[f"numba_lanes_loop_B{B}"] = time_numba(np_cfg, B, args.steps, args.repeats, "lanes")
    best_jax = max(r["steps_per_s"] for r in rows if r["mode"].startswith("velocity (no optimiser), noiseless"))
    print()
    print(f"devices: {len(jax.devices())} x {jax.devices()[0].platform}")
    print("| mode | episodes | env-steps/s | CPU-ns/env-step |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['mode']} | {r['episodes']} | {r['steps_per_s']:,.0f} | {r['cpu_ns_per_step']:.0f} |")
    print(f"| plain Python loop (numpy, one episode at a time) | 16 | {ref['python_loop_B16']:,.0f} |")
    print(f"| numpy vectorised over episodes | 1024 | {ref['numpy_vectorised_B1024']:,.0f} |")
    numba_best = max((v for k, v in ref.items() if k.startswith("numba_lanes")), default=None)
    numba_scalar = max((v for k, v in ref.items() if k.startswith("numba_scalar")), default=None)
    for k, v in ref.items():
        if k.startswith("numba"):
            form = "float32 lanes, polynomial trig" if "lanes" in k else "one float64 loop per episode"
            print(f"| numba-compiled, all cores, {form} (benchmarks/numba_world.py) | {k.rsplit('B', 1)[1]} | {v:,.0f} |")
    print(f"\nbest JAX (velocity, noiseless) / plain Python loop: {best_jax / ref['python_loop_B16']:,.0f}x; "
          f"/ numpy vectorised: {best_jax / ref['numpy_vectorised_B1024']:,.1f}x; numpy-vs-JAX reward max diff {err:.2e}")
    if numba_best is not None:
        print(f"best JAX / numba scalar loop: {best_jax / numba_scalar:.2f}x; / numba lanes loop: {best_jax / numba_best:.2f}x "
              f"(numba-vs-numpy reward-sum diff {nb_err:.1e})")
    else:
        print("numba not installed (pip install -e .[bench]): no compiled-loop reference")
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            json.dump({
                "rows": rows, "reference": ref, "ratio_vs_python_loop": best_jax / ref["python_loop_B16"],
                "ratio_vs_numpy_vectorised": best_jax / ref["numpy_vectorised_B1024"], "numpy_jax_max_reward_diff": err,
                "ratio_vs_numba_scalar_loop": None if numba_scalar is None else best_jax / numba_scalar,
                "ratio_vs_numba_lanes_loop": None if numba_best is None else best_jax / numba_best,
                "steps": args.steps, "devices": [str(d) for d in jax.devices()], "cpu_count": os.cpu_count(),
                "xla_flags": os.environ.get("XLA_FLAGS", ""),
                "machine": platform.platform(), "jax": jax.__version__,
            }, f, indent=2)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
