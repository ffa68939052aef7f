"""Where batch-1 inference time goes, and which options pay, measured A/B in one process.

    .venv/bin/python -m jaxfollow.benchmarks.predict_speed                      # paper-size STPOTR, batch 1 -> runs/predict_speed/
    .venv/bin/python -m jaxfollow.benchmarks.predict_speed --config stpotr_small.yaml --rounds 20
    .venv/bin/python -m jaxfollow.benchmarks.predict_speed --flags              # also XLA CPU flags / threads, one process each

On a machine shared with other work absolute times drift; every comparison
here is *interleaved* (:func:`benchmarks.harness.interleaved`: each round
calls each case once, order rotated) and reported as a ratio of p50s.  The
load average (``os.getloadavg``) is recorded before and after.

Cases (random weights, ``jaxfollow.load_predictor(config=..., random_init=True)``):

* ``plain``: a plain jitted Flax transformer of the same sizes (:mod:`benchmarks.plain_flax`);
* ``core``: the Task's ``infer`` alone, jitted (normalised inputs);
* ``joints``: :meth:`jaxfollow.predictor.Predictor.compiled` — the traceable
  history -> joints map (:meth:`~jaxfollow.predictor.Predictor.joints_fn`) compiled ahead of time,
  a device array in and out;
* ``predict``: ``Predictor.predict`` (numpy in, history checked, numpy ``Prediction`` out);
* ``core_end_last`` (STPOTR only, a what-if of a change to ``models/stpotr.py``):
  the end attention and heads applied to the last decoder layer only, which
  is all inference uses (the model applies them to every layer for the deep
  supervision of training);
* ``core_unrolled`` (STPOTR only, a what-if of a change to ``models/layers.py``):
  the encoder and decoder layer stacks (``nn.scan``, an XLA while loop that
  slices each layer's weights out of the stacked arrays) traced with
  ``unroll`` = the number of layers; ``core_unrolled_end_last``: both.

First call: a fresh ``jax.jit`` (trace + compile + run on the first call)
against ahead-of-time ``lower().compile()`` then the first call; and, in a
child process each, the compile with JAX's persistent compilation cache cold
and warm (``jax_compilation_cache_dir``).

``--flags``: child processes, one per XLA CPU setting (``XLA_FLAGS``, or
``taskset`` to one core for a single-threaded XLA), each timing
``plain`` / ``predict`` interleaved; ratios to the default setting of the
same pass (the settings alternate over ``--flag-passes`` passes).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


#: The XLA CPU settings ``--flags`` compares: name -> (XLA_FLAGS, cpus to pin to or None).
FLAG_SETTINGS = {
    "default": ("", None),
    "no_multi_thread_eigen": ("--xla_cpu_multi_thread_eigen=false", None),
    "no_thunk_runtime": ("--xla_cpu_use_thunk_runtime=false", None),
    "fast_math": ("--xla_cpu_enable_fast_math=true", None),
    "one_core": ("", "0"),
}


def _load(cfg):
    import jaxfollow

    return jaxfollow.load_predictor(config=cfg, random_init=True, seed=0)


def _config(name: str) -> dict:
    from jaxfollow.configs import config_path
    from jaxfollow.training.config import load_config

    return load_config(config_path(name))


ALL_CASES = ("core", "plain", "core_end_last", "core_unrolled", "core_unrolled_end_last", "joints", "predict")


class _Patched:
    """A jitted function whose ``lower`` traces with STPOTR's layer scan unrolled and/or the end attention
    on the last layer only (what-ifs of changes to ``models/layers.py`` / ``models/stpotr.py``)."""

    def __init__(self, fn, end_last: bool, unroll: bool):
        self.fn, self.end_last, self.unroll = fn, end_last, unroll

    def lower(self, *args):
        import flax.linen as nn
        import jax.numpy as jnp

        from jaxfollow.models import layers, stpotr

        orig_end, orig_scan = stpotr._end_attention, layers.nn.scan

        def last_only(module, memory, decoded, train):
            out = orig_end(module, memory, decoded[-1:], train)
            return jnp.concatenate([jnp.zeros_like(decoded[:-1]), out], axis=0)

        def unrolled_scan(target, **kw):
            return orig_scan(target, **{**kw, "unroll": kw.get("length") or 1})

        class _NN:  # layers.nn with scan replaced
            def __getattr__(self, name):
                return unrolled_scan if name == "scan" else getattr(nn, name)

        if self.end_last:
            stpotr._end_attention = last_only
        if self.unroll:
            layers.nn = _NN()
        try:
            return self.fn.lower(*args)
        finally:
            stpotr._end_attention, layers.nn = orig_end, nn


def what_if_core(pred, end_last: bool, unroll: bool) -> _Patched:
    """``core`` (the Task's infer, jitted) traced under the what-if changes of :class:`_Patched`."""
    import jax

    task, key = pred.task, jax.random.PRNGKey(0)
    return _Patched(jax.jit(lambda v, t, p: task.infer(v, t, p, key, 1)), end_last, unroll)


def ab_cases(cfg: dict, batch: int = 1, which=ALL_CASES):
    """The interleaved cases (module docstring) among ``which``: ``(name -> (fn, args), info)``;
    everything compiled ahead of time."""
    import jax

    from jaxfollow.benchmarks import latency_cases as lc, plain_flax as pf

    t0 = time.perf_counter()
    pred = _load(cfg)
    info = {"load_s": time.perf_counter() - t0}
    h = lc.history(batch, pred.past_len)
    core, var = lc.core_fn(pred, 1)
    pc = pf.PlainConfig(past=pred.past_len)
    traj, pose = pf.example_inputs(pc, batch)
    cases = {}
    t0 = time.perf_counter()
    if "core" in which:
        cases["core"] = (core.lower(var, traj, pose).compile(), (var, traj, pose))
        info["compile_core_s"] = time.perf_counter() - t0
    if cfg["model"].get("name") == "stpotr" and "plain" in which:
        pcfg = pf.PlainConfig.from_config(cfg)
        pp = pf.init(pcfg, jax.random.PRNGKey(0))
        cases["plain"] = (pf.forward(pcfg).lower(pp, traj, pose).compile(), (pp, traj, pose))
    if cfg["model"].get("name") == "stpotr":
        for name, end_last, unroll in (("core_end_last", True, False), ("core_unrolled", False, True),
                                       ("core_unrolled_end_last", True, True)):
            if name in which:
                cases[name] = (what_if_core(pred, end_last, unroll).lower(var, traj, pose).compile(), (var, traj, pose))
    t0 = time.perf_counter()
    joints = pred.compiled(h.shape, 1)
    info["compile_joints_s"] = time.perf_counter() - t0
    hj = jax.device_put(h)
    if "joints" in which:
        cases["joints"] = (joints, (pred.inference_variables, hj, jax.random.PRNGKey(0)))
    if "predict" in which:
        cases["predict"] = (pred.predict, (h,))
    info["weight_bytes"] = lc.tree_bytes(pred.variables)
    info["params_count"] = lc.tree_size(pred.params)
    return cases, info


def ratios(timings: dict, base: str) -> dict:
    """``name -> {p50_ms, p90_ms, p99_ms, x_<base>}`` of interleaved timings."""
    b = timings[base].p50_s
    return {n: {"p50_ms": 1e3 * t.p50_s, "p90_ms": 1e3 * t.p90_s, "p99_ms": 1e3 * t.p99_s, f"x_{base}": t.p50_s / b}
            for n, t in timings.items()}


def first_call(cfg: dict, batch: int = 1) -> dict:
    """Seconds: fresh ``jax.jit`` first call (trace + compile + run) vs AOT ``lower().compile()`` + first call."""
    import jax

    from jaxfollow.benchmarks import latency_cases as lc

    pred = _load(cfg)
    h = jax.device_put(lc.history(batch, pred.past_len))
    key = jax.random.PRNGKey(0)
    t0 = time.perf_counter()
    jax.block_until_ready(jax.jit(pred.joints_fn, static_argnums=3)(pred.variables, h, key, 1))
    jit_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    exe = jax.jit(pred.joints_fn, static_argnums=3).lower(pred.variables, h, key, 1).compile()
    aot_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(exe(pred.variables, h, key))
    aot_first = time.perf_counter() - t0
    return {"jit_first_call_s": jit_first, "aot_compile_s": aot_compile, "aot_first_call_s": aot_first}


def _child(args: list[str], env: dict | None = None, cpus: str | None = None) -> dict:
    """Run ``python -m jaxfollow.benchmarks.predict_speed <args>`` (a child mode) and parse its last stdout line as JSON."""
    cmd = [sys.executable, "-m", "jaxfollow.benchmarks.predict_speed"] + args
    if cpus is not None:
        cmd = ["taskset", "-c", cpus] + cmd
    out = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **(env or {})},
                         cwd=Path(__file__).resolve().parents[1], timeout=900)
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1:] or ["?"]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def cache_effect(config: str) -> dict:
    """AOT compile seconds of the history -> joints map in two child processes sharing a fresh persistent cache."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {"JAXFOLLOW_BENCH_CACHE": tmp}
        cold = _child(["--child-compile", "--config", config], env)
        warm = _child(["--child-compile", "--config", config], env)
    return {"cold": cold, "warm": warm}


def child_compile(config: str) -> dict:
    """(child) Load, AOT-compile the joints map once with the persistent cache of ``$JAXFOLLOW_BENCH_CACHE``."""
    import jax

    jax.config.update("jax_compilation_cache_dir", os.environ["JAXFOLLOW_BENCH_CACHE"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    pred = _load(_config(config))
    t0 = time.perf_counter()
    pred.compiled((1, pred.past_len, 17, 3), 1)
    return {"compile_s": time.perf_counter() - t0}


def child_flags(config: str, rounds: int) -> dict:
    """(child) ``plain`` and ``predict`` interleaved, p50 ms each, under this process's XLA settings."""
    from jaxfollow.benchmarks import harness

    cases, info = ab_cases(_config(config), which=("plain", "predict"))
    t = harness.interleaved(cases, rounds=rounds, warmup=2)
    return {k: 1e3 * v.p50_s for k, v in t.items()} | {"compile_joints_s": info["compile_joints_s"]}


def flag_sweep(config: str, rounds: int, passes: int, settings=tuple(FLAG_SETTINGS)) -> dict:
    """Each of ``settings`` (:data:`FLAG_SETTINGS` names; ``default`` first) in a child process, the settings
    alternating over ``passes`` passes; ``predict_x_default``: each pass's predict p50 over the default's."""
    unknown = sorted(set(settings) - set(FLAG_SETTINGS))
    if unknown:
        raise ValueError(f"unknown flag setting(s) {unknown}; known: {list(FLAG_SETTINGS)}")
    settings = ("default",) + tuple(s for s in settings if s != "default")
    out: dict[str, list] = {k: [] for k in settings}
    for _ in range(passes):
        for name in settings:
            flags, cpus = FLAG_SETTINGS[name]
            env = {"XLA_FLAGS": (os.environ.get("XLA_FLAGS", "") + " " + flags).strip()}
            out[name].append(_child(["--child-flags", "--config", config, "--rounds", str(rounds)], env, cpus))
    summary = {}
    for name, runs in out.items():
        xs = [r["predict"] / d["predict"] for r, d in zip(runs, out["default"]) if "predict" in r and "predict" in d]
        summary[name] = {"runs": runs, "predict_x_default": xs}
    return summary


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="stpotr.yaml", help="shipped config (jaxfollow/configs)")
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=40, help="interleaved rounds")
    ap.add_argument("--budget", type=float, default=90.0, help="stop the interleaved rounds after this many seconds")
    ap.add_argument("--flags", action="store_true", help="also the XLA flag sweep (child processes)")
    ap.add_argument("--flags-only", action="store_true", help="only the XLA flag sweep")
    ap.add_argument("--flag-rounds", type=int, default=15)
    ap.add_argument("--flag-passes", type=int, default=1)
    ap.add_argument("--flag-settings", default=",".join(FLAG_SETTINGS), help="comma-separated FLAG_SETTINGS names")
    ap.add_argument("--no-cache", action="store_true", help="skip the persistent-cache children")
    ap.add_argument("--no-extras", action="store_true", help="the interleaved A/B only (no first-call, cache)")
    ap.add_argument("--cases", default=",".join(ALL_CASES), help="comma-separated cases of the A/B")
    ap.add_argument("--out", default="runs/predict_speed")
    ap.add_argument("--child-compile", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--child-flags", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child_compile:
        print(json.dumps(child_compile(a.config)))
        return {}
    if a.child_flags:
        print(json.dumps(child_flags(a.config, a.rounds)))
        return {}
    from jaxfollow.benchmarks import harness

    t_start = time.perf_counter()
    doc: dict = {"config": a.config, "batch": a.batch, "load_before": os.getloadavg()}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.flags_only:
        doc["flags"] = flag_sweep(a.config, a.flag_rounds, a.flag_passes, tuple(a.flag_settings.split(",")))
        doc["load_after"] = os.getloadavg()
        (out / "predict_flags.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
        print(json.dumps(doc, indent=1, default=float))
        return doc
    cfg = _config(a.config)
    cases, info = ab_cases(cfg, a.batch, tuple(a.cases.split(",")))
    doc["info"] = info
    print(f"[{time.perf_counter() - t_start:6.1f} s] built {sorted(cases)}: {info}", flush=True)
    t = harness.interleaved(cases, rounds=a.rounds, warmup=2, budget_s=a.budget)
    base = "plain" if "plain" in t else "core"
    doc["ab"] = ratios(t, base)
    doc["ab_rounds"] = t[base].repeats
    for name in ("core_end_last", "core_unrolled", "core_unrolled_end_last"):
        if name in t:
            doc[f"{name}_x_core"] = t[name].p50_s / t["core"].p50_s
    print(f"[{time.perf_counter() - t_start:6.1f} s] interleaved {doc['ab_rounds']} rounds", flush=True)
    if not a.no_extras:
        doc["first_call"] = first_call(cfg, a.batch)
    if not a.no_cache and not a.no_extras:
        doc["persistent_cache"] = cache_effect(a.config)
    if a.flags:
        doc["flags"] = flag_sweep(a.config, a.flag_rounds, a.flag_passes, tuple(a.flag_settings.split(",")))
    doc["load_after"] = os.getloadavg()
    doc["wall_s"] = time.perf_counter() - t_start
    (out / "predict_speed.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
    print(json.dumps(doc, indent=1, default=float))
    return doc


if __name__ == "__main__":
    main()
